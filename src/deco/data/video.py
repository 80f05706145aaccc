"""MP4 video through PyAV: an encoder that appends frames, and a decoder that reads frames by timestamp.

Encoding: H.264 (libx264, yuv420p, CRF 18, no B-frames, a key frame every 2 frames like LeRobot's own
encoder, so that random access decodes at most one extra frame) by default; AV1 (libsvtav1) on request. Decoding:
whatever this FFmpeg build decodes; in particular H.264 and AV1 (dav1d), LeRobot's default.

A decoder keeps its container open and remembers where it is: reading the next frame, or one ahead with
no key frame in between, decodes forward without seeking; a jump backwards, or forwards past a key frame
(the container's index says where they are), seeks to the key frame before the target. Either way a
random access decodes the fewest frames the video allows: one where every frame is a key frame.

Asked for a frame fitted to a smaller model input (`fit`), the decoder scales it in the same FFmpeg
(swscale) pass that converts YUV to RGB, with area averaging, and only the decoded frame that is
returned is converted. Against a full-size conversion followed by `letterbox` (PIL, antialiased
bilinear) the result differs by about 1 grey level on average (46 dB PSNR, 480x640 H.264 frames fit to
256x256), as DECO-50's JPEGs read in draft mode differ by 0.4; it takes an eighth of the time
(1.3 against 10.4 ms for such a frame on the 2-core VM).
"""

from __future__ import annotations

import os
from collections import OrderedDict
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from deco.data.errors import DatasetError
from deco.data.transforms import ResizeMode, fitted_size, pad_letterbox

ENCODERS = {"h264": "libx264", "av1": "libsvtav1"}
_FORWARD_DECODE_LIMIT = 32  # frames: decode forward rather than seek when the target is this close


class VideoEncoder:
    """Appends RGB uint8 frames [H,W,3] to one mp4 file; `frames_written` counts them."""

    def __init__(
        self,
        path: str | Path,
        *,
        fps: float,
        width: int,
        height: int,
        codec: str = "h264",
        crf: int | None = None,
        gop: int = 2,
        pix_fmt: str = "yuv420p",
    ) -> None:
        import av

        if codec not in ENCODERS:
            raise ValueError(f"unknown video codec {codec!r}; choose one of {sorted(ENCODERS)}")
        if width % 2 or height % 2:
            raise ValueError(f"{pix_fmt} video needs even width and height, got {width}x{height}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.codec = codec
        self.width, self.height = width, height
        self._container = av.open(str(self.path), mode="w")
        rate = Fraction(fps).limit_denominator(1001)
        self._stream = self._container.add_stream(ENCODERS[codec], rate=rate)
        self._stream.width, self._stream.height, self._stream.pix_fmt = width, height, pix_fmt
        self._stream.time_base = 1 / rate
        if codec == "h264":
            # no B-frames: the decoder then returns each frame as soon as its packet is in, so a random
            # access after a seek decodes 1-2 packets instead of filling a reorder buffer first
            options = {"crf": str(18 if crf is None else crf), "preset": "fast", "g": str(gop), "bf": "0"}
        else:
            options = {"crf": str(30 if crf is None else crf), "preset": "10", "g": str(gop)}
            os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints its whole config to stderr otherwise
        self._stream.options = options
        self._stream.codec_context.thread_count = 1
        self.frames_written = 0

    def add(self, frame: np.ndarray) -> None:
        import av

        if frame.shape != (self.height, self.width, 3) or frame.dtype != np.uint8:
            raise ValueError(
                f"video frame must be uint8 [{self.height},{self.width},3]; got {frame.dtype} {frame.shape}"
            )
        vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="rgb24")
        vf = vf.reformat(format=self._stream.pix_fmt, threads=1)  # see _rgb below: no swscale threads
        vf.pts = self.frames_written
        for packet in self._stream.encode(vf):
            self._container.mux(packet)
        self.frames_written += 1

    def close(self) -> None:
        if self._container is None:
            return
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()
        self._container = None

    def __enter__(self) -> VideoEncoder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class VideoDecoder:
    """Frames of one mp4 file by timestamp, decoding forward from the last position when it can."""

    def __init__(self, path: str | Path) -> None:
        import av

        self.path = Path(path)
        try:
            self._container = av.open(str(self.path))
        except FileNotFoundError as e:
            raise DatasetError("missing video file", path=self.path) from e
        except av.FFmpegError as e:
            raise DatasetError(f"cannot open video: {e}", path=self.path) from e
        self._stream = self._container.streams.video[0]
        self._stream.codec_context.thread_count = 1
        rate = self._stream.average_rate or self._stream.guessed_rate
        self.fps = float(rate) if rate else None
        self._frames = None  # iterator over decoded frames, positioned after `_last`
        self._last = None  # the most recently decoded frame (av.VideoFrame)
        self._key_pts = _key_frame_pts(self._stream)  # sorted, or None where PyAV cannot say
        self.seeks = 0  # how often we had to seek (for tests and benchmarks)
        self.decoded = 0  # frames decoded

    def _restart(self, timestamp: float, slack: float) -> None:
        # Seek to the last key frame at or before timestamp + slack, not timestamp itself: a timestamp a hair
        # before its frame's (float32 timestamps in LeRobot tables) would otherwise land on the key frame
        # before, and every such access would decode one frame more (43% of random accesses did).
        tb = self._stream.time_base
        target = max(0, int((timestamp + slack) / tb))
        self._container.seek(target, stream=self._stream, backward=True, any_frame=False)
        self._frames = self._container.decode(self._stream)
        self._last = None
        self.seeks += 1

    def frame_at(
        self,
        timestamp: float,
        *,
        tolerance: float | None = None,
        fit: tuple[int, int] | None = None,
        fit_mode: ResizeMode = "letterbox",
    ) -> np.ndarray:
        """RGB uint8 [H,W,3] of the frame shown at `timestamp` seconds (within half a frame). With `fit` =
        (height, width), a larger frame comes back already prepared for that input size (`prepare_image`
        with `fit_mode`), scaled while it is converted to RGB; a smaller one comes back as it is."""
        import av

        period = 1.0 / (self.fps or 30.0)
        tol = 0.5 * period if tolerance is None else tolerance
        last_t = None if self._last is None else self._last.time
        if last_t is not None and abs(last_t - timestamp) <= tol:
            return _rgb(self._last, fit, fit_mode)
        slack = 0.5 * min(tol, 0.5 * period)
        if (
            self._frames is None
            or last_t is None
            or timestamp < last_t
            or self._seek_is_shorter(timestamp + slack, last_t, period)
        ):
            self._restart(timestamp, slack)
        try:
            for frame in self._frames:
                self._last = frame
                self.decoded += 1
                if frame.time is None:
                    continue
                if frame.time >= timestamp - tol:
                    if abs(frame.time - timestamp) > tol:
                        break
                    return _rgb(frame, fit, fit_mode)
        except av.FFmpegError as e:
            self._frames = None
            raise DatasetError(f"cannot decode video at {timestamp:.4f}s: {e}", path=self.path) from e
        self._frames = None
        self._last = None
        raise DatasetError(f"no video frame at {timestamp:.4f}s (within {tol:.4f}s)", path=self.path)

    def _seek_is_shorter(self, target: float, last_t: float, period: float) -> bool:
        """Whether to seek rather than decode forward from the frame at `last_t` to `target` seconds: when
        a key frame lies between them beyond the next frame (decoding from it skips the frames before it),
        or, where the key frames are unknown, when the target is more than _FORWARD_DECODE_LIMIT frames
        ahead."""
        if self._key_pts is None:
            return target - last_t > _FORWARD_DECODE_LIMIT * period
        tb = self._stream.time_base
        i = np.searchsorted(self._key_pts, int(target / tb), side="right")  # keys <= target: [:i]
        return i > 0 and self._key_pts[i - 1] > int(last_t / tb) + 1.5 * period / tb  # beyond the next frame

    def close(self) -> None:
        self._container.close()


