"""The README's `current` table: every policy on every DECO-Sim task at the task designs of this commit.

    python results/learning-current/table.py     # reads the reports named below, writes the *.readme.json
    python benchmarks/readme_tables.py current results/learning-current/current.readme.json
    python benchmarks/readme_tables.py current-lid results/learning-current/current-lid.readme.json
    python benchmarks/readme_tables.py current-pick results/learning-current/current-pick.readme.json

`current` is the README's summary, a row per policy and a column per task; `current-lid` and `current-pick`
(the logbook's) have a row per evaluation of `lid_press` and `pick_place` (4dae5dc's design) with its stages
and outcomes.

`plug_insert`'s rows are the `slam` table's (results/pad-levels/slam/: runs/dry's policies, trained on
`plug_insert`'s demonstrations alone, evaluated under the slam rule); `lid_press`'s and the first
`pick_place` column's come from one learning-benchmark run on those two tasks (this folder: its cells,
evaluation reports and training metrics, copied from runs/tri). `pick_place` at this commit's design (since
001d5e3) is results/learning-drag-goal/'s run, of the policies it trained. The experts ran on the same 100
evaluation seeds (from 100,000).
"""

from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).parent
SLAM = HERE.parent / "pad-levels" / "slam"
NOW = HERE.parent / "learning-drag-goal"
PROBE = HERE.parent / "learning-probe" / "one-hand"  # the task's seventh design, since f37deb2
# "pick_place@now": pick_place at this commit's design (each palm aimed at the middle of its grasp window, the
# plate dragged to a place on the table), from results/learning-drag-goal/; "pick_place" is 4dae5dc's design,
# on which every policy ran. A mean over the three tasks with each.
TASKS = ("pick_place", "pick_place@now", "lid_press", "plug_insert", "probe_button")
MEANS = {
    "mean, 4dae5dc's `pick_place`": ("pick_place", "lid_press", "plug_insert"),
    "mean, this commit's": ("pick_place@now", "lid_press", "plug_insert"),
}
HEADINGS = {"pick_place": "`pick_place` at 4dae5dc", "pick_place@now": "`pick_place` at this commit"}
# probe_button: results/learning-probe/sixth-own-noise/'s run (the task alone, the state clamped, each episode's
# sampler noise its own; the earlier designs'
# runs are the logbook's); the means stay over the three tasks every policy ran
# row label, the benchmark's evaluation folder name (None for a scripted expert), its training cell
POLICIES = [
    ("DECO", "DECO", "DECO"),
    ("DECO.p", "DECO.p", "DECO.p"),
    ("DECO.p, touch hidden", "DECO.p-touch-hidden", "DECO.p"),
    ("DECO.p@1", "DECO.p@1", "DECO.p@1"),
    ("DECO.p@1, touch hidden", "DECO.p@1-touch-hidden", "DECO.p@1"),
    ("DECO.p@2", "DECO.p@2", "DECO.p@2"),
    ("DECO.p@2, touch hidden", "DECO.p@2-touch-hidden", "DECO.p@2"),
    ("DP", "DP", "DP"),
    ("DP.t", "DP.t", "DP.t"),
    ("DP.t, touch hidden", "DP.t-touch-hidden", "DP.t"),
    ("ACT", "ACT", "ACT"),
]


def report(task: str, policy: str) -> Path:
    if task == "pick_place@now":
        return NOW / "evals" / policy / "pick_place" / "eval_info.json"
    folder = {"plug_insert": SLAM / "plain", "probe_button": PROBE}.get(task, HERE)
    return folder / "evals" / policy / task / "eval_info.json"


