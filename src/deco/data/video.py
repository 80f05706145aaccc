"""MP4 video through PyAV: an encoder that appends frames, and a decoder that reads frames by timestamp.

Encoding: H.264 (libx264, yuv420p, CRF 18, no B-frames, a key frame every 2 frames like LeRobot's own
encoder, so that random access decodes at most one extra frame) by default; AV1 (libsvtav1) on request. Decoding:
whatever this FFmpeg build decodes; in particular H.264 and AV1 (dav1d), LeRobot's default.

A decoder keeps its container open and remembers where it is: reading the next frame (or one a little
ahead) decodes forward without seeking; only a jump backwards or far ahead seeks to a key frame.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from fractions import Fraction
from pathlib import Path

import numpy as np

from deco.data.errors import DatasetError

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
        self.seeks = 0  # how often we had to seek (for tests and benchmarks)

    def _restart(self, timestamp: float) -> None:
        tb = self._stream.time_base
        self._container.seek(max(0, int(timestamp / tb)), stream=self._stream, backward=True, any_frame=False)
        self._frames = self._container.decode(self._stream)
        self._last = None
        self.seeks += 1

    def frame_at(self, timestamp: float, *, tolerance: float | None = None) -> np.ndarray:
        """RGB uint8 [H,W,3] of the frame shown at `timestamp` seconds (within half a frame)."""
        import av

        period = 1.0 / (self.fps or 30.0)
        tol = 0.5 * period if tolerance is None else tolerance
        last_t = None if self._last is None else self._last.time
        if last_t is not None and abs(last_t - timestamp) <= tol:
            return _rgb(self._last)
        if (
            self._frames is None
            or last_t is None
            or timestamp < last_t
            or timestamp - last_t > _FORWARD_DECODE_LIMIT * period
        ):
            self._restart(timestamp)
        try:
            for frame in self._frames:
                self._last = frame
                if frame.time is None:
                    continue
                if frame.time >= timestamp - tol:
                    if abs(frame.time - timestamp) > tol:
                        break
                    return _rgb(frame)
        except av.FFmpegError as e:
            self._frames = None
            raise DatasetError(f"cannot decode video at {timestamp:.4f}s: {e}", path=self.path) from e
        self._frames = None
        self._last = None
        raise DatasetError(f"no video frame at {timestamp:.4f}s (within {tol:.4f}s)", path=self.path)

    def close(self) -> None:
        self._container.close()


def _rgb(frame: object) -> np.ndarray:
    # One swscale thread: FFmpeg's scaler keeps a thread pool per context, and a process forked while one
    # exists (DataLoader workers) deadlocks in its next conversion.
    return frame.reformat(format="rgb24", threads=1).to_ndarray()  # type: ignore[attr-defined]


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
