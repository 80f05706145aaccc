"""Which episodes a policy fails: each evaluation episode's drawn parameters against what it reached.

    python benchmarks/episode_conditions.py EVAL_INFO.json [EVAL_INFO.json ...] [--bins 3] [--json OUT]

For each `deco eval` report (all of the same task), the task is reset on every episode's seed without
rendering, and `Task.drawn` gives what that reset drew (positions, hidden stiffness, friction, ...). Per
parameter, the episodes are split into `--bins` equal-width bins over the range the reports cover, and each
bin prints its episodes, how many reached each stage, and how many failed and how. A policy whose failures
follow a hidden parameter (the friction a frame of touch cannot tell from a seat, say) shows it here; one
whose failures follow a visible one (where the object stands) points at vision or data coverage instead.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np


def drawn_parameters(task: str, seeds: list[int]) -> dict[int, dict[str, float]]:
    from deco.sim.env import DecoSimEnv

    env = DecoSimEnv(task, render=False)
    out = {}
    for seed in seeds:
        env.reset(seed=seed)
        out[seed] = env.task.drawn(env.model)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("reports", nargs="+", type=Path, help="eval_info.json files written by `deco eval`")
    ap.add_argument("--bins", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None, help="also write the table here")
    args = ap.parse_args()
    if args.bins < 1:
        raise SystemExit("--bins must be at least 1")

    reports = {str(p): json.loads(p.read_text()) for p in args.reports}
    tasks = {r["summary"]["task"] for r in reports.values()}
    if len(tasks) != 1:
        raise SystemExit(f"the reports are of several tasks: {sorted(tasks)}")
    task = tasks.pop()
    seeds = sorted({e["seed"] for r in reports.values() for e in r["episodes"]})
    drawn = drawn_parameters(task, seeds)
    names = list(drawn[seeds[0]])
    table: dict = {"task": task, "reports": {}}
    for path, report in reports.items():
        eps = report["episodes"]
        stages = eps[0]["stages"]
        print(f"{path}: {report['summary']['successes']}/{len(eps)} successes")
        rows = []
        for name in names:
            values = np.array([drawn[e["seed"]][name] for e in eps])
            edges = np.linspace(values.min(), values.max(), args.bins + 1)
            which = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, args.bins - 1)
            for b in range(args.bins):
                sel = [e for e, w in zip(eps, which) if w == b]
                reached = [sum(bool(e["stages_reached"][i]) for e in sel) for i in range(len(stages))]
                failures = Counter(e["failure"] for e in sel if e["failure"])
                row = {
                    "parameter": name,
                    "range": [float(edges[b]), float(edges[b + 1])],
                    "episodes": len(sel),
                    "reached": dict(zip(stages, reached)),
                    "failures": dict(failures),
                }
                rows.append(row)
                stages_text = ", ".join(f"{s} {k}" for s, k in row["reached"].items())
                fails_text = ", ".join(f"{f} {k}" for f, k in sorted(failures.items()))
                print(
                    f"  {name:>15} {edges[b]:9.4g} .. {edges[b + 1]:<9.4g} {len(sel):4d} episodes: "
                    f"{stages_text}; {fails_text or 'no failures'}"
                )
        table["reports"][path] = rows
    if args.json:
        args.json.write_text(json.dumps(table, indent=1))


if __name__ == "__main__":
    main()