def _key_frame_pts(stream: Any) -> np.ndarray | None:
    """Sorted pts of the key frames in the container's index (mp4: its sync-sample table), or None where
    PyAV does not expose the index or it marks no key frame."""
    entries = getattr(stream, "index_entries", None)
    keys = [e.timestamp for e in entries or () if e.is_keyframe]
    return np.sort(np.array(keys, dtype=np.int64)) if keys else None


def _rgb(frame: Any, fit: tuple[int, int] | None = None, fit_mode: ResizeMode = "letterbox") -> np.ndarray:
    # One swscale thread: FFmpeg's scaler keeps a thread pool per context, and a process forked while one
    # exists (DataLoader workers) deadlocks in its next conversion.
    if fit is not None:
        nh, nw = fitted_size(frame.height, frame.width, fit, fit_mode)
        if nh < frame.height and nw < frame.width:
            scaled = frame.reformat(width=nw, height=nh, format="rgb24", interpolation="AREA", threads=1)
            image = scaled.to_ndarray()
            return pad_letterbox(image, fit) if fit_mode == "letterbox" else image
    return frame.reformat(format="rgb24", threads=1).to_ndarray()


class DecoderPool:
    """One open decoder per file, least recently used closed first (a worker reads many files)."""

    def __init__(self, max_open: int = 16) -> None:
        self.max_open = max_open
        self._decoders: OrderedDict[Path, VideoDecoder] = OrderedDict()

    def get(self, path: Path) -> VideoDecoder:
        dec = self._decoders.pop(path, None)
        if dec is None:
            dec = VideoDecoder(path)
            while len(self._decoders) >= self.max_open:
                self._decoders.popitem(last=False)[1].close()
        self._decoders[path] = dec
        return dec

    def close(self) -> None:
        for dec in self._decoders.values():
            dec.close()
        self._decoders.clear()


def encode_video(
    path: str | Path, frames: np.ndarray, *, fps: float, codec: str = "h264", **kwargs: object
) -> None:
    """Write all of `frames` (uint8 [N,H,W,3]) to one mp4 file."""
    n, h, w, _ = frames.shape
    with VideoEncoder(path, fps=fps, width=w, height=h, codec=codec, **kwargs) as enc:  # type: ignore[arg-type]
        for f in frames:
            enc.add(f)
