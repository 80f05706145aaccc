"""How fast a policy's action chunks ask the arms to move, against what DECO-Sim's servos follow.

    python benchmarks/chunk_smoothness.py runs/vision/best runs/dp/best --task plug_insert --seeds 3
    python benchmarks/chunk_smoothness.py runs/dp/best --sampling-steps 10 50 100   # DP: DDIM steps

For each checkpoint (and each sampler step count given) it predicts one chunk from the first observation
of `--seeds` evaluation episodes (seeds from 100,000, as `deco bench learning` evaluates) and prints, over
the arm joints: the largest change of the target from one step of the chunk to the next, and how far the
chunk's first target lies from the measured joints. DECO-Sim moves an arm target at most
MAX_JOINT_SPEED / FPS per step (0.1 rad), and the scripted experts at most 0.062, so a policy far above
that cannot be executed as planned: the simulator slows it, as a robot's controller would.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from deco.bench.learning import EVAL_SEED
from deco.constants import FPS, LEFT_ARM_SLICE, OBS_STATE, RIGHT_ARM_SLICE
from deco.runtime import PolicyRuntime
from deco.sim.env import DecoSimEnv
from deco.sim.robot import MAX_JOINT_SPEED

ARMS = np.r_[LEFT_ARM_SLICE, RIGHT_ARM_SLICE]


def chunk_speeds(runtime: PolicyRuntime, observations: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Per observation: the largest step-to-step arm target change in its chunk, and its first target's
    largest distance from the measured arm joints (rad)."""
    inner, first = [], []
    for obs in observations:
        seen = {k: v for k, v in obs.items() if k in runtime.features}
        chunk = runtime.predict_action_chunk(seen)[:, ARMS]
        inner.append(np.abs(np.diff(chunk, axis=0)).max())
        first.append(np.abs(chunk[0] - obs[OBS_STATE][ARMS]).max())
    return np.array(inner), np.array(first)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--task", default="plug_insert")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--image-size", type=int, nargs=2, default=(96, 128), metavar=("H", "W"))
    ap.add_argument(
        "--sampling-steps", type=int, nargs="*", default=[], help="also sample with these step counts"
    )
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    with DecoSimEnv(args.task, image_size=tuple(args.image_size)) as env:
        observations = [env.reset(seed=EVAL_SEED + k)[0] for k in range(args.seeds)]
    limit = MAX_JOINT_SPEED / FPS
    print(
        f"{args.task}, {args.seeds} seeds from {EVAL_SEED}; DECO-Sim follows at most {limit:.3f} rad per step"
    )
    print(
        "| checkpoint | sampling steps | step inside chunk, median / max | first target from joints, median / max |"
    )
    print("|---|---:|---|---|")
    for path in args.checkpoints:
        runtime = PolicyRuntime.from_checkpoint(path, seed=0)
        one_pass = runtime.net.one_pass  # ACT decodes its chunk in one pass: no sampler
        steps_tried = [runtime.net.num_steps, *([] if one_pass else args.sampling_steps)]
        for steps in dict.fromkeys(steps_tried):
            runtime.net.num_steps = steps
            inner, first = chunk_speeds(runtime, observations)
            print(
                f"| {path} | {'one pass' if one_pass else steps} | {np.median(inner):.3f} / {inner.max():.3f} rad | "
                f"{np.median(first):.3f} / {first.max():.3f} rad |",
                flush=True,
            )


if __name__ == "__main__":
    main()
