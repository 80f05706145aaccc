"""The README's `contact4` table: the evaluations of the contact-oversampling run (this folder) beside the
same recipe without it (results/learning-thumb1), as `benchmarks/readme_tables.py` "evals" rows with its
outcome columns.

    python results/learning-contact4/table.py > results/learning-contact4/contact4.readme.json
    python benchmarks/readme_tables.py contact4 results/learning-contact4/contact4.readme.json
"""

from __future__ import annotations

import json
import sys

# (row label, the folder of its eval_info.json relative to this one), in the table's order
EVALS = [
    ("DECO, contact weight 4", "evals/DECO/plug_insert"),
    ("DECO.p, contact weight 4", "evals/DECO.p/plug_insert"),
    ("DECO.p, touch hidden, contact weight 4", "evals/DECO.p-touch-hidden/plug_insert"),
    ("DECO.p@1, contact weight 4", "evals/DECO.p@1/plug_insert"),
    ("DECO.p@1, touch hidden, contact weight 4", "evals/DECO.p@1-touch-hidden/plug_insert"),
    ("DECO.p 4000 steps, contact weight 4", "long/evals/DECO.p/plug_insert"),
    ("DECO.p 4000 steps, touch hidden, contact weight 4", "long/evals/DECO.p-touch-hidden/plug_insert"),
    ("DECO, no oversampling", "../learning-thumb1/evals/DECO/plug_insert"),
    ("DECO.p, no oversampling", "../learning-thumb1/evals/DECO.p/plug_insert"),
    ("DECO.p, touch hidden, no oversampling", "../learning-thumb1/evals/DECO.p-touch-hidden/plug_insert"),
]
MACHINE = (
    "2-core VM (AMD EPYC, Zen 3, AVX2); DECO trained with 2 torch threads (beside a few short test runs); DECO.p with 1 beside DECO's "
    "evaluation; DECO.p@1 and the 4000-step adapter with 1 thread each, side by side; every evaluation with "
    "1 thread, two at a time"
)
COMMAND = (
    "deco bench learning --out runs/cw4 --tasks plug_insert --policies DECO DECO.p [DECO.p@1] --eval-episodes "
    "100 --contact-weight 4, one --cells pattern per process; the 4000-step adapter the same with "
    "--plugin-steps 4000 into runs/cw4L (the record and DECO cells copied, demonstrations and checkpoint linked)"
)
NOTE = (
    "plug_insert alone, the thumb run's demonstrations (40, 4,485 frames, recorded again at 3139baa: the same "
    "frame count and recipe), DECO 2000 steps at batch 16, the adapters 2000 steps (one 4000) on that frozen "
    "base (2,697,266 trainable parameters, 10.7%), 100 unseen seeds from 100,000, 4 of 32 actions executed. "
    "Contact weight 4: the 742 of 4,060 training frames at or within 2 frames of a contact event (the pads' "
    "summed reading changing by more than 300 from one frame to the next) drawn 4 times as often, 47% of the "
    "draws. Rows 'no oversampling': the thumb run (results/learning-thumb1), the same demonstrations and "
    "recipe at d005bbb. Rows 'touch hidden': the same adapter given every taxel as zero. DECO at f718263, "
    "the rest at b7de1ea (review fixes that leave this run's contact events unchanged: 742 either way). "
    "Held-out loss: DECO 0.01636 (0.01595 without oversampling). Cells, reports and training metrics in "
    "results/learning-contact4/ (the 4000-step adapter's in long/)."
)


def main() -> None:
    table = {
        "commit": "b7de1eac5e33c149eadb883237e7ae5d5ffd42cf",
        "date": "2026-12-23",
        "machine": MACHINE,
        "command": COMMAND,
        "note": NOTE,
        "evals": [{"label": label, "eval_info": f"{folder}/eval_info.json"} for label, folder in EVALS],
        "outcomes": True,
    }
    json.dump(table, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
