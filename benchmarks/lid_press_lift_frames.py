"""How a `lid_press` demonstration's lift looks to a policy that sees one frame: the frames after the
press ends whose force falls back through the press's values, against the press's own frames.

    python benchmarks/lid_press_lift_frames.py DEMOS        # a DECO-50 dataset with lid_press episodes

For every lid_press episode: the frames that press with some force (pads above 1 N before they first
read the expert's target) and the frames after it with the force between 1 N and 0.5 N under the target
(the hold's last frames and the lift), with the right thumb's measured rotation on each.
"""

from __future__ import annotations

import argparse

import numpy as np

from deco.constants import OBS_STATE, RIGHT_HAND_SLICE, tactile_key
from deco.data.deco50 import Deco50Source
from deco.sim.experts.base import GAIN
from deco.sim.experts.lid_press import LidPressExpert


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("demos", help="DECO-50 dataset folder (deco sim record, or a bench run's demos/)")
    args = ap.parse_args()
    src = Deco50Source(args.demos)
    target = LidPressExpert.target
    press_n, after_n, after_thumbs, press_thumbs = [], [], [], []
    for ep in range(src.num_episodes):
        if src.task_names[src.episode_tasks[ep]] != "lid_press":
            continue
        a = src.episode_arrays(ep)
        n = len(a[OBS_STATE])
        force = a[tactile_key("right")].reshape(n, -1).sum(1) / GAIN
        end = int(np.argmax(force >= target))  # the first frame at the target: the press ends
        thumb = a[OBS_STATE][:, RIGHT_HAND_SLICE][:, -1]
        press = np.zeros(n, bool)
        press[:end] = force[:end] > 1.0
        after = (np.arange(n) > end) & (force > 1.0) & (force < target - 0.5)
        press_n.append(int(press.sum()))
        after_n.append(int(after.sum()))
        press_thumbs.append(thumb[press])
        after_thumbs.append(thumb[after])
    if not press_n:
        raise SystemExit(f"{args.demos} has no lid_press episodes")
    pt, at = np.concatenate(press_thumbs), np.concatenate(after_thumbs)
    print(f"{len(press_n)} lid_press episodes")
    print(
        f"press frames with force: {sum(press_n)} ({min(press_n)}-{max(press_n)} per episode, "
        f"median {np.median(press_n):g}); |thumb| at most {np.abs(pt).max():.3g} rad"
    )
    print(
        f"frames after the press, force 1 N to {target - 0.5:.1f} N: {sum(after_n)} ({min(after_n)}-"
        f"{max(after_n)} per episode, median {np.median(after_n):g}); thumb "
        f"{at.min():.3g}-{at.max():.3g} rad, {int((at < 0.05).sum())} under 0.05"
    )


if __name__ == "__main__":
    main()
