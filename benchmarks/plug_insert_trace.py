"""A trained policy's closed-loop `plug_insert` episodes beside the expert's: when each seats the plug, and
what the hand does from then on (where a policy that should let go fails).

    python benchmarks/plug_insert_trace.py CHECKPOINT [--adapter ADAPTER] [--seeds 100000 100001] [--every 0]

Seeds from 100,000 are the learning benchmark's evaluation seeds. Per seed and driver (the touch expert,
then the policy): how it ended and after how many steps; the steps of the first touch (and how many times
the pads went from reading nothing to reading something), of "pushed" and of "seated"; from seating on,
the range of the palm's height above the cap (the release needs 30 mm, hand off the plug), of the force on
the seat (8 N for two steps breaks it) and of what the right pads read; and the steps left in the episode
when it seated. `--every N` also prints one line per N steps.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--adapter", default=None)
    ap.add_argument("--seeds", type=int, nargs="+", default=[100_000, 100_001])
    ap.add_argument("--every", type=int, default=0, help="also print one line per this many steps (0: none)")
    ap.add_argument("--n-action-steps", type=int, default=4)
    ap.add_argument("--hide-touch", action="store_true")
    ap.add_argument("--image-size", type=int, nargs=2, default=[96, 128], metavar=("H", "W"))
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from deco.runtime import PolicyRuntime
    from deco.sim.env import DecoSimEnv
    from deco.sim.experts import make_expert
    from deco.sim.experts.base import hand_force

    rt = PolicyRuntime.from_checkpoint(
        args.checkpoint,
        adapter=args.adapter,
        n_action_steps=args.n_action_steps,
        seed=0,
        hide_touch=args.hide_touch,
    )
    env = DecoSimEnv("plug_insert", image_size=tuple(args.image_size))
    task, expert = env.task, make_expert(env)

    def policy(obs: dict) -> np.ndarray:
        return rt.select_action({k: v for k, v in obs.items() if k in rt.features})

    drivers: tuple[tuple[str, Callable[[dict], np.ndarray], Callable[[], None]], ...] = (
        ("expert", expert.select_action, expert.reset),
        ("policy", policy, rt.reset),
    )
    for seed in args.seeds:
        for name, act, reset in drivers:
            obs, _ = env.reset(seed=seed)
            reset()
            if name == "expert":
                friction = task.drawn(env.model)["friction"]
                print(f"seed {seed}: seat {1000 * task.seat_depth:.1f} mm deep, friction {friction:.1f} N")
                if args.every:
                    print("  step | palm above cap (mm) | travel - seat (mm) | seat (N) | pads (N) | stage")
            touched = pushed = seated = None
            touches = 0  # touch-downs: steps whose pads read something after reading nothing
            was_touching = False
            after: list[tuple[float, float, float]] = []
            step = 0
            while True:
                obs, _, terminated, truncated, info = env.step(act(obs))
                step += 1
                d = env.data
                above = 1000 * (float(d.site_xpos[task.palm][2]) - task.cap_top(d))
                seat, pads = task.seat_force(d), hand_force(obs, "right")
                stage = info["stage"]  # the highest reached so far
                touched = step if touched is None and pads > 0 else touched
                touches += pads > 0 and not was_touching
                was_touching = pads > 0
                pushed = step if pushed is None and stage >= 1 else pushed
                seated = step if seated is None and task.seated else seated
                if task.seated:
                    after.append((above, seat, pads))
                if args.every and (step % args.every == 0 or terminated or truncated):
                    off = 1000 * (task.travel(d) - task.seat_depth)
                    print(f"  {step} | {above:.1f} | {off:.1f} | {seat:.2f} | {pads:.2f} | {stage}")
                if terminated or truncated:
                    break
            end = "success" if info["success"] else info["failure"] or "timeout"
            line = (
                f"  {name:6s} {end} after {step} steps; first touch {touched} ({touches} touch-downs), "
                f"pushed {pushed}, seated {seated}"
            )
            if after:
                a, s, p = np.array(after).T
                line += (
                    f" ({env.max_steps - seated} steps left); from then on: palm {a.min():.1f}..{a.max():.1f} mm"
                    f" above the cap, seat {s.min():.1f}..{s.max():.1f} N, pads {p.min():.1f}..{p.max():.1f} N"
                )
            print(line, flush=True)


if __name__ == "__main__":
    main()