def expert_report(task: str, blind: bool) -> Path | None:
    if task == "pick_place@now":
        return None if blind else NOW / "experts" / "expert_pick_place" / "eval_info.json"
    if task == "plug_insert":
        return SLAM / "experts" / ("blind" if blind else "expert") / "eval_info.json"
    if task == "probe_button":
        return PROBE / "experts" / f"{'blind' if blind else 'expert'}_{task}" / "eval_info.json"
    if blind and task == "pick_place":
        return None  # its expert reads no touch: the touch-blind expert is the expert itself
    return HERE / "experts" / f"{'blind' if blind else 'expert'}_{task}" / "eval_info.json"


def rate(path: Path | None) -> tuple[str, float | None]:
    """'k/n [lo, hi]' and k/n of a report, or '' and None where the cell was not run."""
    if path is None or not path.is_file():
        return "", None
    s = json.loads(path.read_text())["summary"]
    k, n, (lo, hi) = s["successes"], s["episodes"], s["ci95"]  # the report's Wilson interval
    return f"{k}/{n} [{lo:.0%}, {hi:.0%}]", k / n


def trainable(cell: str) -> str:
    """Trainable parameters of a training cell, from whichever run has it ('' where neither has)."""
    counts = {
        f"{json.loads(p.read_text())['params_trainable']:,}"
        for p in (HERE / "cells" / f"train__{cell}.json", SLAM / "plain" / "cells" / f"train__{cell}.json")
        if p.is_file()
    }
    return " / ".join(sorted(counts))


def heading(task: str) -> str:
    return HEADINGS.get(task, f"`{task}`")


def row(label: str, params: str, paths: dict[str, Path | None]) -> dict:
    out = {"policy": label, "trainable params": params}
    rates = {}
    for task in TASKS:
        out[heading(task)], rates[task] = rate(paths[task])
    for name, tasks in MEANS.items():
        r = [rates[t] for t in tasks]
        out[name] = f"{sum(r) / len(r):.1%}" if None not in r else ""
    return out


def rows() -> list[dict]:
    every = [
        row("touch expert", "scripted", {t: expert_report(t, blind=False) for t in TASKS}),
        row(
            "touch-blind expert",
            "scripted",
            {t: expert_report(t, blind=True) or expert_report(t, blind=False) for t in TASKS},
        ),
    ]
    for label, policy, cell in POLICIES:
        every.append(row(label, trainable(cell), {t: report(t, policy) for t in TASKS}))
    return every


def stage_rows(task: str) -> list[dict]:
    """`readme_tables` "evals" rows of one task: the experts, then every policy evaluated on it."""
    evals = []
    for label, blind in (("touch expert", False), ("touch-blind expert", True)):
        path = expert_report(task, blind)
        if path is not None:
            evals.append(
                {"label": label, "eval_info": str(path.relative_to(HERE)), "extra": {"trainable params": ""}}
            )
    for label, policy, cell in POLICIES:
        path = report(task, policy)
        if path.is_file():
            evals.append(
                {
                    "label": label,
                    "eval_info": str(path.relative_to(HERE)),
                    "extra": {"trainable params": trainable(cell)},
                }
            )
    return evals


def write(name: str, body: dict, home: Path = HERE) -> None:
    """HOME/NAME.readme.json with `body`, keeping the provenance written by hand into an earlier one."""
    table = {"commit": "", "date": "", "machine": "", "command": "", **body, "note": ""}
    out = home / f"{name}.readme.json"
    if out.is_file():
        old = json.loads(out.read_text())
        table |= {k: old[k] for k in ("commit", "date", "machine", "command", "note") if k in old}
    out.write_text(json.dumps(table, indent=1) + "\n")
    print(f"{out}: {len(body.get('rows') or body.get('evals'))} rows")


def main() -> None:
    columns = ["policy", "trainable params", *(heading(t) for t in TASKS), *MEANS]
    write("current", {"columns": columns, "align": ["left", *["right"] * (len(columns) - 1)], "rows": rows()})
    write("current-lid", {"evals": stage_rows("lid_press"), "outcomes": True})
    write("current-pick", {"evals": stage_rows("pick_place"), "outcomes": True})


if __name__ == "__main__":
    main()
