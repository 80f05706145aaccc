"""What a frame's pad reading is labelled with, in the demonstrations and in the expert's takeovers.

For every frame of a plug_insert dataset folder whose right pads read between LO and HI newtons, whether the
expert's commanded palm goes up (eases off, to let go) or down (pushes on) over the next control step, and
how far the palm lies below where it was at the episode's first reading (the cap is at the same height in
every episode, so that depth is what the joints can tell of how far the plug has gone).

    python results/pad-levels/takeover/labels.py runs/tk1/demos/plug_insert runs/tk1/demos/plug_insert-takeover
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from deco.data.safe_pickle import safe_load_pickle
from deco.sim.env import DecoSimEnv
from deco.sim.ik import ArmIK
from deco.sim.tactile import pad_force

LO, HI = 2.5, 3.5  # N: what the policies' pads read at their first touch (2.8-3.3 N in the median)


def palm_heights(ik: ArmIK, arm: np.ndarray) -> np.ndarray:
    return np.array([ik.forward(q.astype(np.float64))[0][2] for q in arm])


def main(folders: list[str]) -> None:
    env = DecoSimEnv("plug_insert", render=False)
    ik = ArmIK(env.model, "right")
    for folder in folders:
        up = down = 0
        depth_up, depth_down = [], []
        for ep in sorted(Path(folder).glob("episode_*")):
            table = safe_load_pickle(ep / "data.pkl")
            arm = np.stack(table["right_action"].values)[:, :7]  # the right side's 13: its 7 arm joints first
            files = sorted((ep / "tactiles").glob("*_right_ee_tactile.npy"))
            force = np.array([pad_force(np.load(f)) for f in files])
            z = palm_heights(ik, arm)
            touched = np.flatnonzero(force > 0)
            if len(touched) == 0:
                continue
            z0 = z[touched[0]]
            for t in np.flatnonzero((force >= LO) & (force <= HI)):
                if t + 1 >= len(z):
                    continue
                below = 1000 * (z0 - z[t])
                if z[t + 1] > z[t]:
                    up += 1
                    depth_up.append(below)
                else:
                    down += 1
                    depth_down.append(below)
        med = lambda v: f"{np.median(v):.1f}" if v else "-"  # noqa: E731
        print(
            f"{folder}: frames reading {LO}-{HI} N: {up + down}; the palm then eases off in {up} "
            f"(median {med(depth_up)} mm below the first touch), pushes on in {down} (median {med(depth_down)} mm)"
        )
    env.close()


if __name__ == "__main__":
    main(sys.argv[1:])
