"""How slowly must a hand come down on `plug_insert`'s seat for touch to stop it in time?

    python benchmarks/arrival_budget.py                              # 50 seeds, the default grid
    python benchmarks/arrival_budget.py --episodes 20 --speeds 0.4 4 --every 1 4 --json out.json
    python benchmarks/arrival_budget.py --from out.json --readme out.readme.json   # a README table of a run

The plug_insert expert's own script with its push changed in two ways: below the end of the quick approach
the palm's target goes down SPEED mm per control step, and the stop is decided only every EVERY control
steps, pushing on in between (a policy that executes EVERY actions of each chunk acts on what it feels only
when it replans). Two stop rules:

- `pads`: the expert's rule (`PlugInsertExpert.on_seat`) at the decision steps: one frame reads more than
  SEAT_LEVEL;
- `seat`: an oracle that reads the simulator's seat spring, stopping at the first decision step whose seat
  force is above zero: the best any touch sensor could tell, so its rates bound what a policy moving at
  that speed can reach.

On the stop the palm's target goes back up by two steps' travel (the expert's ease-off, 0.8 mm at its
0.4 mm/step), then it holds and lets go as the expert does. Seeds from 300,000: disjoint from the
demonstrations' (0+), the blind sweeps' (1,000,000+), the benchmark's evaluations (100,000+) and its
tuning runs (200,000+). Physics only, no rendering. For each speed and EVERY it prints the successes,
the failures, and the palm's median speed at its first touch as DecoSimEnv measures it.
"""

from __future__ import annotations

import argparse
import functools
import json
import statistics
import time
from collections import Counter
from collections.abc import Iterator

import numpy as np

from deco.bench.learning import code_version
from deco.eval.rollout import run_episodes
from deco.sim.experts.base import PALM_DOWN, SimHandle
from deco.sim.experts.plug_insert import MAX_PUSH, PlugInsertExpert
from deco.sim.tasks.plug_insert import PlugInsert

SEED = 300_000
RULES = ("pads", "seat")


class PacedPush(PlugInsertExpert):
    """The plug_insert expert pushing at `speed` (m per control step), deciding every `every` steps."""

    def __init__(self, env: SimHandle, speed: float, every: int, rule: str) -> None:
        if rule not in RULES:
            raise ValueError(f"rule must be one of {RULES}, got {rule!r}")
        if speed <= 0 or every < 1:
            raise ValueError(f"speed must be > 0 and every >= 1, got {speed} and {every}")
        super().__init__(env)
        self.speed, self.every, self.rule = speed, every, rule

    def on_seat(self) -> bool:
        if self.rule == "seat":
            task: PlugInsert = self.env.task
            return task.seat_force(self.env.data) > 0.0
        return super().on_seat()

    def _push_by_touch(self, pos: np.ndarray) -> Iterator[np.ndarray]:
        start, k = pos[2], 0
        while start - pos[2] < MAX_PUSH:
            pos[2] -= self.speed
            yield from self.move(1, right=(pos, PALM_DOWN))
            k += 1
            if k % self.every == 0 and self.on_seat():
                pos[2] += 2 * self.speed
                yield from self.move(2, right=(pos, PALM_DOWN))
                return


def run(speed: float, every: int, rule: str, seeds: list[int]) -> dict:
    results = run_episodes(
        functools.partial(PacedPush, speed=speed, every=every, rule=rule),
        "plug_insert",
        len(seeds),
        seeds[0],
        render=False,
    )
    outcomes = Counter("success" if r.success else r.failure or "not seated" for r in results)
    arrivals = [r.first_touch["speed"] for r in results if r.first_touch is not None]
    return {
        "speed_mm": speed * 1000,
        "every": every,
        "rule": rule,
        "episodes": len(seeds),
        "successes": outcomes.pop("success", 0),
        "failures": dict(outcomes),
        "first_touch_speed_median": statistics.median(arrivals) if arrivals else None,
    }


