"""The README's `replan` table from the evaluations in this folder (each an eval_info.json, as `deco bench
learning` and `deco eval` write it).

    python results/learning-replan/table.py > results/learning-replan/replan.readme.json
    python benchmarks/readme_tables.py replan results/learning-replan/replan.readme.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

# (family, how the chunks are executed, policy label, the folder of its eval_info.json): the bench's cells
# (rel-n1-24, n4-24, n1-24: 24 episodes; n4-100, n1-100: 100) and the `deco eval` runs of deco_eval_runs.sh
ROWS = [
    ("sim-small-rel", "1 action per chunk", "DECO", "rel-n1-24/evals/DECO/plug_insert"),
    ("sim-small-rel", "1 action per chunk", "DECO.p", "rel-n1-24/evals/DECO.p/plug_insert"),
    (
        "sim-small-rel",
        "1 action per chunk",
        "DECO.p, touch hidden",
        "rel-n1-24/evals/DECO.p-touch-hidden/plug_insert",
    ),
    ("sim-small", "4 actions per chunk", "DECO", "n4-100/evals/DECO/plug_insert"),
    ("sim-small", "4 actions per chunk", "DECO.p", "n4-100/evals/DECO.p/plug_insert"),
    (
        "sim-small",
        "4 actions per chunk",
        "DECO.p, touch hidden",
        "n4-24/evals/DECO.p-touch-hidden/plug_insert",
    ),
    ("sim-small", "1 action per chunk", "DECO", "n1-100/evals/DECO/plug_insert"),
    ("sim-small", "1 action per chunk", "DECO.p", "n1-100/evals/DECO.p/plug_insert"),
    (
        "sim-small",
        "1 action per chunk",
        "DECO.p, touch hidden",
        "n1-24/evals/DECO.p-touch-hidden/plug_insert",
    ),
    ("sim-small", "1 action per chunk, no noise", "DECO", "n1-noise0/DECO"),
    ("sim-small", "1 action per chunk, no noise", "DECO.p", "n1-noise0/DECO.p"),
    ("sim-small", "temporal ensemble", "DECO", "te/DECO"),
    ("sim-small", "temporal ensemble", "DECO.p", "te/DECO.p"),
]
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


def pct(k: int, n: int) -> str:
    return f"{k}/{n} ({100 * k / n:.0f}%)"


def row(family: str, execution: str, label: str, folder: str) -> list[str]:
    s = json.loads((HERE / folder / "eval_info.json").read_text())["summary"]
    n = s["episodes"]
    lo, hi = s["ci95"]
    stages = ", ".join(f"{st['name']} {st['reached']}" for st in s["per_stage"])
    failures = ", ".join(f"{k} {v}" for k, v in sorted(s["failures"].items())) or "none"
    c = s["contact"]
    speed = c["first_touch_speed_median"]
    touch = f"{c['touched_episodes']}" + (f", {speed:.1f} mm/step" if speed is not None else "")
    slowed = s["rate_limited_steps"] / (s["mean_steps"] * n)
    return [
        family,
        execution,
        label,
        pct(s["successes"], n),
        f"[{100 * lo:.0f}%, {100 * hi:.0f}%]",
        stages,
        failures,
        touch,
        f"{100 * slowed:.1f}%",
    ]


def main() -> None:
    rows = ROWS
    table = {
        "commit": "783cecf0e1c3b600d9e3340bb32911ccab1d6226",
        "date": "2026-12-22",
        "machine": MACHINE,
        "command": COMMAND,
        "note": NOTE,
        "columns": [
            "family",
            "execution",
            "policy",
            "success",
            "Wilson 95%",
            "stages reached",
            "failures",
            "touched (median speed at first touch)",
            "steps slowed",
        ],
        "align": ["left"] * 7 + ["right"] * 2,
        "rows": [row(*r) for r in rows],
    }
    json.dump(table, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
