"""The per-episode table of the DECO-50 layout: `data.json` or `data.pkl`, one row per frame.

Columns `index, left_action, right_action, head_action, left_obs, right_obs, head_obs, condition_indx`;
obs and action are the 13 + 13 + 2 parts of the 28-D vectors in `deco.constants` order. The released
dataset ships both files; `data.json` is read when it holds those columns (no unpickling at all), else
`data.pkl` through the restricted unpickler. A JSON table may be a dict of lists, or any of pandas'
`to_json` orients (columns, index, records, split).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from deco.constants import HEAD_SLICE, LEFT_SLICE, RIGHT_SLICE
from deco.data.errors import DatasetError
from deco.data.safe_pickle import safe_loads_pickle
from deco.data.source import check_finite

TABLE_FILE = "data.pkl"
JSON_TABLE_FILE = "data.json"
TABLE_FILES = (JSON_TABLE_FILE, TABLE_FILE)
OBS_COLUMNS = ("left_obs", "right_obs", "head_obs")
ACTION_COLUMNS = ("left_action", "right_action", "head_action")
TASK_COLUMN = "condition_indx"
PART_SLICES = (LEFT_SLICE, RIGHT_SLICE, HEAD_SLICE)
_NEEDED = (*OBS_COLUMNS, *ACTION_COLUMNS)


@dataclass
class EpisodeTable:
    state: np.ndarray  # [N,28] float32
    action: np.ndarray  # [N,28] float32
    task: np.ndarray | None  # [N] int64 from condition_indx, None when the column is missing
    source: str  # the file it came from, for messages


def make_table(state: np.ndarray, action: np.ndarray, task_index: int) -> Any:
    """The DataFrame `write_episode` stores as data.pkl."""
    import pandas as pd

    n = len(state)
    columns: dict[str, Any] = {"index": np.arange(n)}
    for name, part in zip(ACTION_COLUMNS, PART_SLICES):
        columns[name] = [row.tolist() for row in action[:, part]]
    for name, part in zip(OBS_COLUMNS, PART_SLICES):
        columns[name] = [row.tolist() for row in state[:, part]]
    columns[TASK_COLUMN] = np.full(n, int(task_index), dtype=np.int64)
    return pd.DataFrame(columns)


def read_table(read: Callable[[str], bytes], names: Sequence[str], where: str, episode: str) -> EpisodeTable:
    """The episode table from `data.json` (when it holds the columns) or `data.pkl`; `read(name)` gives a
    file's bytes, `names` are the files there, `where` names the episode folder or archive in errors."""
    if JSON_TABLE_FILE in names:
        path = f"{where}/{JSON_TABLE_FILE}"
        try:
            table = _json_table(read(JSON_TABLE_FILE), path, episode)
            missing = [c for c in _NEEDED if c not in table]
            if missing:
                raise DatasetError(
                    f"data.json has no columns {missing}; columns: {sorted(table)}",
                    path=path,
                    episode=episode,
                )
        except DatasetError:
            if TABLE_FILE not in names:
                raise
            table = None  # data.json does not hold the table: read data.pkl
        if table is not None:
            return _parse(table, path, episode)  # it does: its errors are the episode's errors
    path = f"{where}/{TABLE_FILE}"
    try:
        obj = safe_loads_pickle(read(TABLE_FILE), path)
    except DatasetError as e:
        raise DatasetError(e.reason, path=path, episode=episode) from e
    return _parse(_as_table(obj, path, episode), path, episode)


def _json_table(data: bytes, path: str, episode: str) -> dict[str, Any]:
    try:
        obj = json.loads(data)
    except (ValueError, RecursionError) as e:
        raise DatasetError(f"data.json is not JSON: {e}", path=path, episode=episode) from e
    if isinstance(obj, dict) and set(obj) >= {"columns", "data"} and isinstance(obj["data"], list):
        cols = obj["columns"]  # orient="split"
        return {str(c): [row[i] for row in obj["data"]] for i, c in enumerate(cols)}
    if isinstance(obj, list) and all(isinstance(r, dict) for r in obj):  # orient="records"
        keys = list(obj[0]) if obj else []
        return {str(k): [r.get(k) for r in obj] for k in keys}
    if isinstance(obj, dict):
        if obj and all(isinstance(v, dict) for v in obj.values()):
            if any(c in obj for c in _NEEDED):  # orient="columns": {column: {row: value}}
                return {k: [v[r] for r in sorted(v, key=_row_key)] for k, v in obj.items()}
            rows = [obj[r] for r in sorted(obj, key=_row_key)]  # orient="index": {row: {column: value}}
            keys = list(rows[0]) if rows else []
            return {str(k): [r.get(k) for r in rows] for k in keys}
        return obj  # a dict of lists
    raise DatasetError(
        f"data.json must hold a table (a dict of columns or a list of rows); found {type(obj).__name__}",
        path=path,
        episode=episode,
    )


