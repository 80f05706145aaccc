"""Roll DECO.p out on plug_insert seeds; log both hands' raw taxel sums and counts and the right palm's height.

    python results/learning-rel5k/diag/hover_taxels.py RUN_DIR SEED [SEED ...]   (RUN_DIR: runs/rel5k/runs)

Prints every 8th of the first 120 control steps. Written to check that the adapter's hover over the cap
(README, "A longer-trained base") happens with the pads reading nothing.
"""

import sys

import numpy as np
import torch

from deco.runtime import PolicyRuntime
from deco.sim.env import DecoSimEnv


def main() -> None:
    torch.set_num_threads(1)
    run = sys.argv[1]
    policy = PolicyRuntime.from_checkpoint(
        f"{run}/DECO/checkpoints/step_0005000", adapter=f"{run}/DECO.p/adapter", n_action_steps=4, seed=0
    )
    env = DecoSimEnv("plug_insert", image_size=(96, 128))
    palm = env.model.site("right_palm").id
    for seed in map(int, sys.argv[2:]):
        obs, info = env.reset(seed=seed)
        policy.reset()
        rows = []
        for t in range(120):
            right = np.asarray(obs["observation.tactile.right"])
            left = np.asarray(obs["observation.tactile.left"])
            z = env.data.site_xpos[palm][2]
            rows.append((t, right.sum(), (right > 0).sum(), left.sum(), (left > 0).sum(), z))
            obs, _, terminated, truncated, info = env.step(policy.select_action(obs))
            if terminated or truncated:
                break
        print("seed", seed, "pushed", info["stages_reached"][0])
        for t, rs, rn, ls, ln, z in rows[::8]:
            print(
                f"  t={t:3d} right sum {rs:8.1f} n>0 {rn:4d} | left sum {ls:8.1f} n>0 {ln:4d} | palm z {z:.4f}"
            )


if __name__ == "__main__":
    main()
