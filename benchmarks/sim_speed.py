"""DECO-Sim throughput: environment steps per second with and without rendering both cameras.

    python benchmarks/sim_speed.py [--task pick_place] [--steps 300] [--image-size 240 320]

Each step is one 30 Hz control step (physics substeps, tactile readout, both camera images when
rendering). The scripted expert drives the robot so that contacts and tactile work are realistic; its own
IK time is timed separately and left out of the environment figures.
"""

from __future__ import annotations

import argparse
import time

import deco.sim  # noqa: F401  (selects MUJOCO_GL=egl before mujoco is imported)
from deco.constants import FPS


def measure(task: str, steps: int, render: bool, image_size: tuple[int, int]) -> tuple[float, float]:
    from deco.sim.env import DecoSimEnv

    env = DecoSimEnv(task, image_size=image_size, render=render)
    from deco.sim.experts import make_expert

    expert = make_expert(env)
    obs, _ = env.reset(seed=0)
    expert.reset()
    env_time = policy_time = 0.0
    done_steps, seed = 0, 0
    while done_steps < steps:
        t0 = time.perf_counter()
        action = expert.select_action(obs)
        t1 = time.perf_counter()
        obs, _, terminated, truncated, _ = env.step(action)
        t2 = time.perf_counter()
        policy_time += t1 - t0
        env_time += t2 - t1
        done_steps += 1
        if terminated or truncated:
            seed += 1
            obs, _ = env.reset(seed=seed)
            expert.reset()
    env.close()
    return done_steps / env_time, done_steps / policy_time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="pick_place")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--image-size", type=int, nargs=2, default=(240, 320), metavar=("H", "W"))
    args = parser.parse_args()
    size = tuple(args.image_size)
    print(f"DECO-Sim {args.task}, {args.steps} control steps at {FPS} Hz, images {size[0]}x{size[1]}")
    for render in (False, True):
        env_sps, expert_sps = measure(args.task, args.steps, render, size)
        what = "both cameras rendered" if render else "no rendering        "
        print(
            f"  {what}: {env_sps:7.1f} env steps/s ({env_sps / FPS:5.1f}x real time); expert {expert_sps:7.1f} steps/s"
        )


if __name__ == "__main__":
    main()