def command_args(run: dict) -> str:
    """The command-line arguments that made a run (from its settings)."""
    speeds = " ".join(f"{s:g}" for s in run["speeds"])
    text = f"--episodes {run['episodes']} --speeds {speeds} --every {' '.join(map(str, run['every']))}"
    return text if list(run["rules"]) == list(RULES) else f"{text} --rules {' '.join(run['rules'])}"


def readme_table(run: dict, machine: str) -> dict:
    """A `benchmarks/readme_tables.py` block of a run: one row per rule and EVERY, one column per speed."""
    speeds = list(dict.fromkeys(r["speed_mm"] for r in run["rows"]))
    cells = {(r["rule"], r["every"], r["speed_mm"]): r for r in run["rows"]}
    rows = []
    for rule, every in dict.fromkeys((r["rule"], r["every"]) for r in run["rows"]):
        row = [rule, str(every)]
        for speed in speeds:
            r = cells.get((rule, every, speed))
            row.append("" if r is None else f"{r['successes']}/{r['episodes']}")
        rows.append(row)
    # the approach and the push until the first touch are the same for every rule and EVERY
    touch = {r["speed_mm"]: r["first_touch_speed_median"] for r in run["rows"]}
    touch_row = ["palm at first touch", "(median)"]
    touch_row += ["no touch" if touch[s] is None else f"{touch[s]:.2f}" for s in speeds]
    return {
        "commit": run["commit"],
        "date": run["date"],
        "machine": machine,
        "command": f"python benchmarks/arrival_budget.py {command_args(run)}",
        "columns": ["stop rule", "decides every N steps", *(f"{s:g} mm/step" for s in speeds)],
        "align": ["left", "right", *["right"] * len(speeds)],
        "rows": [*rows, touch_row],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument(
        "--speeds", type=float, nargs="+", default=[0.4, 1, 2, 3, 4, 6, 8], help="push speeds, mm per step"
    )
    ap.add_argument("--every", type=int, nargs="+", default=[1, 4], help="control steps between decisions")
    ap.add_argument("--rules", nargs="+", choices=RULES, default=list(RULES))
    ap.add_argument("--json", default=None, help="write the rows (and the command's settings) here")
    ap.add_argument(
        "--from", dest="source", default=None, help="a --json file to tabulate instead of running"
    )
    ap.add_argument(
        "--readme", default=None, help="write a benchmarks/readme_tables.py block of the rows here"
    )
    ap.add_argument("--machine", default="", help="the machine line of the --readme block")
    args = ap.parse_args()
    if args.source:
        with open(args.source) as f:
            run_ = json.load(f)
    else:
        run_ = sweep(args)
    if args.readme:
        with open(args.readme, "w") as f:
            json.dump(readme_table(run_, args.machine), f, indent=1)


def sweep(args: argparse.Namespace) -> dict:
    seeds = list(range(SEED, SEED + args.episodes))
    rows = []
    start = time.time()
    print(f"plug_insert, {args.episodes} seeds from {SEED}")
    print(f"{'rule':>5} {'every':>5} {'mm/step':>7} {'success':>8} {'first touch mm/step':>20}  failures")
    for rule in args.rules:
        for every in args.every:
            for speed in args.speeds:
                row = run(speed / 1000, every, rule, seeds)
                rows.append(row)
                touch = row["first_touch_speed_median"]
                fails = ", ".join(f"{k} {v}" for k, v in sorted(row["failures"].items())) or "none"
                print(
                    f"{rule:>5} {every:>5} {speed:>7g} {row['successes']:>4}/{row['episodes']:<3} "
                    f"{'' if touch is None else f'{touch:.2f}':>20}  {fails}",
                    flush=True,
                )
    seconds = time.time() - start
    print(f"{seconds:.0f} s")
    settings = {k: getattr(args, k) for k in ("episodes", "speeds", "every", "rules")}
    out = {"commit": code_version(), "date": time.strftime("%Y-%m-%d"), "seed": SEED, **settings}
    out |= {"seconds": round(seconds), "rows": rows}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return out


if __name__ == "__main__":
    main()
