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


def main() -> None:
    # the rows and the writer of the longer-training run's tables, without the steps in the labels
    tables = importlib.util.spec_from_file_location(
        "longer_tables", HERE.parent / "learning-longer" / "tables.py"
    )
    longer = importlib.util.module_from_spec(tables)
    tables.loader.exec_module(longer)
    for name, home in (("grasp-window", WINDOW), ("drag-goal", HERE)):
        expert = [("touch expert", home / "experts" / "expert_pick_place" / "eval_info.json")]
        runs = [(folder, suffixes[name]) for folder, suffixes in RUNS.items() if name in suffixes]
        longer.write(name, home, longer.evals(home, "pick_place", expert, runs, POLICIES, steps=False))


if __name__ == "__main__":
    main()
