"""Finding DECO-50 episodes under a root and reading their files: episode folders, or archives of them.

An episode is a folder holding `data.json` and/or `data.pkl`, `colors/` and `tactiles/`; it may sit on
disk or inside a `.tar` / `.tar.gz` (the released dataset: `taskN/data-tN-M/episode_XXXX.tar.gz` holding
`episode_XXXX/...`), which is read in place through `deco.data.archive`. Frame ids may have any width
(`644_color_0.jpg` or `000644_color_0.jpg`); each episode's files are listed once, when it is found, and
kept as the id width per stream (folders) or the member offsets per frame (archives), so that reading a
frame formats or seeks, never lists.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from deco.data.archive import ArchiveFiles, ArchiveIndex, is_archive
from deco.data.deco50_table import TABLE_FILES, EpisodeTable, read_table
from deco.data.errors import DatasetError

COLOR_RE = re.compile(r"^(\d+)_color_(\d+)\.jpg$")
TACTILE_RE = re.compile(r"^(\d+)_(\w+?)_ee_tactile\.npy$")


@dataclass
class Episode:
    """One episode's table and where its per-frame files are."""

    name: str  # path relative to the root, for messages
    where: str  # the folder, or "archive.tar.gz:inner/folder", for messages
    group: str  # sub-task folder relative to the root ("" when episodes sit at the root)
    table: EpisodeTable
    folder: Path | None = None  # an episode on disk
    archive: Path | None = None  # or one inside an archive
    inner: str = ""  # its folder inside the archive ("" at the archive's root)
    id_width: dict[str, int] = field(default_factory=dict)  # stream -> zero-padded id width (0: none)
    offsets: dict[str, np.ndarray] = field(default_factory=dict)  # stream -> [N,2] (offset, size)

    @property
    def state(self) -> np.ndarray:
        return self.table.state

    @property
    def action(self) -> np.ndarray:
        return self.table.action

    def file_name(self, stream: str, frame: int) -> str:
        """colors/<id>_color_<v>.jpg or tactiles/<id>_<sensor>_ee_tactile.npy of `frame`."""
        w = self.id_width[stream]
        return stream.replace("*", f"{frame:0{w}d}" if w else str(frame))

    def describe(self, rel: str) -> str:
        return (
            str(self.folder / rel) if self.folder is not None else f"{self.archive}:{_join(self.inner, rel)}"
        )

    def read(self, stream: str, frame: int, pool: ArchiveFiles) -> bytes | Path:
        """A frame's file: its path on disk, or its bytes from the archive."""
        if self.folder is not None:
            return self.folder / self.file_name(stream, frame)
        off, size = (int(x) for x in self.offsets[stream][frame])
        return pool.read_at(self.archive, off, size)  # type: ignore[arg-type]


def color_stream(view: int) -> str:
    return f"colors/*_color_{view}.jpg"


def tactile_stream(sensor: str) -> str:
    return f"tactiles/*_{sensor}_ee_tactile.npy"


def _join(a: str, b: str) -> str:
    return f"{a}/{b}" if a else b


def find_episodes(root: Path) -> list[tuple[str, Path, str | None]]:
    """(name, folder or archive, inner folder) of every episode under root, sorted; hidden names skipped.

    An episode folder holds no episodes; an archive may hold one or several episode folders."""
    if root.is_file():
        return [(_strip_archive(root.name), root, None)] if is_archive(root) else []
    if any((root / t).is_file() for t in TABLE_FILES):
        return [(root.name, root, "")]
    found: list[tuple[str, Path, str | None]] = []
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        if any(t in filenames for t in TABLE_FILES):
            found.append((here.relative_to(root).as_posix(), here, ""))
            dirnames[:] = []
            continue
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for f in sorted(filenames):
            if not f.startswith(".") and is_archive(here / f):
                found.append(((here / _strip_archive(f)).relative_to(root).as_posix(), here / f, None))
    return sorted(found, key=lambda x: x[0])


