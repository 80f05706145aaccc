"""The README's `replan` table: the evaluations in this folder (each an eval_info.json, as `deco bench
learning` and `deco eval` write it) as `benchmarks/readme_tables.py` "evals" rows, with its outcome columns
(the failures, the contacts and the servo-limited steps of each summary).

    python results/learning-replan/table.py > results/learning-replan/replan.readme.json
    python benchmarks/readme_tables.py replan results/learning-replan/replan.readme.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

# The bench's folders: (execution, the folder of DECO's and DECO.p's cells, the folder of the touch-hidden
# cell); rel-n1-24, n4-24, n1-24 hold 24 episodes per cell, n4-100 and n1-100 hold 100.
BENCH = [
    ("sim-small-rel, 1 action per chunk", "rel-n1-24", "rel-n1-24"),
    ("sim-small, 4 actions per chunk", "n4-100", "n4-24"),
    ("sim-small, 1 action per chunk", "n1-100", "n1-24"),
]
# The `deco eval` runs of deco_eval_runs.sh on the sim-small checkpoints: (execution, folder)
EVAL_RUNS = [
    ("sim-small, 1 action per chunk, no noise", "n1-noise0"),
    ("sim-small, temporal ensemble", "te"),
]


def evals() -> list[tuple[str, str]]:
    """(row label, the folder of its eval_info.json relative to this one), in the table's order."""
    rows = []
    for execution, cells, hidden in BENCH:
        rows += [
            (f"DECO, {execution}", f"{cells}/evals/DECO/plug_insert"),
            (f"DECO.p, {execution}", f"{cells}/evals/DECO.p/plug_insert"),
            (f"DECO.p, touch hidden, {execution}", f"{hidden}/evals/DECO.p-touch-hidden/plug_insert"),
        ]
    for execution, folder in EVAL_RUNS:
        rows += [(f"{name}, {execution}", f"{folder}/{name}") for name in ("DECO", "DECO.p")]
    return rows


MACHINE = (
    "2-core VM (AMD EPYC, Zen 3, AVX2); each training alone with 2 torch threads; the 24-episode cells with 2 "
    "threads, one at a time; the 100-episode cells with 1 thread, two at a time, the `deco eval` runs beside "
    "them in 2 worker processes of 1 thread"
)
COMMAND = (
    "deco bench learning --out runs/solo1 --tasks plug_insert --family sim-small-rel --policies DECO DECO.p "
    "--n-action-steps 1 --eval-episodes 24; the same with the default family and --out runs/solo2; its "
    "record and train cells copied into runs/s2e100n1 and runs/s2e100n4 (demonstrations and checkpoints "
    "linked) and deco bench learning --out runs/s2e100nN ... --n-action-steps N --eval-episodes 100 "
    "--touch-hidden (N = 1, 4; the 4-action 24-episode rows the same into runs/solo2n4); the no-noise and "
    "ensemble rows bash results/learning-replan/deco_eval_runs.sh on solo2's checkpoints"
)
NOTE = (
    "plug_insert alone: 40 demonstrations (4,485 frames), DECO 2000 steps at batch 16, DECO.p 2000 steps on "
    "that frozen base (2,697,266 trainable parameters, 10.7% of its 25,211,534), evaluated on unseen seeds from 100,000 (24 or "
    "100, as the success column says). Rows 'touch hidden': the same adapter given every taxel as zero. "
    "'steps slowed': the steps whose joint targets the simulator's servo limit slowed. Held-out loss: "
    "sim-small-rel DECO 0.01476, DECO.p 0.01242; sim-small DECO 0.00987, DECO.p 0.00810. `deco eval` "
    "reproduced the bench's 1-action DECO cell (n1-repro/): the same outcome and length in every episode, "
    "the servo-limited step count differing in 6 of 24 (its 2 workers batch the episodes otherwise). "
    "Cells, reports and training metrics in results/learning-replan/."
)


def main() -> None:
    table = {
        "commit": "783cecf0e1c3b600d9e3340bb32911ccab1d6226",
        "date": "2026-12-22",
        "machine": MACHINE,
        "command": COMMAND,
        "note": NOTE,
        "evals": [{"label": label, "eval_info": f"{folder}/eval_info.json"} for label, folder in evals()],
        "outcomes": True,
    }
    json.dump(table, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
