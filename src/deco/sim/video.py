"""Episode videos: RGB frames to an mp4 file through PyAV (H.264), written atomically."""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from deco.constants import FPS


def write_video(path: str | Path, frames: Iterable[np.ndarray], fps: float = FPS, crf: int = 23) -> Path:
    """Encode uint8 [H, W, 3] frames (all the same size, even H and W) to `path`; returns the path.

    The file is written under a temporary name and renamed, so a crash never leaves a truncated video.
    """
    from deco.data.video import VideoEncoder

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:8]}.partial{path.suffix}")
    encoder = None
    try:
        for i, frame in enumerate(frames):
            frame = np.asarray(frame)
            if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
                raise ValueError(f"video frame {i} must be uint8 [H, W, 3]; got {frame.dtype} {frame.shape}")
            if encoder is None:
                h, w = frame.shape[:2]
                encoder = VideoEncoder(tmp, fps=fps, width=w, height=h, crf=crf, gop=30)
            encoder.add(frame)
        if encoder is None:
            raise ValueError(f"no frames to write to {path}")
        encoder.close()
        os.replace(tmp, path)
    finally:
        if encoder is not None:
            encoder.close()
        tmp.unlink(missing_ok=True)
    return path
