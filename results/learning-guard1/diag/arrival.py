"""How fast each policy's palm meets the plug's cap and its seat on `plug_insert`, and how hard it pushes.

    python results/learning-guard1/diag/arrival.py RUN_DIR POLICY EPISODES [STEP]
    (RUN_DIR: a benchmark run's runs/ folder, e.g. runs/small6/runs; POLICY: expert, DECO, DECO.p, DECO.p-blind;
    STEP: the base checkpoint's step, default 2000)

For each of EPISODES seeds from 100,000 (the benchmark's evaluation seeds) it rolls out the policy (4 of 32
actions executed, noise seed 0, the state range check off so that no episode stops early) and prints: the
seat's depth; the first control step at which the right pads read anything, how fast the palm came down
over the step before it and what the pads read; the first step at which the plug has passed its seat and the
palm's speed then; the peak force the pads read; how the episode ended. Written to check whether a learned
policy meets the seat slowly enough to stop on it (README, "Where the policies meet the seat").
"""

import sys

import torch

from deco.runtime import PolicyRuntime
from deco.sim.env import DecoSimEnv
from deco.sim.experts import make_expert
from deco.sim.experts.base import hand_force


def main() -> None:
    torch.set_num_threads(1)
    run, which, episodes = sys.argv[1], sys.argv[2], int(sys.argv[3])
    step = int(sys.argv[4]) if len(sys.argv) > 4 else 2000
    env = DecoSimEnv("plug_insert", image_size=(96, 128))
    if which == "expert":
        actor = make_expert(env)
    else:
        adapter = None if which == "DECO" else f"{run}/{which}/adapter"
        base = f"{run}/DECO/checkpoints/step_{step:07d}"
        actor = PolicyRuntime.from_checkpoint(
            base, adapter=adapter, n_action_steps=4, seed=0, range_tolerance=None
        )
    palm = env.model.site("right_palm").id
    for seed in range(100_000, 100_000 + episodes):
        obs, info = env.reset(seed=seed)
        actor.reset()
        depth = env.task.seat_depth
        z_prev, first, seat, peak = None, None, None, 0.0
        for t in range(env.task.max_steps):
            z = float(env.data.site_xpos[palm][2])
            down = 0.0 if z_prev is None else (z_prev - z) * 1000  # mm per control step, positive downwards
            z_prev = z
            force = hand_force(obs, "right")
            if force > 0 and first is None:
                first = f"t={t} {down:.1f} mm/step {force:.2f} N"
            if seat is None and env.task.travel(env.data) > depth:
                seat = f"t={t} {down:.1f} mm/step"
            peak = max(peak, force)
            if which == "DECO":  # the vision policy takes no taxels
                obs = {k: v for k, v in obs.items() if "tactile" not in k}
            obs, _, terminated, truncated, info = env.step(actor.select_action(obs))
            if terminated or truncated:
                break
        end = info.get("failure") or ("success" if info["success"] else "not seated")
        print(
            f"{which} seed {seed} seat {depth * 1000:4.1f} mm  first touch {first}  past the seat {seat}  "
            f"peak {peak:.1f} N  -> {end}",
            flush=True,
        )


if __name__ == "__main__":
    main()
