"""Members of a `.tar` or `.tar.gz` archive, read in place by name (no extraction).

DECO-50 is released as one archive per episode (hundreds of MB each). The first time an archive is
opened, one pass over it lists its members (name -> offset, size in the uncompressed tar) and, for
`.tar.gz`, records gzip seek points every `GZIP_SPACING` bytes (`indexed_gzip`, the zran technique);
both are saved in the index cache, so later opens, in any process, read no more than the cache entry.
A member is then read by seeking: directly in a `.tar`, from the nearest seek point in a `.tar.gz`
(at most `GZIP_SPACING` bytes decompressed per read).

The cache is `$DECO_CACHE_DIR/archive-index` (default `~/.cache/deco/archive-index`); an entry is keyed by
the archive's absolute path, size and modification time, so a changed archive is indexed again. Where
the cache cannot be written, the index is kept in memory only.
"""

from __future__ import annotations

import hashlib
import json
import os
import tarfile
import uuid
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from deco.data.errors import DatasetError

ARCHIVE_SUFFIXES = (".tar", ".tar.gz", ".tgz")
# Bytes of uncompressed data between gzip seek points: a read inflates half of this on average. Each
# point keeps a 32 KiB window, so the index is ~3% of the archive; 1 MiB reads ~50 frames/s per process
# (two 68 KiB views each), where a `.tar` (the same archive gunzipped, still read in place) needs no
# seek points at all and reads as fast as a folder.
GZIP_SPACING = 1024**2
_READ_BUFFER = 128 * 1024  # read-ahead after a seek (indexed_gzip's default, 4 x spacing, re-inflates more)
_INDEX_VERSION = 1


def is_archive(path: Path) -> bool:
    return path.is_file() and path.name.endswith(ARCHIVE_SUFFIXES)


def _is_gzip(path: Path) -> bool:
    with open(path, "rb") as f:
        return f.read(2) == b"\x1f\x8b"


def cache_dir() -> Path:
    base = os.environ.get("DECO_CACHE_DIR")
    return (Path(base) if base else Path.home() / ".cache" / "deco") / "archive-index"


def _cache_entry(path: Path) -> Path:
    st = path.stat()
    key = hashlib.sha256(f"{path}\0{st.st_size}\0{st.st_mtime_ns}".encode()).hexdigest()[:32]
    return cache_dir() / f"{key}.json"


@dataclass(frozen=True)
class Member:
    offset: int  # of the member's data in the uncompressed tar stream
    size: int


class ArchiveIndex:
    """Where each regular file of one archive lies; built once per archive and cached."""

    def __init__(self, path: Path, members: dict[str, Member], gzip_index: Path | None, gzipped: bool):
        self.path = path
        self.members = members
        self.gzip_index = gzip_index  # seek points file of a .tar.gz (None: build them on first read)
        self.gzipped = gzipped

    @classmethod
    def load(cls, path: str | Path) -> ArchiveIndex:
        path = Path(path).resolve()
        entry = _cache_entry(path)
        gz_entry = entry.with_suffix(".gzidx")
        if entry.is_file():
            try:
                meta = json.loads(entry.read_text())
                if meta.get("version") == _INDEX_VERSION and meta.get("archive") == str(path):
                    members = {k: Member(int(o), int(s)) for k, (o, s) in meta["members"].items()}
                    gz = gz_entry if meta["gzipped"] and gz_entry.is_file() else None
                    if not meta["gzipped"] or gz is not None:
                        return cls(path, members, gz, bool(meta["gzipped"]))
            except (OSError, ValueError, KeyError, TypeError):
                pass  # a damaged cache entry is rebuilt
        return cls._build(path, entry, gz_entry)

    @classmethod
    def _build(cls, path: Path, entry: Path, gz_entry: Path) -> ArchiveIndex:
        gzipped = _is_gzip(path)
        members: dict[str, Member] = {}
        fobj = _open_stream(path, gzipped, None)
        try:
            with tarfile.open(fileobj=fobj, mode="r:") as tar:
                for m in tar:
                    if m.isfile():
                        members[m.name.removeprefix("./")] = Member(m.offset_data, m.size)
            if gzipped:
                fobj.seek(0, os.SEEK_END)  # completes the seek points up to the end of the stream
        except (tarfile.TarError, OSError, EOFError, ValueError) as e:
            raise DatasetError(f"cannot read archive: {type(e).__name__}: {e}", path=path) from e
        else:
            saved_gz = _save_index(path, gzipped, members, fobj, entry, gz_entry)
        finally:
            fobj.close()
        return cls(path, members, saved_gz, gzipped)


def _open_stream(path: Path, gzipped: bool, gz_index: Path | None) -> BinaryIO:
    if not gzipped:
        return open(path, "rb")
    import indexed_gzip

    kw: dict[str, Any] = {"spacing": GZIP_SPACING, "drop_handles": False, "buffer_size": _READ_BUFFER}
    if gz_index is not None:
        kw["index_file"] = str(gz_index)
    return indexed_gzip.IndexedGzipFile(str(path), **kw)


def _save_index(
    path: Path, gzipped: bool, members: dict[str, Member], fobj: Any, entry: Path, gz_entry: Path
) -> Path | None:
    """Write the cache entry atomically; returns the seek-points file, None when the cache is not
    writable (the index then lives only in this process)."""
    tag = uuid.uuid4().hex[:8]
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        if gzipped:
            tmp_gz = gz_entry.with_name(f".{gz_entry.name}.{tag}")
            fobj.export_index(str(tmp_gz))
            os.replace(tmp_gz, gz_entry)
        meta = {
            "version": _INDEX_VERSION,
            "archive": str(path),
            "gzipped": gzipped,
            "members": {k: [m.offset, m.size] for k, m in members.items()},
        }
        tmp = entry.with_name(f".{entry.name}.{tag}")
        tmp.write_text(json.dumps(meta))
        os.replace(tmp, entry)
    except OSError:
        return None
    return gz_entry if gzipped else None


class ArchiveFiles:
    """Open archives of one process, least recently used closed first; reads members by name."""

    def __init__(self, max_open: int = 8) -> None:
        self.max_open = max_open
        self._open: OrderedDict[Path, BinaryIO] = OrderedDict()

    def read_at(self, archive: Path, offset: int, size: int) -> bytes:
        """`size` bytes at `offset` of the uncompressed tar stream of `archive`."""
        f = self._open.get(archive)
        if f is None:
            gzipped = _is_gzip(archive)
            gz_index = _cache_entry(archive.resolve()).with_suffix(".gzidx") if gzipped else None
            f = _open_stream(
                archive, gzipped, gz_index if gz_index is not None and gz_index.is_file() else None
            )
            self._open[archive] = f
            while len(self._open) > self.max_open:
                self._open.popitem(last=False)[1].close()
        self._open.move_to_end(archive)
        try:
            f.seek(offset)
            data = f.read(size)
        except (OSError, EOFError, ValueError) as e:
            raise DatasetError(f"cannot read archive: {type(e).__name__}: {e}", path=archive) from e
        if len(data) != size:
            raise DatasetError(f"archive ends inside a member: {len(data)} of {size} bytes", path=archive)
        return data

    def close(self) -> None:
        for f in self._open.values():
            f.close()
        self._open.clear()
