"""The README's `tracking` table: how deep each policy pushed the plug against how deep its seat lay, per
episode, on the learning benchmark's 100 evaluation seeds, beside the touch and blind experts.

    python results/touch-tracking/table.py    # runs benchmarks/touch_tracking.py over REPORTS, writes
                                              # plug_insert.{json,md,txt} and tracking.readme.json here
    python benchmarks/readme_tables.py tracking results/touch-tracking/tracking.readme.json
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).parent
ROOT = HERE.parents[1]
EXPERTS = "results/touch-tracking/experts"
C4 = "results/learning-contact4/measured"  # the contact-oversampling run (40 demos), evaluated again
D120 = "results/learning-data120/evals"


def cell(folder: str, policy: str) -> str:
    """A learning-benchmark evaluation cell's report."""
    return f"{folder}/{policy}/plug_insert/eval_info.json"


# (row label, its training, the eval_info.json relative to the repository), in the table's order
REPORTS = [
    ("touch expert", "scripted, reads the pads", f"{EXPERTS}/expert_plug_insert/eval_info.json"),
    ("blind expert", "scripted, best fixed push", f"{EXPERTS}/blind_plug_insert/eval_info.json"),
    ("DECO", "40 demos", cell(f"{C4}/evals", "DECO")),
    ("DECO.p", "40 demos", cell(f"{C4}/evals", "DECO.p")),
    ("DECO.p, touch hidden", "40 demos", cell(f"{C4}/evals", "DECO.p-touch-hidden")),
    ("DECO.p at step 1000", "40 demos", f"{C4}/along/step_0001000/eval_info.json"),
    ("DECO.p at step 1500", "40 demos", f"{C4}/along/step_0001500/eval_info.json"),
    ("DECO", "120 demos", cell(D120, "DECO")),
    ("DECO.p", "120 demos", cell(D120, "DECO.p")),
    ("DECO.p, touch hidden", "120 demos", cell(D120, "DECO.p-touch-hidden")),
    ("DECO.p@1", "120 demos", cell(D120, "DECO.p@1")),
    ("DECO.p@1, touch hidden", "120 demos", cell(D120, "DECO.p@1-touch-hidden")),
]
TRACKING = HERE / "plug_insert.json"  # written by benchmarks/touch_tracking.py --json over REPORTS


def main() -> None:
    labels = [f"{label}, {training}" for label, training, _ in REPORTS]
    run = subprocess.run(
        [sys.executable, "benchmarks/touch_tracking.py", *(path for *_, path in REPORTS), "--json", str(TRACKING),
         "--markdown", str(HERE / "plug_insert.md"), "--labels", *labels],
        cwd=ROOT, capture_output=True, text=True, check=True,
    )  # fmt: skip
    (HERE / "plug_insert.txt").write_text(run.stdout)
    results = json.loads(TRACKING.read_text())["reports"]
    rows = []
    for label, training, path in REPORTS:
        t = results[path]
        lo, hi = t["ci95"]
        row = {
            "policy": label,
            "demonstrations": training,
            "success": f"{sum(b['successes'] for b in t['bins'])}/{t['episodes']}",
            "slope [95%]": f"{t['slope']:.2f} [{lo:.2f}, {hi:.2f}]",
            "r": f"{t['r']:.2f}",
        }
        for b, name in zip(t["bins"], ("shallow", "middle", "deep")):
            row[f"{name} seats ({b['range'][0]:.1f}-{b['range'][1]:.1f} mm)"] = (
                f"{b['median_y']:.1f} mm, {b['successes']}/{b['episodes']}"
            )
        rows.append(row)
    table = {
        "commit": COMMIT,
        "date": "2026-12-24",
        "machine": MACHINE,
        "command": COMMAND,
        "note": NOTE,
        "columns": list(rows[0]),
        "align": ["left", "left"] + ["right"] * (len(rows[0]) - 2),
        "rows": rows,
    }
    (HERE / "tracking.readme.json").write_text(json.dumps(table, indent=1) + "\n")


COMMIT = "1df56e0e3ba8a8169ae2b47a389d46b33fabed33"
MACHINE = (
    "2-core VM (AMD EPYC, Zen 3, AVX2); every evaluation with 1 torch thread, two at a time; the experts "
    "physics only, beside DECO's training"
)
COMMAND = (
    "deco sim expert --task plug_insert [--blind] --episodes 100 --seed 100000 --out DIR; the policies' rows "
    "the eval cells of deco bench learning (runs/cw4 evaluated again in a folder with its record and train "
    "cells copied; runs/d120); the checkpoints along training through the eval cell's own functions, as "
    "deco eval --checkpoint CKPT --task plug_insert --episodes 100 --seed 100000 --image-size 96 128 "
    "--n-action-steps 4 --batch 8 evaluates; then python results/touch-tracking/table.py"
)
NOTE = (
    "plug_insert, the learning benchmark's 100 evaluation seeds (from 100,000); per episode the seat's depth "
    "(Task.drawn) against the deepest travel of the plug (Task.measures); slope of least squares with a "
    "bootstrap 95% interval (2000 resamples of the episodes), Pearson's r, and per third of the seat range "
    "the median travel and the successes. Rows '40 demos': the contact-oversampling run (results/"
    "learning-contact4), its evaluations run again with this commit's reports (every episode the same as "
    "before in outcome, steps and failure; in results/learning-contact4/measured/), and its seed-0 adapter's "
    "checkpoints at steps 1000 and 1500 (measured/along/). Rows '120 demos': results/learning-data120. "
    "Experts at 37d6e7c (results/touch-tracking/experts/). The touch expert stops on the seat; the blind "
    "expert pushes 14 mm below its approach in every episode, so its travel follows the seat only where the "
    "seat stops it first."
)

if __name__ == "__main__":
    main()
