"""The logbook's `grasp-window` and `drag-goal` tables: `pick_place` at two redesigns, each beside the ones before.

    python results/learning-drag-goal/table.py     # writes both *.readme.json from the evaluation reports
    python benchmarks/readme_tables.py grasp-window results/learning-grasp-window/grasp-window.readme.json
    python benchmarks/readme_tables.py drag-goal results/learning-drag-goal/drag-goal.readme.json

`drag-goal`: the expert and the policies of this folder's run (runs/pick3: 40 new `pick_place`
demonstrations at 001d5e3, the plate dragged to a place on the table; runs/tri's `lid_press` demonstrations;
one policy per name trained on both), then the same policies at the two designs before it: the grasp
window's run (results/learning-grasp-window/, runs/pick2 at cb8b5e1) and runs/tri (results/learning-current/,
4dae5dc). `grasp-window`: the same from the grasp window's run on.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

HERE = Path(__file__).parent
WINDOW = HERE.parent / "learning-grasp-window"
EARLIER = HERE.parent / "learning-current"
RUNS = {  # run folder: each table's row suffix for it ("" in its own table)
    HERE: {"drag-goal": ""},
    WINDOW: {"drag-goal": ", grasp window, drag 8 cm (cb8b5e1)", "grasp-window": ""},
    EARLIER: {"drag-goal": ", earlier aim (4dae5dc)", "grasp-window": ", earlier aim (runs/tri)"},
}
POLICIES = ("DECO", "DECO.p", "DP", "ACT")


def trainable(folder: Path, policy: str) -> str:
    cell = folder / "cells" / f"train__{policy}.json"
    return f"{json.loads(cell.read_text())['params_trainable']:,}" if cell.is_file() else ""


def evals(name: str, home: Path) -> list[dict]:
    """`readme_tables` "evals" rows of table NAME, whose JSON lies in HOME: the expert, then each run's policies."""
    rows = [
        {
            "label": "touch expert",
            "eval_info": "experts/expert_pick_place/eval_info.json",
            "extra": {"trainable params": ""},
        }
    ]
    for folder, suffixes in RUNS.items():
        if name not in suffixes:
            continue
        for policy in POLICIES:
            path = folder / "evals" / policy / "pick_place" / "eval_info.json"
            if path.is_file():
                where = (
                    path.relative_to(home)
                    if folder == home
                    else Path("..", folder.name, path.relative_to(folder))
                )
                rows.append(
                    {
                        "label": policy + suffixes[name],
                        "eval_info": str(where),
                        "extra": {"trainable params": trainable(folder, policy)},
                    }
                )
    return rows


def main() -> None:
    # the same writer as the README's current table (it keeps the provenance written by hand)
    spec = importlib.util.spec_from_file_location("current_table", EARLIER / "table.py")
    current = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(current)
    for name, home in (("grasp-window", WINDOW), ("drag-goal", HERE)):
        current.write(name, {"evals": evals(name, home), "outcomes": True}, home)


if __name__ == "__main__":
    main()
