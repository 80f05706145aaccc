"""The README's `padlevels` and `contact` tables: what the pads read while the plug slides at the speed each
pusher pushes, and per evaluation how often the hand came down on the plug and how deep it pushed.

    python results/pad-levels/table.py      # reads the reports named below, writes padlevels.readme.json
                                            # and contact.readme.json here
    python benchmarks/readme_tables.py padlevels results/pad-levels/padlevels.readme.json
    python benchmarks/readme_tables.py contact results/pad-levels/contact.readme.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from touch_tracking import bootstrap_slope, slope  # noqa: E402

from deco.eval.report import paired_outcomes, wilson_interval  # noqa: E402

DEEP = 0.0186  # m: the deepest third of the seat range (18.6-25.8 mm on these seeds), as the tracking table
LEVELS = ["expert.json", "DECO.json", "DECO.p.json"]  # benchmarks/pad_levels.py --json, in the table's order


def cell(folder: str, policy: str) -> str:
    """A learning-benchmark evaluation cell's report, relative to this folder."""
    return f"{folder}/{policy}/plug_insert/eval_info.json"


# (row label, execution, report, the report it is paired with or None), relative to this folder
REPORTS = [
    ("touch expert", "scripted", "experts/expert/eval_info.json", None),
    ("blind expert", "scripted", "experts/blind/eval_info.json", None),
    ("DECO", "4 actions per chunk", cell("cw4t/evals", "DECO"), None),
    ("DECO.p", "4 actions per chunk", cell("cw4t/evals", "DECO.p"), cell("cw4t/evals", "DECO")),
    ("DECO.p, touch hidden", "4 actions per chunk", cell("cw4t/evals", "DECO.p-touch-hidden"), cell("cw4t/evals", "DECO.p")),
    ("DECO.ds", "4 actions per chunk", cell("cw4t/evals", "DECO.ds"), cell("cw4t/evals", "DECO")),
    ("DECO.ds, touch hidden", "4 actions per chunk", cell("cw4t/evals", "DECO.ds-touch-hidden"), cell("cw4t/evals", "DECO.ds")),
    ("DECO", "temporal ensemble", "ensemble/DECO/eval_info.json", cell("cw4t/evals", "DECO")),
    ("DECO.p", "temporal ensemble", "ensemble/DECO.p/eval_info.json", "ensemble/DECO/eval_info.json"),
]  # fmt: skip


def episodes(path: str) -> list[dict]:
    return json.loads((HERE / path).read_text())["episodes"]


def contact_row(label: str, execution: str, path: str, paired_with: str | None) -> dict:
    eps = episodes(path)
    n, ok = len(eps), sum(e["success"] for e in eps)
    lo, hi = wilson_interval(ok, n)
    seat = np.array([e["drawn"]["seat_depth"] for e in eps])
    travel = np.array([e["measures"]["deepest_travel"] for e in eps])
    downs = np.array([e["measures"]["touchdowns"] for e in eps])
    pressed = np.array([e["measures"]["pressed_steps"] for e in eps])
    deep = seat > DEEP
    s_lo, s_hi = bootstrap_slope(seat, travel)
    row = {
        "policy": label,
        "execution": execution,
        "success": f"{ok}/{n}",
        "Wilson 95%": f"[{100 * lo:.0f}%, {100 * hi:.0f}%]",
        "seated": f"{sum(e['stages_reached'][1] for e in eps)}/{n}",
        "slope of push on seat [95%]": f"{slope(seat, travel):.2f} [{s_lo:.2f}, {s_hi:.2f}]",
        "touch-downs, median (deep seats)": f"{np.median(downs):.0f} ({np.median(downs[deep]):.0f})",
        "steps pressing, median": f"{np.median(pressed):.0f}",
        "paired": "",
    }
    if paired_with:
        other = {e["seed"]: e["success"] for e in episodes(paired_with)}
        p = paired_outcomes({e["seed"]: e["success"] for e in eps}, other)
        base = next(r[0] + ", " + r[1] for r in REPORTS if r[2] == paired_with)
        row["paired"] = f"against {base}: {p['only_a']} / {p['only_b']}, p = {p['p_mcnemar']:.2g}"
    return row


def q(values: list[float] | None, unit: str) -> str:
    return "" if values is None else f"{values[0]:.2f} / {values[1]:.2f} / {values[2]:.2f} {unit}"


def level_rows() -> list[dict]:
    rows = []
    for name in LEVELS:
        run = json.loads((HERE / "levels" / name).read_text())
        for r in run["results"]:
            pusher = r["pusher"]
            if run["checkpoint"]:
                pusher = "DECO.p's own push" if run["adapter"] else "DECO's own push"
            rows.append(
                {
                    "pusher": pusher,
                    "success": f"{r['successes']}/{r['episodes']}",
                    "sliding: steps": r["sliding_steps"],
                    "sliding: pads p10 / p50 / p90": q(r["sliding_pads_n"], "N"),
                    "sliding: travel p10 / p50 / p90": q(r["sliding_travel_mm"], "mm/step"),
                    "on the seat: steps": r["seated_steps"],
                    "on the seat: pads p10 / p50 / p90": q(r["seated_pads_n"], "N"),
                }
            )
    return rows


def write(name: str, rows: list[dict], command: str, note: str, n_left: int) -> None:
    table = {
        "commit": COMMIT,
        "date": "2026-12-24",
        "machine": MACHINE,
        "command": command,
        "note": note,
        "columns": list(rows[0]),
        "align": ["left"] * n_left + ["right"] * (len(rows[0]) - n_left),
        "rows": rows,
    }
    (HERE / f"{name}.readme.json").write_text(json.dumps(table, indent=1) + "\n")


def main() -> None:
    write("padlevels", level_rows(), LEVELS_COMMAND, LEVELS_NOTE, 1)
    write("contact", [contact_row(*r) for r in REPORTS], CONTACT_COMMAND, CONTACT_NOTE, 2)


COMMIT = "f0664d0"
MACHINE = "2-core VM (AMD EPYC, Zen 3, AVX2); every evaluation with 1 torch thread, two at a time"
LEVELS_COMMAND = (
    "python benchmarks/pad_levels.py --json levels/expert.json; python benchmarks/pad_levels.py --speeds "
    "--checkpoint runs/cw4/runs/DECO/checkpoints/step_0002000 [--adapter runs/cw4/runs/DECO.p/adapter] --json "
    "levels/DECO[.p].json"
)
LEVELS_NOTE = "TODO"
CONTACT_COMMAND = "TODO"
CONTACT_NOTE = "TODO"

if __name__ == "__main__":
    main()
