"""Roll DECO.p out on hover seeds of plug_insert; log the right pads' raw counts and palm height per step."""
import sys, numpy as np, torch
torch.set_num_threads(1)
from deco.sim.env import DecoSimEnv
from deco.runtime import PolicyRuntime
R = "/work/runs/rel5k/runs"
pol = PolicyRuntime.from_checkpoint(f"{R}/DECO/checkpoints/step_0005000", adapter=f"{R}/DECO.p/adapter", n_action_steps=4, seed=0)
env = DecoSimEnv("plug_insert", image_size=(96, 128))
palm = env.model.site("right_palm").id
for seed in map(int, sys.argv[1:]):
    obs, info = env.reset(seed=seed); pol.reset()
    rows = []
    for t in range(120):
        r = np.asarray(obs["observation.tactile.right"]); l = np.asarray(obs["observation.tactile.left"])
        rows.append((t, r.sum(), (r > 0).sum(), l.sum(), (l > 0).sum(), env.data.site_xpos[palm][2]))
        obs, _, term, trunc, info = env.step(pol.select_action(obs))
        if term or trunc: break
    rows = np.array(rows)
    print("seed", seed, "pushed", info["stages_reached"][0])
    for row in rows[::8]: print("  t=%3d right sum %8.1f n>0 %4d | left sum %8.1f n>0 %4d | palm z %.4f" % tuple(row))
