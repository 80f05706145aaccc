"""What the right pads read in plug_insert's demonstrations: while the plug slides, and on the seat.

    python results/learning-rel5kb/diag/demo_readings.py [EPISODES]   (default 40: the benchmark's demo seeds 0..39)

Runs the scripted expert on seeds 0..EPISODES-1 without rendering (the physics is the recordings'), and
prints the range over episodes of the median reading while the plug slides (from the first touch to the
seat's rise, the first frame 0.5 N above that median), of the reading the expert eases off at (the
episode's maximum), and how many frames read 2.5 N or more before the seat's rise. Written to check
whether a 2.5-3.2 N first contact (DECO.p's, `first_touch.py`) occurs in the demonstrations anywhere but
on the seat.
"""

import sys

import numpy as np

from deco.sim.env import DecoSimEnv
from deco.sim.experts import make_expert
from deco.sim.experts.base import hand_force


def main() -> None:
    episodes = int(sys.argv[1]) if len(sys.argv) > 1 else 40
    env = DecoSimEnv("plug_insert", render=False)
    expert = make_expert(env)
    slides, peaks, early, early_eps = [], [], 0, 0
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        expert.reset()
        forces = []
        while True:
            forces.append(hand_force(obs, "right"))
            obs, _, terminated, truncated, _ = env.step(expert.select_action(obs))
            if terminated or truncated:
                break
        f = np.array(forces)
        peak, first = int(f.argmax()), int(np.nonzero(f > 0)[0][0])
        slide = float(np.median(f[first:peak])) if peak > first else 0.0
        rise = first + int(np.argmax(f[first : peak + 1] > slide + 0.5))
        high = int((f[:rise] >= 2.5).sum())
        slides.append(slide)
        peaks.append(float(f[peak]))
        early += high
        early_eps += high > 0
    print(f"{episodes} episodes")
    print(f"  sliding reading (median per episode): {min(slides):.2f} .. {max(slides):.2f} N")
    print(f"  reading the expert eases off at:      {min(peaks):.2f} .. {max(peaks):.2f} N")
    print(f"  frames at 2.5 N or more before the seat's rise: {early} (in {early_eps} episodes)")


if __name__ == "__main__":
    main()
