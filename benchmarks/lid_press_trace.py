"""A trained policy's closed-loop `lid_press` episodes, every few steps: where the palm is, how far the lid
is down, the force on it and what the pads read, and whether the latch has engaged.

    python benchmarks/lid_press_trace.py CHECKPOINT [--adapter ADAPTER] [--seeds 100000 100001] [--every 4]

Seeds from 100,000 are the learning benchmark's evaluation seeds. Per episode it prints the stop's hidden
stiffness, then one line per `--every` steps, then how the episode ended and, from the latch's engagement
on, the range of the palm's height and of the force (what a policy that should let go does instead).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--adapter", default=None)
    ap.add_argument("--seeds", type=int, nargs="+", default=[100_000, 100_001])
    ap.add_argument("--every", type=int, default=4)
    ap.add_argument("--n-action-steps", type=int, default=4)
    ap.add_argument("--image-size", type=int, nargs=2, default=[96, 128], metavar=("H", "W"))
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from deco.runtime import PolicyRuntime
    from deco.sim.env import DecoSimEnv
    from deco.sim.experts.base import hand_force

    rt = PolicyRuntime.from_checkpoint(
        args.checkpoint, adapter=args.adapter, n_action_steps=args.n_action_steps, seed=0
    )
    env = DecoSimEnv("lid_press", image_size=tuple(args.image_size))
    task, palm = env.task, env.model.site("right_palm").id
    for seed in args.seeds:
        obs, _ = env.reset(seed=seed)
        rt.reset()
        print(f"seed {seed}: stop stiffness {task.stop_stiffness:.0f} N/m")
        print("step | palm z (m) | lid (mm) | force (N) | pads (N) | latched")
        after: list[tuple[float, float]] = []
        step = 0
        while True:
            obs, _, terminated, truncated, info = env.step(
                rt.select_action({k: v for k, v in obs.items() if k in rt.features})
            )
            step += 1
            z, force = float(env.data.site_xpos[palm][2]), task.press_force(env.data)
            if task.latched:
                after.append((z, force))
            if step % args.every == 0 or terminated or truncated:
                lid = 1000 * float(env.data.qpos[task.qadr])
                print(
                    f"{step} | {z:.4f} | {lid:.1f} | {force:.2f} | {hand_force(obs, 'right'):.2f} | "
                    f"{int(task.latched)}"
                )
            if terminated or truncated:
                break
        end = "success" if info["success"] else info["failure"]
        print(f"seed {seed}: {end} after {step} steps")
        if after:
            zs, fs = np.array(after).T
            print(
                f"  latched for {len(after)} steps: palm z {zs.min():.4f}-{zs.max():.4f} m "
                f"({1000 * np.ptp(zs):.1f} mm), force {fs.min():.2f}-{fs.max():.2f} N"
            )


if __name__ == "__main__":
    main()
