"""The logbook's `probe` and `probe-classes` tables: the learning benchmark on `probe_button` alone.

    python results/learning-probe/table.py     # writes probe.readme.json and probe-classes.readme.json
    python benchmarks/readme_tables.py probe results/learning-probe/probe.readme.json
    python benchmarks/readme_tables.py probe-classes results/learning-probe/probe-classes.readme.json

This folder holds runs/probe's cells, evaluation reports and training metrics (60 demonstrations of
`probe_button` at 2640bd7; DECO, DECO.p on it, DECO.p-blind on it; every policy on the same 100 evaluation
seeds from 100,000, DECO.p once more with its taxels hidden) and the experts' reports on those seeds.
`probe` has a row per evaluation with its stages and outcomes; `probe-classes` splits each evaluation by
the sample's drawn class, which says whether a policy's successes follow what it felt.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

HERE = Path(__file__).parent
TASK = "probe_button"
CLASSES = ("soft", "medium", "hard")
EXPERTS = [
    ("touch expert", HERE / "experts" / "expert_probe_button" / "eval_info.json"),
    ("touch-blind expert", HERE / "experts" / "blind_probe_button" / "eval_info.json"),
]
# row label, the benchmark's evaluation folder (under evals/), its training cell's policy
POLICIES = [
    ("DECO", "DECO", "DECO"),
    ("DECO.p", "DECO.p", "DECO.p"),
    ("DECO.p, touch hidden", "DECO.p-touch-hidden", "DECO.p"),
    ("DECO.p-blind", "DECO.p-blind", "DECO.p-blind"),
]


def load(path: Path):
    """Another results folder's table script, as a module."""
    spec = importlib.util.spec_from_file_location(f"{path.parent.name}_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def reports() -> list[tuple[str, Path, str | None]]:
    """(row label, evaluation report, training cell's policy or None for an expert) of every row that ran."""
    rows = [(label, path, None) for label, path in EXPERTS]
    rows += [(label, HERE / "evals" / folder / TASK / "eval_info.json", cell) for label, folder, cell in POLICIES]
    return [r for r in rows if r[1].is_file()]


def params(policy: str | None) -> str:
    if policy is None:
        return ""
    cell = json.loads((HERE / "cells" / f"train__{policy}.json").read_text())
    return f"{cell['params_trainable']:,}"


def by_class(path: Path) -> list[str]:
    """Successes per drawn class, then the failures' kinds, of one evaluation report."""
    episodes = json.loads(path.read_text())["episodes"]
    cells = []
    for c in range(len(CLASSES)):
        mine = [e for e in episodes if int(e["drawn"]["stiffness_class"]) == c]
        cells.append(f"{sum(e['success'] for e in mine)}/{len(mine)}")
    failures: dict[str, int] = {}
    for e in episodes:
        if not e["success"]:
            kind = e["failure"] or "timeout"
            failures[kind] = failures.get(kind, 0) + 1
    cells.append(", ".join(f"{k} {v}" for k, v in sorted(failures.items())) or "none")
    return cells


def main() -> None:
    write = load(HERE.parent / "learning-current" / "table.py").write
    rows = [
        {"label": label, "eval_info": str(path.relative_to(HERE)), "extra": {"trainable params": params(cell)}}
        for label, path, cell in reports()
    ]
    write("probe", {"evals": rows, "outcomes": True}, HERE)
    columns = ["policy", *(f"{c} samples" for c in CLASSES), "failures"]
    split = [[label, *by_class(path)] for label, path, _ in reports()]
    write("probe-classes", {"columns": columns, "align": ["left", "right", "right", "right", "left"], "rows": split}, HERE)


if __name__ == "__main__":
    main()
