"""How precisely a trained policy reproduces the expert on the expert's own observations (teacher forcing).

    python benchmarks/teacher_forcing.py CHECKPOINT [--task pick_place] [--seeds 0 1] [--n-action-steps 4]

For each seed the scripted expert runs its episode; every `n_action_steps` steps the policy samples a chunk
from the observation the expert saw, and its first `n_action_steps` actions are compared with the expert's
next ones: the mean joint error of the arms and of the fingers (rad), and each hand's position error (cm)
through the robot's forward kinematics. A second chunk from other noise on the same observation gives the
sampler's own spread. Seeds 0, 1, ... are the demonstrations' seeds (`deco bench learning` records them),
so this measures the fit on training data, free of the closed loop's compounding. The same figures are
given again for the chunks sampled while either hand's pads read a force ("in contact"), with the vertical
error of each hand's position (mm; signed: above the expert's target when positive), which says how finely a
policy can press: `plug_insert`'s window from the seat to the break is 4 mm.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

ARMS = np.r_[0:7, 13:20]
FINGERS = np.r_[7:13, 20:26]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--adapter", default=None)
    ap.add_argument("--task", default="pick_place")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--n-action-steps", type=int, default=4)
    ap.add_argument("--image-size", type=int, nargs=2, default=[96, 128], metavar=("H", "W"))
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from deco.sim.env import DecoSimEnv  # first: it selects the GL backend before mujoco is imported

    # isort: split
    import mujoco

    from deco.constants import JOINT_NAMES
    from deco.runtime import PolicyRuntime
    from deco.sim.experts import make_expert
    from deco.sim.experts.base import hand_force

    rt = PolicyRuntime.from_checkpoint(
        args.checkpoint, adapter=args.adapter, n_action_steps=args.n_action_steps
    )
    cfg, n = rt.net.cfg, args.n_action_steps
    env = DecoSimEnv(args.task, image_size=tuple(args.image_size))
    expert = make_expert(env)
    model, scratch = env.model, mujoco.MjData(env.model)
    hands = [model.body(f"{side}_hand").id for side in ("left", "right")]
    joints = np.array([model.jnt_qposadr[model.joint(name).id] for name in JOINT_NAMES])

    def hand_positions(targets: np.ndarray) -> np.ndarray:
        """[len(targets), 2, 3] hand positions (m) with the joints at each target, the rest as now."""
        out = []
        for target in targets:
            scratch.qpos[:] = env.data.qpos
            scratch.qpos[joints] = target
            mujoco.mj_kinematics(model, scratch)
            out.append([scratch.xpos[h].copy() for h in hands])
        return np.asarray(out)

    noise = torch.Generator().manual_seed(0)
    arm, finger, hand, spread, dz, touching = [], [], [], [], [], []
    for seed in args.seeds:
        obs, _ = env.reset(seed=seed)
        expert.reset()
        seen, pressed, actions = [], [], []
        while True:
            action = np.asarray(expert.select_action(obs), np.float32)
            seen.append({k: v for k, v in obs.items() if k in rt.features})
            pressed.append(any(hand_force(obs, side) > 0.0 for side in ("left", "right")))
            actions.append(action)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        actions = np.asarray(actions)
        for t in range(0, len(actions) - n, n):
            batch = rt.to_batch(seen[t])
            two = rt.predict_batch(
                [batch, batch], torch.randn((2, cfg.chunk_size, cfg.action_dim), generator=noise)
            )
            pred, want = two[0][:n], actions[t : t + n]
            arm.append(np.abs(pred[:, ARMS] - want[:, ARMS]).mean())
            finger.append(np.abs(pred[:, FINGERS] - want[:, FINGERS]).mean())
            at = hand_positions(pred)
            hand.append(np.linalg.norm(at - hand_positions(want), axis=-1).mean(0))
            spread.append(np.linalg.norm(at - hand_positions(two[1][:n]), axis=-1).mean(0))
            dz.append((at - hand_positions(want))[..., 2].mean(0))
            touching.append(pressed[t])
    hand_cm, spread_cm, dz_mm = 100 * np.asarray(hand), 100 * np.asarray(spread), 1000 * np.asarray(dz)
    arm, finger, touching = np.asarray(arm), np.asarray(finger), np.asarray(touching)
    lr = lambda x: [round(float(v), 2) for v in x]  # noqa: E731

    def figures(rows: np.ndarray) -> dict:
        if not rows.any():
            return {"chunks": 0}
        return {
            "chunks": int(rows.sum()),
            "arm_joint_error_rad": round(float(arm[rows].mean()), 4),
            "finger_joint_error_rad": round(float(finger[rows].mean()), 4),
            "hand_error_cm_mean_left_right": lr(hand_cm[rows].mean(0)),
            "hand_error_cm_p90_left_right": lr(np.percentile(hand_cm[rows], 90, axis=0)),
            "two_noises_hand_difference_cm_left_right": lr(spread_cm[rows].mean(0)),
            "hand_height_error_mm_mean_left_right": lr(dz_mm[rows].mean(0)),
            "hand_height_error_mm_abs_mean_left_right": lr(np.abs(dz_mm[rows]).mean(0)),
        }

    every = figures(np.ones(len(arm), bool))
    print(
        json.dumps(
            {
                "checkpoint": args.checkpoint,
                "adapter": args.adapter,
                "task": args.task,
                "seeds": args.seeds,
                **every,
                "in_contact": figures(touching),
            }
        )
    )


if __name__ == "__main__":
    main()
