"""Which way a policy moves the palm while the expert presses: teacher forcing, binned by the pads' force.

    python benchmarks/press_teacher_forcing.py CHECKPOINT [--adapter A] [--task lid_press] [--seeds 0 1 2 3]
    python benchmarks/press_teacher_forcing.py CHECKPOINT --task plug_insert --bins 0 0.5 1.5 2.5 4

For each seed the scripted expert runs its episode. At every frame from 8 steps before the right hand's
pads first read 0.5 N to 6 steps after they last do, the policy samples a chunk from the observation the
expert saw (its noise seeded by seed and frame); over its first `--n-action-steps` actions the right
palm's height change (through the robot's forward kinematics) is compared with the expert's, and the
first target's height with the expert's first target. Frames are binned by the force the pads read and by
whether the expert's press has peaked. Seeds 0, 1, ... are the demonstrations' (`deco bench learning`
records them), so this is the fit on training data, free of the closed loop.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

BINS = (0.0, 0.5, 4.0, 6.0, 8.0, 10.0)  # N: lid_press's band lies at 8-10; plug_insert: 0 0.5 1.5 2.5 4


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--adapter", default=None)
    ap.add_argument("--task", default="lid_press")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--n-action-steps", type=int, default=4)
    ap.add_argument(
        "--bins", type=float, nargs="+", default=BINS, help="force bin edges (N); the last is open"
    )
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

    n = args.n_action_steps
    rt = PolicyRuntime.from_checkpoint(args.checkpoint, adapter=args.adapter, n_action_steps=n)
    cfg = rt.net.cfg
    env = DecoSimEnv(args.task, image_size=tuple(args.image_size))
    expert = make_expert(env)
    model, scratch = env.model, mujoco.MjData(env.model)
    palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "right_palm")
    joints = np.array([model.jnt_qposadr[model.joint(name).id] for name in JOINT_NAMES])

    def palm_heights(targets: np.ndarray, qpos: np.ndarray) -> np.ndarray:
        """Right palm height (m) with the joints at each target, the rest of the state as `qpos`."""
        out = []
        for target in targets:
            scratch.qpos[:] = qpos
            scratch.qpos[joints] = target
            mujoco.mj_kinematics(model, scratch)
            out.append(float(scratch.site_xpos[palm][2]))
        return np.asarray(out)

    frames = []
    for seed in args.seeds:
        obs, _ = env.reset(seed=seed)
        expert.reset()
        seen, actions, forces, qpos = [], [], [], []
        while True:
            action = np.asarray(expert.select_action(obs), np.float32)
            seen.append({k: v for k, v in obs.items() if k in rt.features})
            actions.append(action)
            forces.append(hand_force(obs, "right"))
            qpos.append(env.data.qpos.copy())
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        actions, forces = np.asarray(actions), np.asarray(forces)
        touched = np.nonzero(forces > 0.5)[0]
        if not len(touched):
            continue
        peak = int(np.argmax(forces))
        for t in range(max(0, touched[0] - 8), min(len(actions) - n, touched[-1] + 6)):
            noise = torch.randn(
                (1, cfg.chunk_size, cfg.action_dim),
                generator=torch.Generator().manual_seed(seed * 100_000 + t),
            )
            pred = rt.predict_batch([rt.to_batch(seen[t])], noise)[0][:n]
            want_z, pred_z = palm_heights(actions[t : t + n], qpos[t]), palm_heights(pred, qpos[t])
            frames.append(
                {
                    "force": float(forces[t]),
                    "phase": "press" if t <= peak else "after",
                    "expert_dz_mm": 1000 * (want_z[-1] - want_z[0]),
                    "policy_dz_mm": 1000 * (pred_z[-1] - pred_z[0]),
                    "first_target_dz_mm": 1000 * (pred_z[0] - want_z[0]),
                }
            )
    edges = [*args.bins, float("inf")]
    rows = []
    for phase in ("press", "after"):
        for lo, hi in zip(edges[:-1], edges[1:]):
            sel = [f for f in frames if f["phase"] == phase and lo <= f["force"] < hi]
            if sel:
                mean = lambda key: round(float(np.mean([f[key] for f in sel])), 2)  # noqa: E731, B023
                rows.append(
                    {
                        "phase": phase,
                        "force_n": [lo, hi if np.isfinite(hi) else None],
                        "frames": len(sel),
                        "expert_palm_dz_mm": mean("expert_dz_mm"),
                        "policy_palm_dz_mm": mean("policy_dz_mm"),
                        "first_target_above_expert_mm": mean("first_target_dz_mm"),
                    }
                )
    out = {"checkpoint": args.checkpoint, "adapter": args.adapter, "task": args.task, "seeds": args.seeds}
    print(json.dumps({**out, "actions": n, "bins": rows}, indent=1))


if __name__ == "__main__":
    main()
