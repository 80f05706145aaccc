"""Decoding one image file (JPEG, PNG) to uint8 [H,W,3], at reduced size where the model's input is smaller.

Shared by every reader; it imports nothing of them (only the image transforms).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from deco.data.errors import DatasetError
from deco.data.transforms import check_resize_mode, prepare_image, prepare_pil_image

JPEG_MAGIC = b"\xff\xd8"


def decode_image(
    data: bytes | Path,
    episode: str | int,
    frame: int,
    *,
    where: str | Path | None = None,
    fit: tuple[int, int] | None = None,
    fit_mode: str = "letterbox",
) -> np.ndarray:
    """Decode an image (a file path or its bytes) to uint8 [H,W,3]; a corrupt or missing one is a
    DatasetError naming `where` (default: the path), the episode and the frame.

    JPEGs are decoded by libjpeg-turbo through simplejpeg (no PIL image in between), other formats, and the
    JPEGs it refuses (CMYK), by PIL. With `fit` = (height, width), a JPEG is decoded at 1/2, 1/4 or 1/8
    scale (DCT scaling, no full-size decode; PIL's draft mode makes the same choice, to the same pixels)
    when that still leaves it at least as large as the image it will be scaled to: a 1280 px DECO-50 frame
    fit to 256x256 decodes at 320 px, several times faster; the letterboxed result differs from a full
    decode by ~0.4 grey levels on average (about 52 dB PSNR). With `fit` the image comes back prepared for
    that input (`prepare_image` with `fit_mode`)."""
    if fit is not None:
        check_resize_mode(fit_mode)  # here, not inside the try below, which reports a "corrupt image"
    where = where if where is not None else (data if isinstance(data, Path) else None)
    try:
        raw = data.read_bytes() if isinstance(data, Path) else data
        rgb = _decode_jpeg(raw, fit, fit_mode) if raw[:2] == JPEG_MAGIC else None
        if rgb is None:
            return _decode_pil(raw, fit, fit_mode)
        return rgb if fit is None else prepare_image(rgb, fit, fit_mode)  # type: ignore[arg-type]
    except FileNotFoundError as err:
        raise DatasetError("missing image file", path=where, episode=episode, frame=frame) from err
    except Exception as err:  # PIL raises OSError / UnidentifiedImageError / SyntaxError on bad data
        raise DatasetError(f"corrupt image: {err}", path=where, episode=episode, frame=frame) from err


def draft_scale(height: int, width: int, fit: tuple[int, int], fit_mode: str) -> int:
    """The largest of 1, 2, 4, 8 that a JPEG of `height` x `width` can be divided by (DCT scaling, rounding
    up) and still be at least as large as the image `fit` scales it to."""
    th, tw = fit
    if fit_mode == "letterbox":
        s = min(th / height, tw / width)
        need_h, need_w = int(np.ceil(height * s)), int(np.ceil(width * s))
    else:
        need_h, need_w = th, tw
    most = min(width // max(need_w, 1), height // max(need_h, 1))  # PIL's draft rule, so the same pixels
    return next(scale for scale in (8, 4, 2, 1) if scale <= max(most, 1))


def _decode_jpeg(raw: bytes, fit: tuple[int, int] | None, fit_mode: str) -> np.ndarray | None:
    """A JPEG by simplejpeg at `draft_scale`, or None where simplejpeg cannot read it (PIL decides then)."""
    import simplejpeg

    try:
        height, width = simplejpeg.decode_jpeg_header(raw)[:2]
        scale = 1 if fit is None else draft_scale(height, width, fit, fit_mode)
        return simplejpeg.decode_jpeg(
            raw, colorspace="RGB", min_height=-(-height // scale), min_width=-(-width // scale)
        )
    except ValueError:  # CMYK, or a damaged file: PIL reads the one and names the damage of the other
        return None


def _decode_pil(raw: bytes, fit: tuple[int, int] | None, fit_mode: str) -> np.ndarray:
    from PIL import Image

    with Image.open(io.BytesIO(raw)) as im:
        if fit is not None and im.format == "JPEG":
            scale = draft_scale(im.size[1], im.size[0], fit, fit_mode)
            if scale > 1:
                im.draft("RGB", (-(-im.size[0] // scale), -(-im.size[1] // scale)))
        im.load()  # decodes now, so a truncated file fails here, not later
        rgb = im.convert("RGB") if im.mode != "RGB" else im
        return np.asarray(rgb) if fit is None else prepare_pil_image(rgb, fit, fit_mode)  # type: ignore[arg-type]
