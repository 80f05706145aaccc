"""A trained policy's closed-loop `pick_place` episodes beside the expert's, step by step, on the same seeds.

    python benchmarks/pick_place_trace.py CHECKPOINT [--seeds 0 1 2] [--n-action-steps 4] [--clamp-state]

Per episode: how it ended; how far the plate travelled towards the middle (at most and at the end; the task
wants 8 cm) and when the left hand first held it; how long the right hand held the block, and where its palm
was, in the block's frame, when its fingers began to close (the expert's aim is the same in every episode, so
the policy's distance from it is its error at the grasp); and how far the observed state strayed from the
training data, as the largest |normalised state| (the network's input: (x - mean) / std per joint) and the
joint where it happened, with the largest distance of a commanded arm target from the joints. Seeds 0, 1,
... are the demonstrations' seeds.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--n-action-steps", type=int, default=4)
    ap.add_argument("--clamp-state", action="store_true")
    ap.add_argument("--image-size", type=int, nargs=2, default=[96, 128], metavar=("H", "W"))
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from deco.constants import JOINT_NAMES, OBS_STATE
    from deco.runtime import PolicyRuntime
    from deco.sim.env import DecoSimEnv
    from deco.sim.experts import make_expert
    from deco.sim.experts.base import rotation_about_z
    from deco.sim.experts.pick_place import box_yaw
    from deco.sim.tasks.base import touching

    rt = PolicyRuntime.from_checkpoint(
        args.checkpoint, n_action_steps=args.n_action_steps, seed=0, clamp_state=args.clamp_state
    )
    loc, scale = rt.net.normalizer.state_loc.numpy(), rt.net.normalizer.state_scale.numpy()
    env = DecoSimEnv("pick_place", image_size=tuple(args.image_size))
    task, expert = env.task, make_expert(env)
    arms = np.r_[0:7, 13:20]
    right_palm = env.model.site("right_palm").id
    right_index = JOINT_NAMES.index("right_hand_index")

    def palm_on_block() -> np.ndarray:
        """The right palm's place from the block's centre, in the block's frame (cm)."""
        d = env.data
        frame = rotation_about_z(box_yaw(d.xmat[task.block].reshape(3, 3)))
        return 100 * frame.T @ (d.site_xpos[right_palm] - d.xpos[task.block])

    def seen(obs: dict) -> dict:
        return {k: v for k, v in obs.items() if k in rt.features}

    def policy(obs: dict) -> np.ndarray:
        return rt.select_action(seen(obs))

    for seed in args.seeds:
        for name, act, reset in (
            ("expert", expert.select_action, expert.reset),
            ("policy", policy, rt.reset),
        ):
            obs, _ = env.reset(seed=seed)
            reset()
            travel, held, in_hand, z_max, jump, closing = [], [], 0, (0.0, 0), 0.0, None
            while True:
                state = obs[OBS_STATE]
                if closing is None and state[right_index] > CLOSING:
                    closing = (len(travel), palm_on_block())
                network_state = rt.to_batch(seen(obs))[OBS_STATE][0].numpy()  # clamped with --clamp-state
                z = np.abs((network_state - loc) / scale)
                if z.max() > z_max[0]:
                    z_max = (float(z.max()), int(z.argmax()))
                action = np.asarray(act(obs))
                jump = max(jump, float(np.abs(action[arms] - state[arms]).max()))
                obs, _, terminated, truncated, info = env.step(action)
                m, d = env.model, env.data
                travel.append(task.plate_start[1] - d.xpos[task.plate][1])
                held.append(touching(m, d, {task.plate}, task.left_hand))
                in_hand += touching(m, d, {task.block}, task.right_hand)
                if terminated or truncated:
                    break
            first = int(np.argmax(held)) if any(held) else None
            print(
                f"seed {seed} {name:6s} {len(travel)} steps, {'success' if info['success'] else info['failure']}; "
                f"plate towards the middle: max {100 * max(travel):.1f} cm, end {100 * travel[-1]:.1f} cm; "
                f"left hand holds it from step {first} for {sum(held)} steps; right hand holds the block "
                f"{in_hand} steps, its palm at {_place(closing)} when it closed; "
                f"max |normalised state| {z_max[0]:.1f} ({JOINT_NAMES[z_max[1]]}); "
                f"max arm target - joints {jump:.2f} rad",
                flush=True,
            )


CLOSING = 0.7  # rad of the right index finger: past the open postures, on the way to the closed one (1.45)


def _place(closing: tuple[int, np.ndarray] | None) -> str:
    if closing is None:
        return "nowhere (it never closed)"
    step, (x, y, z) = closing
    return f"({x:+.1f}, {y:+.1f}, {z:+.1f}) cm, step {step}"


if __name__ == "__main__":
    main()