def _row_key(r: str) -> Any:
    return (0, int(r)) if str(r).lstrip("-").isdigit() else (1, str(r))


def _as_table(obj: Any, path: str, episode: str) -> Mapping[str, Any]:
    if isinstance(obj, Mapping):
        return obj
    if hasattr(obj, "columns") and hasattr(obj, "__getitem__"):  # a DataFrame
        wanted = {*_NEEDED, TASK_COLUMN}
        return {str(c): (obj[c].tolist() if str(c) in wanted else None) for c in obj.columns}
    raise DatasetError(
        f"data.pkl must hold a DataFrame or a dict of lists; found {type(obj).__name__}",
        path=path,
        episode=episode,
    )


def _parse(table: Mapping[str, Any], path: str, episode: str) -> EpisodeTable:
    state = _vectors(table, OBS_COLUMNS, path, episode)
    action = _vectors(table, ACTION_COLUMNS, path, episode)
    if len(state) != len(action):
        raise DatasetError(f"{len(state)} obs rows but {len(action)} action rows", path=path, episode=episode)
    if len(state) == 0:
        raise DatasetError("the table has no rows", path=path, episode=episode)
    task = None
    if TASK_COLUMN in table:
        col = table[TASK_COLUMN]
        try:
            task = np.asarray(col, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as e:
            raise DatasetError(
                f"{TASK_COLUMN} must be one integer per row: {e}", path=path, episode=episode
            ) from e
        if len(task) != len(state):
            raise DatasetError(
                f"{TASK_COLUMN} has {len(task)} values for {len(state)} rows", path=path, episode=episode
            )
        bad = ~np.isfinite(task) | (task < 0) | (task != np.round(task))
        if bad.any():
            f = int(np.argmax(bad))
            raise DatasetError(
                f"{TASK_COLUMN} must hold integers >= 0; found {task[f]}", path=path, episode=episode, frame=f
            )
        task = task.astype(np.int64)
    return EpisodeTable(state=state, action=action, task=task, source=path)


def _vectors(table: Mapping[str, Any], keys: tuple[str, ...], path: str, episode: str) -> np.ndarray:
    parts = []
    for key, part in zip(keys, PART_SLICES):
        if key not in table:
            raise DatasetError(
                f"the table has no column {key!r}; columns: {sorted(table)}", path=path, episode=episode
            )
        col = table[key]
        width = part.stop - part.start
        if isinstance(col, (str, bytes, Mapping)) or not hasattr(col, "__iter__"):
            raise DatasetError(
                f"column {key!r} must be a sequence of rows; found {type(col).__name__}",
                path=path,
                episode=episode,
            )
        rows = []
        for f, cell in enumerate(col):
            try:
                if isinstance(cell, (str, bytes, Mapping)):
                    raise TypeError(f"a {type(cell).__name__}")
                row = np.asarray(cell, dtype=np.float64).reshape(-1)
            except (TypeError, ValueError) as e:
                raise DatasetError(
                    f"column {key!r} must hold {width} numbers per row; found {e}",
                    path=path,
                    episode=episode,
                    frame=f,
                ) from e
            if row.size != width:
                raise DatasetError(
                    f"column {key!r} must hold {width} values per row; found {row.size}",
                    path=path,
                    episode=episode,
                    frame=f,
                )
            rows.append(row)
        parts.append(np.stack(rows) if rows else np.zeros((0, width)))
    lengths = {len(p) for p in parts}
    if len(lengths) != 1:
        raise DatasetError(
            f"columns {keys} have different row counts {sorted(lengths)}", path=path, episode=episode
        )
    out = np.concatenate(parts, axis=1).astype(np.float32)
    check_finite(out, f"{'+'.join(keys)} (28-D)", path=path, episode=episode)
    return out
