"""Decoding one image file (JPEG, PNG) to uint8 [H,W,3], at reduced size where the model's input is smaller.

Shared by every reader; it imports nothing of them (only the image transforms).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from deco.data.errors import DatasetError
from deco.data.transforms import check_resize_mode, prepare_pil_image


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

    With `fit` = (height, width), a JPEG is decoded at 1/2, 1/4 or 1/8 scale (JPEG draft mode: DCT
    scaling, no full-size decode) when that still leaves it at least as large as the image it will be
    scaled to: a 1280 px DECO-50 frame fit to 256x256 decodes at 320 px, several times faster; the
    letterboxed result differs from a full decode by ~0.4 grey levels on average (about 52 dB PSNR).
    With `fit` the image comes back prepared for that input (`prepare_image` with `fit_mode`, resized by
    PIL before it is copied into numpy: the same pixels, one copy fewer)."""
    from PIL import Image

    if fit is not None:
        check_resize_mode(fit_mode)  # here, not inside the try below, which reports a "corrupt image"

    where = where if where is not None else (data if isinstance(data, Path) else None)
    try:
        with Image.open(io.BytesIO(data) if isinstance(data, bytes) else data) as im:
            if fit is not None and im.format == "JPEG":
                w, h = im.size
                th, tw = fit
                if fit_mode == "letterbox":
                    s = min(th / h, tw / w)
                    need = (int(np.ceil(w * s)), int(np.ceil(h * s)))
                else:
                    need = (tw, th)
                if need[0] < w and need[1] < h:
                    im.draft("RGB", need)
            im.load()  # decodes now, so a truncated file fails here, not later
            rgb = im.convert("RGB") if im.mode != "RGB" else im
            return np.asarray(rgb) if fit is None else prepare_pil_image(rgb, fit, fit_mode)  # type: ignore[arg-type]
    except FileNotFoundError as err:
        raise DatasetError("missing image file", path=where, episode=episode, frame=frame) from err
    except Exception as err:  # PIL raises OSError / UnidentifiedImageError / SyntaxError on bad data
        raise DatasetError(f"corrupt image: {err}", path=where, episode=episode, frame=frame) from err
