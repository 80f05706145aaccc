"""Whose state sends the vision base's left hand to one end of the row: the closed loop's, or its images?

    python results/learning-probe/state_swap.py --checkpoint CKPT [--seed 100000] [--step 8] [--draws 6]

The policy drives episode `--seed` for `--step` control steps (4 actions per chunk, the state clamped, noise
seed 0, as the benchmark's evaluations); the touch expert drives the same seed as far. From four observations
at that step (the closed loop's, the expert's, the loop's state with the expert's images, the expert's state
with the loop's images) the policy samples `--draws` chunks with the same noise, and each chunk's commanded
left palm is printed as cm along the row from the middle button (negative: towards the soft one), at the
chunk's first and last action. The line before them gives the two states' difference per joint, in radians
and in units of each joint's spread in the training data (the checkpoint's normalization.json).

Written for the sixth design (143ee77: the left hand waits along the row while the right one probes). Since
the seventh (f37deb2) the left hand stays at rest, so run this with the code of 32142cf.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from deco.eval.rollout import checkpoint_policy
from deco.observation import declared_keys, select_keys
from deco.sim.env import DecoSimEnv
from deco.sim.experts import make_expert
from deco.sim.experts.base import ARM_SLICES

STATE = "observation.state"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--seed", type=int, default=100_000)
    ap.add_argument("--step", type=int, default=8, help="a multiple of 4: the policy re-plans every 4 steps")
    ap.add_argument("--draws", type=int, default=6)
    args = ap.parse_args()
    torch.set_num_threads(1)
    env = DecoSimEnv("probe_button", render=True, image_size=(96, 128))
    policy = checkpoint_policy(args.checkpoint, None, env, n_action_steps=4, clamp_state=True)
    keep = declared_keys(policy)
    expert = make_expert(env)

    def along(q: np.ndarray) -> float:
        return 100 * float(expert.ik["left"].forward(np.asarray(q)[ARM_SLICES["left"]])[0][1] - middle)

    obs, _ = env.reset(seed=args.seed)
    middle = float(env.task.button_top(env.data, 1)[1])
    generator = torch.Generator().manual_seed(0)
    for _ in range(0, args.step, 4):
        chunk = policy.predict_action_chunk(select_keys(obs, keep), generator=generator)
        for action in chunk[:4]:
            obs, *_ = env.step(action)
    loop = dict(obs)
    obs, _ = env.reset(seed=args.seed)
    expert.reset()
    for _ in range(args.step):
        obs, *_ = env.step(expert.select_action(obs))
    demo = dict(obs)

    stats = json.loads((Path(args.checkpoint) / "normalization.json").read_text())[STATE]
    spread = np.maximum(np.asarray(stats["std"]), 1e-6)
    diff = np.asarray(loop[STATE]) - np.asarray(demo[STATE])
    moving = np.asarray(stats["std"]) > 1e-3
    print(f"seed {args.seed}, class {env.task.stiffness_class}, step {args.step}")
    print(f"left palm along the row (cm): loop {along(loop[STATE]):+.1f}, expert {along(demo[STATE]):+.1f}")
    print("state, loop - expert (rad), moving joints:", [round(float(x), 3) for x in diff[moving]])
    print(
        "the same in units of each joint's spread:",
        [round(float(x), 2) for x in diff[moving] / spread[moving]],
    )
    views = [k for k in loop if k.startswith("observation.images.")]
    cases = {
        "the closed loop's": loop,
        "the expert's": demo,
        "the loop's state, the expert's images": {**demo, STATE: loop[STATE]},
        "the expert's state, the loop's images": {
            **{k: loop[k] for k in views},
            **{k: v for k, v in demo.items() if k not in views},
        },
    }
    for name, o in cases.items():
        generator = torch.Generator().manual_seed(1)
        chunks = [
            policy.predict_action_chunk(select_keys(o, keep), generator=generator) for _ in range(args.draws)
        ]
        print(f"{name:40s}", ", ".join(f"{along(c[0]):+.0f}>{along(c[-1]):+.0f}" for c in chunks))


if __name__ == "__main__":
    main()
