"""Evaluate a plug-in policy with every taxel it is given read as zero: does its behaviour need touch at run time?

    python results/learning-rel5kb/diag/eval_zero_touch.py RUN_DIR POLICY TASK OUT [EPISODES]
    (RUN_DIR: runs/rel5kb/runs; POLICY: DECO.p or DECO.p@1)

The same episodes as the benchmark's cell (seeds from 100,000, 96x128 cameras, 4 of 32 actions executed,
the policy's noise seed 0), one at a time; the pads still read as usual in the simulator, but the policy
sees zeros, as DECO.p-blind did in training. Writes OUT/eval_info.json (`deco eval`'s report, which
`benchmarks/episode_conditions.py` reads).
"""

import sys

import numpy as np

from deco.bench.learning import EVAL_SEED
from deco.eval.report import format_table, summarize, write_report
from deco.eval.rollout import checkpoint_policy, run_episodes


class ZeroTouch:
    """A policy that is given every tactile observation as zeros."""

    def __init__(self, policy) -> None:
        self.policy = policy

    def reset(self) -> None:
        self.policy.reset()

    def select_action(self, obs: dict):
        zeros = {k: np.zeros_like(v) for k, v in obs.items() if k.startswith("observation.tactile")}
        return self.policy.select_action({**obs, **zeros})


def main() -> None:
    run, name, task, out = sys.argv[1:5]
    episodes = int(sys.argv[5]) if len(sys.argv) > 5 else 100
    base = f"{run}/DECO/checkpoints/step_0005000"
    adapter = f"{run}/{name}/adapter"

    def factory(env):
        return ZeroTouch(checkpoint_policy(base, adapter, env, threads=1, n_action_steps=4))

    results = run_episodes(factory, task, episodes, EVAL_SEED, image_size=(96, 128))
    extra = {"policy": f"{name}, taxels read as zero", "checkpoint": base, "adapter": adapter}
    write_report(results, out, task=task, extra=extra)
    print(format_table(summarize(results, task)))


if __name__ == "__main__":
    main()
