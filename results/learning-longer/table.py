"""The logbook's `longer-pick` and `longer-lid` tables: the vision base trained 5000 steps, beside 2000.

    python results/learning-longer/table.py     # writes both *.readme.json from the evaluation reports
    python benchmarks/readme_tables.py longer-pick results/learning-longer/longer-pick.readme.json
    python benchmarks/readme_tables.py longer-lid results/learning-longer/longer-lid.readme.json

This folder's run (runs/pick5k) trained on runs/pick3's demonstrations, copied (40 of `pick_place` at
001d5e3 and runs/tri's 40 of `lid_press`), with one change to the recipe: DECO 5000 steps instead of 2000,
the adapter on it 2500. Each table: the experts, this run's policies, then runs/pick3's (2000 steps;
results/learning-drag-goal/), all on the same 100 evaluation seeds per task (from 100,000).
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

HERE = Path(__file__).parent
SHORTER = HERE.parent / "learning-drag-goal"
EXPERTS = {  # task: (label, report) of the scripted experts on the same seeds
    "pick_place": [("touch expert", SHORTER / "experts" / "expert_pick_place" / "eval_info.json")],
    "lid_press": [
        (
            f"{label} expert",
            HERE.parent / "learning-current" / "experts" / f"{name}_lid_press" / "eval_info.json",
        )
        for label, name in (("touch", "expert"), ("touch-blind", "blind"))
    ],
}
RUNS = {HERE: "", SHORTER: " (runs/pick3)"}
POLICIES = ("DECO", "DECO.p", "DP")


def trained(folder: Path, policy: str) -> tuple[str, str]:
    """Trainable parameters and training steps of a run's policy, from its training cell."""
    cell = json.loads((folder / "cells" / f"train__{policy}.json").read_text())
    return f"{cell['params_trainable']:,}", f"{cell['steps']} steps"


def evals(task: str) -> list[dict]:
    """`readme_tables` "evals" rows of one task: the experts, then each run's policies evaluated on it."""
    rows = [
        {
            "label": label,
            "eval_info": str(Path("..", path.relative_to(HERE.parent))),
            "extra": {"trainable params": ""},
        }
        for label, path in EXPERTS[task]
    ]
    for folder, suffix in RUNS.items():
        for policy in POLICIES:
            path = folder / "evals" / policy / task / "eval_info.json"
            if path.is_file():
                where = (
                    path.relative_to(HERE) if folder == HERE else Path("..", path.relative_to(HERE.parent))
                )
                params, steps = trained(folder, policy)
                rows.append(
                    {
                        "label": f"{policy}, {steps}{suffix}",
                        "eval_info": str(where),
                        "extra": {"trainable params": params},
                    }
                )
    return rows


def main() -> None:
    # the same writer as the README's current table (it keeps the provenance written by hand)
    spec = importlib.util.spec_from_file_location(
        "current_table", HERE.parent / "learning-current" / "table.py"
    )
    current = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(current)
    for name, task in (("longer-pick", "pick_place"), ("longer-lid", "lid_press")):
        current.write(name, {"evals": evals(task), "outcomes": True}, HERE)


if __name__ == "__main__":
    main()
