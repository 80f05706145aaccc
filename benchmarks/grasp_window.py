"""How far off its aim the `pick_place` expert's grasp still works: the expert's palm aim shifted on a grid.

    python benchmarks/grasp_window.py [--side left|right|both] [--seeds 3] [--seed 1000000] [--step-cm 1]

For each shift (x, y in cm, world frame) of one palm's grasp aim (`PickPlaceExpert.aim_shift`), the expert
runs the whole task on the same seeds and the script prints how many succeed, as a grid. A learned policy's
palm lands a centimetre or two from the expert's; the grasp should hold over a window around the aim at
least that wide. Seeds from 1,000,000 are disjoint from the demonstrations' (0, 1, ...) and the evaluation's
(100,000, ...).
"""

from __future__ import annotations

import argparse
import itertools
import os

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--side", choices=("left", "right", "both"), default="both")
    ap.add_argument("--seeds", type=int, default=3, help="episodes per shift")
    ap.add_argument("--seed", type=int, default=1_000_000, help="the first episode's seed")
    ap.add_argument("--step-cm", type=float, default=1.0, help="grid spacing")
    ap.add_argument("--reach-cm", type=float, default=3.0, help="largest shift on each axis")
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")

    from deco.sim.env import DecoSimEnv
    from deco.sim.experts import count_successes, make_expert

    env = DecoSimEnv("pick_place", render=False)  # the expert reads no image
    n = int(round(args.reach_cm / args.step_cm))
    offsets = [round(k * args.step_cm, 3) for k in range(-n, n + 1)]
    sides = ("left", "right") if args.side == "both" else (args.side,)
    for side in sides:
        grid: dict[tuple[float, float], int] = {}
        for dx, dy in itertools.product(offsets, offsets):
            expert = make_expert(env)
            expert.aim_shift = {"left": (0.0, 0.0), "right": (0.0, 0.0), side: (dx / 100, dy / 100)}
            ok = count_successes(env, expert, range(args.seed, args.seed + args.seeds))
            grid[dx, dy] = ok
        print(f"\n{side} palm: successes of {args.seeds} per aim shift (rows x cm, columns y cm)")
        print("  x \\ y " + "".join(f"{dy:>6g}" for dy in offsets))
        for dx in offsets:
            print(f"{dx:>7g} " + "".join(f"{grid[dx, dy]:>6d}" for dy in offsets))
        full = [(dx, dy) for (dx, dy), ok in grid.items() if ok == args.seeds]
        if full:
            xs, ys = np.array([f[0] for f in full]), np.array([f[1] for f in full])
            print(
                f"every seed succeeds at {len(full)} of {len(grid)} shifts, x {xs.min():g}..{xs.max():g} cm, "
                f"y {ys.min():g}..{ys.max():g} cm"
            )
        else:
            print("no shift succeeds on every seed")


if __name__ == "__main__":
    main()
