"""Atomic file writes: a reader, in this process or another, sees the old file or the new one, never half.

Each write goes to a uniquely named `.NAME.*.tmp` file next to the target and is renamed over it
(`os.replace`, atomic on POSIX and Windows). `durable=True` also fsyncs the file before the rename, for
what must survive a power cut (checkpoints). What a killed write leaves is a `.NAME.*.tmp` file, which
`deco.checkpoint.remove_stale_staging` clears. The lowest layer of the package: it imports nothing of it.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any


def write_bytes(path: str | Path, data: bytes, *, durable: bool = False) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text(path: str | Path, text: str, *, durable: bool = False) -> None:
    write_bytes(path, text.encode("utf-8"), durable=durable)


def write_json(path: str | Path, obj: Any, *, indent: int = 2, durable: bool = False) -> None:
    write_text(path, json.dumps(obj, indent=indent), durable=durable)
