"""The README's `ensemble-tune` table: the temporal ensemble's coefficient tried on tuning seeds (tune.sh),
as `benchmarks/readme_tables.py` "evals" rows with their outcome columns.

    python results/learning-release/table.py > results/learning-release/ensemble-tune.readme.json
    python benchmarks/readme_tables.py ensemble-tune results/learning-release/ensemble-tune.readme.json
"""

from __future__ import annotations

import json
import sys

COEFFS = ("-1.0", "-0.3", "-0.1")


def main() -> None:
    table = {
        "commit": "cdd579dd86753637f5aced79ec3857f917563d8c-dirty",
        "date": "2026-12-22",
        "machine": (
            "2-core VM (AMD EPYC, Zen 3, AVX2); each evaluation in 2 worker processes of 1 thread, one at a time, "
            "beside the trace and teacher-forcing diagnostics for part of the time"
        ),
        "command": "bash results/learning-release/tune.sh",
        "note": (
            "The replan run's sim-small checkpoints (results/learning-replan: plug_insert alone, 40 "
            "demonstrations, DECO 2000 steps, DECO.p 2000 steps on it), a chunk sampled at every control "
            "step and each action the weighted mean of every chunk that covers it, the newest weighted "
            "exp(-coeff) times the one before: a negative coefficient averages about 1 / (1 - exp(coeff)) "
            "recent chunks (1.6, 3.9 and 10.5 here). 24 tuning seeds from 200,000, disjoint from the "
            "demonstrations' and the evaluation seeds. Run at cdd579d with uncommitted docstrings and the Recipe warning (committed in d005bbb), nothing an evaluation computes. Reports in results/learning-release/tune/."
        ),
        "evals": [
            {"label": f"{name}, coefficient {c}", "eval_info": f"tune/c{c}/{name}/eval_info.json"}
            for c in COEFFS
            for name in ("DECO", "DECO.p")
        ],
        "outcomes": True,
    }
    json.dump(table, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
