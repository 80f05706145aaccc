"""How much a chunk's actions spread as joint targets and as targets minus the chunk's starting state.

    python benchmarks/action_spread.py DATASET [--horizon 32]

Per joint, the standard deviation of action[t + k] over every frame t and 0 <= k < horizon, against that
of action[t + k] - state[t] (what a policy with action_frame="state" predicts, deco.data.stats); their
ratio is how much finer the same normalised error is in the relative frame. Joints that never move are left
out of the summary.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("--horizon", type=int, default=32)
    args = ap.parse_args()

    from deco.constants import ACTION, OBS_STATE
    from deco.data import open_dataset
    from deco.data.stats import relative_actions

    src = open_dataset(args.dataset)
    absolute, relative = [], []
    for ep in range(src.num_episodes):
        arrays = src.episode_arrays(ep)
        state, action = arrays[OBS_STATE], arrays[ACTION]
        absolute.append(np.concatenate([action[t : t + args.horizon] for t in range(len(action))]))
        relative.append(relative_actions(state, action, args.horizon))
    std_abs = np.concatenate(absolute).astype(np.float64).std(0)
    std_rel = np.concatenate(relative).astype(np.float64).std(0)
    names = (
        src.action_names if isinstance(src.action_names, list) else [str(i) for i in range(src.action_dim)]
    )
    moving = std_abs > 1e-6
    ratio = np.where(moving, std_abs / np.maximum(std_rel, 1e-12), np.nan)
    rows = {
        n: [round(float(a), 4), round(float(r), 4), round(float(q), 2)]
        for n, a, r, q in zip(names, std_abs, std_rel, ratio)
        if np.isfinite(q)
    }
    arms = [
        q for n, q in zip(names, ratio) if np.isfinite(q) and "_hand_" not in n and not n.startswith("head")
    ]
    print(
        json.dumps(
            {
                "dataset": args.dataset,
                "episodes": src.num_episodes,
                "frames": src.num_frames,
                "horizon": args.horizon,
                "per_joint_std_absolute_relative_ratio": rows,
                "arm_joints_ratio_min_median_max": [
                    round(float(np.min(arms)), 2),
                    round(float(np.median(arms)), 2),
                    round(float(np.max(arms)), 2),
                ]
                if arms
                else None,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
