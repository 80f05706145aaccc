"""Closed-loop evaluation throughput: DECO-Sim episodes one at a time against episodes side by side.

    python benchmarks/eval_throughput.py                                   # random sim-small, plug_insert
    python benchmarks/eval_throughput.py --checkpoint runs/x/checkpoints/step_0002000 --episodes 16
    python benchmarks/eval_throughput.py --batches 1 4 8 16 --max-steps 80

`deco.eval.rollout.run_episodes(batch_size=B)` runs B episodes in lockstep, each in its own environment and
policy session, and samples the chunks that fall due in one forward. This times the same episodes (seeds,
noise, step limit) at each batch size and prints control steps per second, the speed-up over batch 1, and
whether every episode ended as it did at batch 1 (outcome, stage, steps) with the largest difference of an
executed action. Without --checkpoint the policy is the preset's network with random weights (every episode
then runs to --max-steps); with one, the trained policy's episodes end as they do in `deco eval`.
"""

from __future__ import annotations

import argparse
import functools
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
import deco.eval.rollout as rollout  # noqa: E402
import deco.sim  # noqa: E402, F401  (selects MUJOCO_GL=egl before mujoco is imported)
from deco.eval.rollout import checkpoint_policy, run_episodes  # noqa: E402
from serve_latency import write_checkpoint  # noqa: E402  (a DECO preset's network, random weights)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default=None, help="a trained checkpoint (default: random weights)")
    parser.add_argument("--adapter", default=None)
    parser.add_argument("--preset", default="sim-small", help="DECO preset of the random-weight policy")
    parser.add_argument("--task", default="plug_insert")
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--max-steps", type=int, default=None, help="step limit (default: the task's)")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 8])
    parser.add_argument("--n-action-steps", type=int, default=4)
    parser.add_argument("--image-size", type=int, nargs=2, default=(96, 128), metavar=("H", "W"))
    parser.add_argument("--seed", type=int, default=100_000)
    args = parser.parse_args()
    batches = sorted(set(args.batches))
    if batches[0] != 1:
        batches = [1, *batches]  # the reference every other batch size is compared with
    max_steps = args.max_steps if args.max_steps is not None or args.checkpoint else 60

    with tempfile.TemporaryDirectory() as tmp:
        ckpt = args.checkpoint or str(write_checkpoint(args.preset, Path(tmp) / args.preset))
        factory = functools.partial(
            checkpoint_policy, ckpt, args.adapter, n_action_steps=args.n_action_steps, seed=0
        )
        what = args.checkpoint or f"{args.preset}, random weights"
        print(
            f"{args.task}: {args.episodes} episodes from seed {args.seed} ({what}), images "
            f"{args.image_size[0]}x{args.image_size[1]}, {args.n_action_steps} actions per chunk, "
            f"{torch.get_num_threads()} torch threads"
        )
        executed: dict[tuple[int, int], list[np.ndarray]] = defaultdict(list)
        act = rollout._Rollout.act
        batch = 1

        def spy(self, action) -> None:
            executed[batch, self.episode].append(np.asarray(action, dtype=np.float64))
            act(self, action)

        rollout._Rollout.act = spy  # type: ignore[method-assign]
        reference = None
        try:
            for batch in batches:
                t0 = time.perf_counter()
                results = run_episodes(
                    factory,
                    args.task,
                    args.episodes,
                    args.seed,
                    image_size=tuple(args.image_size),
                    max_steps=max_steps,
                    batch_size=batch,
                )
                wall = time.perf_counter() - t0
                failed = [r for r in results if r.error is not None]
                if failed:
                    raise SystemExit(
                        f"episode {failed[0].episode} failed at batch {batch}: {failed[0].error}"
                    )
                steps = sum(r.steps for r in results)
                outcome = [(r.success, r.stage, r.failure, r.steps) for r in results]
                if reference is None:
                    reference = (wall, outcome)
                same = sum(a == b for a, b in zip(outcome, reference[1]))
                diff = max(
                    float(np.abs(np.stack(a[: len(b)]) - np.stack(b[: len(a)])).max())
                    for a, b in ((executed[batch, k], executed[1, k]) for k in range(args.episodes))
                )
                print(
                    f"  batch {batch:3d}: {wall:7.1f} s, {steps / wall:6.1f} control steps/s "
                    f"({reference[0] / wall:4.2f}x), {sum(r.success for r in results)} successes, "
                    f"{same}/{len(results)} episodes end as at batch 1, max action diff {diff:.1e}"
                )
        finally:
            rollout._Rollout.act = act  # type: ignore[method-assign]


if __name__ == "__main__":
    main()