def _strip_archive(name: str) -> str:
    for suffix in (".tar.gz", ".tgz", ".tar"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name


def load_folder_episode(name: str, folder: Path, group: str, views: int, sensors: tuple[str, ...]) -> Episode:
    names = os.listdir(folder)
    table = read_table(lambda f: (folder / f).read_bytes(), names, str(folder), name)
    ep = Episode(name=name, where=str(folder), group=group, table=table, folder=folder)
    listing: dict[str, list[str]] = {}
    for sub in ("colors", "tactiles"):
        d = folder / sub
        listing[sub] = os.listdir(d) if d.is_dir() else []
        if not d.is_dir() and (sub == "colors" or sensors):
            raise DatasetError(f"missing folder {sub}/", path=d, episode=name)
    _index_streams(ep, listing, views, sensors, None)
    return ep


def load_archive_episodes(
    name: str, archive: Path, group: str, views: int, sensors: tuple[str, ...]
) -> list[Episode]:
    """Every episode folder inside `archive` (usually one)."""
    index = ArchiveIndex.load(archive)
    inners = sorted({n.rpartition("/")[0] for n in index.members if n.rpartition("/")[2] in TABLE_FILES})
    if not inners:
        raise DatasetError(
            f"the archive holds no episode folder (no {' or '.join(TABLE_FILES)})", path=archive, episode=name
        )
    out = []
    pool = ArchiveFiles(max_open=1)
    try:
        for inner in inners:
            ep_name = name if len(inners) == 1 else f"{name}/{inner}"
            prefix = _join(inner, "")
            files = {n[len(prefix) :]: m for n, m in index.members.items() if n.startswith(prefix)}
            top = [n for n in files if "/" not in n]
            where = f"{archive}:{inner}" if inner else str(archive)
            table = read_table(
                lambda f, files=files: pool.read_at(archive, files[f].offset, files[f].size),
                top,
                where,
                ep_name,
            )
            ep = Episode(ep_name, where, group, table, archive=archive, inner=inner)
            listing: dict[str, list[str]] = {"colors": [], "tactiles": []}
            for n in files:
                sub, _, base = n.partition("/")
                if sub in listing and "/" not in base:
                    listing[sub].append(base)
            if not listing["colors"]:
                raise DatasetError("missing folder colors/", path=f"{where}/colors", episode=ep_name)
            if sensors and not listing["tactiles"]:
                raise DatasetError("missing folder tactiles/", path=f"{where}/tactiles", episode=ep_name)
            _index_streams(ep, listing, views, sensors, {n: (m.offset, m.size) for n, m in files.items()})
            out.append(ep)
    finally:
        pool.close()
    return out


def _index_streams(
    ep: Episode,
    listing: dict[str, list[str]],
    views: int,
    sensors: tuple[str, ...],
    members: dict[str, tuple[int, int]] | None,
) -> None:
    """Every frame 0..N-1 must have its JPEG per view and .npy per sensor, and nothing beyond; record the
    id width of each stream (and the member offsets, for an archive)."""
    n = len(ep.state)
    ids: dict[str, dict[int, str]] = {}
    for fname in listing["colors"]:
        m = COLOR_RE.match(fname)
        if m:
            ids.setdefault(color_stream(int(m.group(2))), {})[int(m.group(1))] = m.group(1)
    for fname in listing["tactiles"]:
        m = TACTILE_RE.match(fname)
        if m and m.group(2) in sensors:
            ids.setdefault(tactile_stream(m.group(2)), {})[int(m.group(1))] = m.group(1)
    expected = [color_stream(v) for v in range(views)] + [tactile_stream(s) for s in sensors]
    frames = set(range(n))
    for key in expected:
        have = ids.get(key, {})
        if set(have) != frames:
            missing = sorted(frames - set(have))
            extra = sorted(set(have) - frames)
            detail = f"first missing frame {missing[0]}" if missing else f"extra frames from {extra[0]}"
            frame = (missing or extra)[0]
            w = len(next(iter(have.values()))) if have else 3  # the width the other files use
            example = key.replace("*", have.get(frame, f"{frame:0{w}d}"))
            raise DatasetError(
                f"stream lengths disagree: {ep.table.source.rpartition('/')[2]} has {n} rows but {key} has "
                f"{len(have)} files ({detail})",
                path=ep.describe(example),
                episode=ep.name,
                frame=frame,
            )
        widths = {len(s) for s in have.values()}
        if len(widths) == 1 and all(len(str(f)) <= min(widths) for f in have):
            width = widths.pop()
        elif all(s == str(f) for f, s in have.items()):
            width = 0
        else:
            raise DatasetError(
                f"{key} mixes frame id widths {sorted(widths)}",
                path=ep.describe(key.split("/")[0]),
                episode=ep.name,
            )
        ep.id_width[key] = width
        if members is not None:
            ep.offsets[key] = np.array([members[ep.file_name(key, f)] for f in range(n)], dtype=np.int64)
