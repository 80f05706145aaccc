"""The first contact, the expert against DECO.p: what the right pads read and how fast the palm comes.

    python results/learning-rel5kb/diag/first_touch.py RUN_DIR TASK SEED [SEED ...] [--brief] [--zero-touch]
    (RUN_DIR: runs/rel5kb/runs; TASK: plug_insert or lid_press)

For each seed it rolls out the scripted expert, then DECO.p (its base at step 5000, 4 of 32 actions
executed), and prints every control step from 3 before the first touch to 24 after it: the right hand's
taxel sum, the force the expert reads from them (`hand_force`), the palm's height and its change over the
last step, and how far the plug (or the lid) has travelled; with --brief only the first touch: how fast the
palm arrived, what the pads read, and for how many steps they kept reading; with --zero-touch DECO.p is
given every taxel as zero (the printed readings are still the pads'). Written to check why DECO.p stops short of deep seats
(README, "`plug_insert`'s expert approach shortened").
"""

import sys

import numpy as np
import torch
from eval_zero_touch import ZeroTouch  # this folder's script

from deco.runtime import PolicyRuntime
from deco.sim.env import DecoSimEnv
from deco.sim.experts import make_expert
from deco.sim.experts.base import hand_force


def travel(env: DecoSimEnv) -> float:
    """How far (m) the plug has been pushed in, or the lid pressed down."""
    if env.task.name == "plug_insert":
        return env.task.travel(env.data)
    return -float(env.data.qpos[env.task.qadr])


def rollout(env: DecoSimEnv, actor, seed: int) -> list[tuple]:
    obs, info = env.reset(seed=seed)
    actor.reset()
    palm = env.model.site("right_palm").id
    rows, z_prev = [], None
    for t in range(env.task.max_steps):
        z = float(env.data.site_xpos[palm][2])
        taxels = float(np.asarray(obs["observation.tactile.right"]).sum())
        dz = 0.0 if z_prev is None else z - z_prev
        rows.append((t, taxels, hand_force(obs, "right"), z, dz, travel(env)))
        z_prev = z
        obs, _, terminated, truncated, info = env.step(actor.select_action(obs))
        if terminated or truncated:
            break
    rows.append(info)
    return rows


def show(name: str, rows: list[tuple], brief: bool) -> None:
    info = rows.pop()
    first = next((i for i, r in enumerate(rows) if r[1] > 0), None)
    print(f"  {name}: {info['stages_reached']} {info.get('failure')} after {info['step']} steps")
    if first is None:
        print("    no touch")
        return
    contact = next((i for i in range(first, len(rows)) if rows[i][1] == 0), len(rows)) - first
    print(
        f"    first touch at t={rows[first][0]}, arriving at {-rows[first][4] * 1000:.1f} mm/step, reading "
        f"{rows[first][2]:.2f} N; {contact} steps in contact before the pads read zero again"
    )
    if brief:
        return
    for t, taxels, force, z, dz, moved in rows[max(0, first - 3) : first + 25]:
        print(
            f"    t={t:3d} taxel sum {taxels:6.0f} force {force:5.2f} N  palm z {z:.4f} "
            f"({dz * 1000:+5.1f} mm/step)  travel {moved * 1000:5.1f} mm"
        )


def main() -> None:
    torch.set_num_threads(1)
    brief, blind = "--brief" in sys.argv, "--zero-touch" in sys.argv
    args = [a for a in sys.argv[1:] if a not in ("--brief", "--zero-touch")]
    run, task = args[0], args[1]
    policy = PolicyRuntime.from_checkpoint(
        f"{run}/DECO/checkpoints/step_0005000", adapter=f"{run}/DECO.p/adapter", n_action_steps=4, seed=0
    )
    if blind:
        policy = ZeroTouch(policy)
    env = DecoSimEnv(task, image_size=(96, 128))
    expert = make_expert(env)
    for seed in map(int, args[2:]):
        env.reset(seed=seed)
        drawn = {k: round(v, 4) for k, v in env.task.drawn(env.model).items()}
        print("seed", seed, drawn)
        show("expert", rollout(env, expert, seed), brief)
        show("DECO.p, its taxels read as zero" if blind else "DECO.p", rollout(env, policy, seed), brief)


if __name__ == "__main__":
    main()
