"""The logbook's `longer-pick`, `longer-lid` and `stagger` tables: runs on runs/pick3's recipe, each beside it.

    python results/learning-longer/tables.py     # writes the three *.readme.json from the evaluation reports
    python benchmarks/readme_tables.py longer-pick results/learning-longer/longer-pick.readme.json
    python benchmarks/readme_tables.py longer-lid results/learning-longer/longer-lid.readme.json
    python benchmarks/readme_tables.py stagger results/learning-stagger/stagger.readme.json

`longer-*`: this folder's run (runs/pick5k) trained on runs/pick3's demonstrations, copied (40 of
`pick_place` at 001d5e3 and runs/tri's 40 of `lid_press`), with one change to the recipe: DECO 5000 steps
instead of 2000, the adapter on it 2500. `stagger`: results/learning-stagger/'s run (runs/stagger), 40 new
`pick_place` demonstrations at 4c35412 (one hand starting up to 15 control steps after the other) and the
same `lid_press` ones, DECO 2000 steps. Each table: the experts, the run's policies, then runs/pick3's
(results/learning-drag-goal/), all on the same 100 evaluation seeds per task (from 100,000).
results/learning-drag-goal/table.py builds its two tables with the same `evals` and `write`.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

RESULTS = Path(__file__).parents[1]
LONGER, STAGGER = RESULTS / "learning-longer", RESULTS / "learning-stagger"
SHORTER = RESULTS / "learning-drag-goal"
LID_EXPERTS = [
    (f"{label} expert", RESULTS / "learning-current" / "experts" / f"{name}_lid_press" / "eval_info.json")
    for label, name in (("touch", "expert"), ("touch-blind", "blind"))
]
# table: (its folder, task, the experts' (label, report), the runs' (folder, row suffix), the policies)
TABLES = {
    "longer-pick": (
        LONGER,
        "pick_place",
        [("touch expert", SHORTER / "experts" / "expert_pick_place" / "eval_info.json")],
        [(LONGER, ""), (SHORTER, " (runs/pick3)")],
        ("DECO", "DECO.p", "DP", "ACT"),
    ),
    "longer-lid": (
        LONGER,
        "lid_press",
        LID_EXPERTS,
        [(LONGER, ""), (SHORTER, " (runs/pick3)")],
        ("DECO", "DECO.p", "DP"),
    ),
    "stagger": (
        STAGGER,
        "pick_place",
        [
            ("touch expert, hands staggered", STAGGER / "experts" / "expert_pick_place" / "eval_info.json"),
            (
                "touch expert, hands in step (001d5e3)",
                SHORTER / "experts" / "expert_pick_place" / "eval_info.json",
            ),
        ],
        [
            (STAGGER, ", hands staggered"),
            (SHORTER, ", hands in step (runs/pick3)"),
            (LONGER, ", hands in step"),
        ],
        ("DECO",),
    ),
}


def trained(folder: Path, policy: str) -> tuple[str, str]:
    """Trainable parameters and training steps of a run's policy, from its training cell."""
    cell = json.loads((folder / "cells" / f"train__{policy}.json").read_text())
    return f"{cell['params_trainable']:,}", f"{cell['steps']} steps"


def relative(path: Path, home: Path) -> str:
    return str(path.relative_to(home) if path.is_relative_to(home) else Path("..", path.relative_to(RESULTS)))


def evals(
    home: Path,
    task: str,
    experts: list[tuple[str, Path]],
    runs: list[tuple[Path, str]],
    policies: tuple[str, ...],
    steps: bool = True,
) -> list[dict]:
    """`readme_tables` "evals" rows of one table: the experts, then each run's policies evaluated on its task,
    each labelled with its training steps unless `steps` is false."""
    rows = [
        {"label": label, "eval_info": relative(path, home), "extra": {"trainable params": ""}}
        for label, path in experts
    ]
    for folder, suffix in runs:
        for policy in policies:
            path = folder / "evals" / policy / task / "eval_info.json"
            if path.is_file():
                params, trained_for = trained(folder, policy)
                rows.append(
                    {
                        "label": f"{policy}, {trained_for}{suffix}" if steps else policy + suffix,
                        "eval_info": relative(path, home),
                        "extra": {"trainable params": params},
                    }
                )
    return rows


def load(path: Path):
    """Another results folder's table script, as a module."""
    spec = importlib.util.spec_from_file_location(f"{path.parent.name}_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def write(name: str, home: Path, rows: list[dict]) -> None:
    """HOME/NAME.readme.json from "evals" rows, with the README's current table's writer (which keeps the
    provenance written by hand)."""
    load(RESULTS / "learning-current" / "table.py").write(name, {"evals": rows, "outcomes": True}, home)


def main() -> None:
    for name, (home, task, experts, runs, policies) in TABLES.items():
        if home.is_dir():
            write(name, home, evals(home, task, experts, runs, policies))


if __name__ == "__main__":
    main()
