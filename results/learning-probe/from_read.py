"""The decision in closed loop: the touch expert drives each episode to its read, then the policy finishes it.

    python results/learning-probe/from_read.py OUT.json --checkpoint CKPT [--adapter A] [--hide-touch] \
        [--episodes 100] [--seed 100000] [--hold-left]

The learning benchmark's closed loop mixes the decision with the reach and the press before it, and a policy
that never presses the sample has nothing to read. Here every episode reaches the read as the expert does
(the same press, the same frame), and from that frame on the policy alone drives: its sampler re-seeded for
the episode (`reset(episode_seed=seed)`, as the benchmark's evaluations), 4 actions per chunk, the observed
state clamped, the images at the benchmark's 96 x 128. What is left is the decision and the press of a
button, with the pads showing the class in the first frame. Two policies given the same seeds get the same
frames up to the handover.

With `--hold-left` the policy drives from the first step instead, its own reach and press, except that
until the expert's read its left arm and hand follow the expert's commands (the expert's script runs
beside it, and reads when the policy's press has taken the cap PROBE_DEPTH down, or when its press loop
runs out): what a task whose left hand cannot leave before the read would give the policy (the sixth
design, where the left hand waits while the right one probes). Writes OUT.json: per episode the drawn class, the first button pressed and the
outcome, and a summary (successes, the confusion of class against first button).
"""

from __future__ import annotations

import argparse
import contextlib
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from deco.eval.rollout import checkpoint_policy
from deco.observation import declared_keys, select_keys
from deco.sim.env import DecoSimEnv
from deco.sim.experts import make_expert
from deco.sim.experts.base import ARM_SLICES, HAND_SLICES
from deco.sim.experts.probe_button import ProbeButtonExpert

BUTTONS = 3


@contextlib.contextmanager
def expert_reads() -> Iterator[list[int]]:
    """A list that gets an entry each time a probe_button expert reads the pads and chooses its button, for
    the length of the `with` block (the script is the only user of this process's expert class)."""
    read: list[int] = []
    choose = ProbeButtonExpert._choose

    def spy(self):
        read.append(self.env.steps)
        return choose(self)

    ProbeButtonExpert._choose = spy
    try:
        yield read
    finally:
        ProbeButtonExpert._choose = choose


def to_the_read(env: DecoSimEnv, seed: int) -> dict:
    """Drive `seed` with the touch expert up to the frame at which it reads the pads; return that frame."""
    expert = make_expert(env)
    obs, _ = env.reset(seed=seed)
    expert.reset()
    with expert_reads() as read:
        while True:
            action = expert.select_action(obs)
            if read:  # the action after the read is the policy's to choose
                return obs
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                raise RuntimeError(f"seed {seed}: the episode ended before the expert's read")


def left_held_to_the_read(env: DecoSimEnv, seed: int, policy, keep) -> tuple[dict, np.ndarray]:
    """Drive `seed` with the policy, its left arm and hand the expert's, until the expert reads; return the
    frame of the read and the policy's action for it (its own left hand from there on)."""
    expert = make_expert(env)
    obs, _ = env.reset(seed=seed)
    expert.reset()
    policy.reset(episode_seed=seed)
    left = np.r_[ARM_SLICES["left"], HAND_SLICES["left"]]
    with expert_reads() as read:
        while True:
            held = expert.select_action(obs)
            action = np.array(policy.select_action(select_keys(obs, keep)), copy=True)
            if read:
                return obs, action
            action[left] = held[left]
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                raise RuntimeError(f"seed {seed}: the episode ended before the expert's read")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--adapter")
    ap.add_argument("--hide-touch", action="store_true")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=100000)
    ap.add_argument("--image-size", type=int, nargs=2, default=(96, 128))
    ap.add_argument(
        "--hold-left",
        action="store_true",
        help="the policy drives throughout, its left hand the expert's until the read",
    )
    args = ap.parse_args()

    env = DecoSimEnv("probe_button", image_size=tuple(args.image_size))
    policy = checkpoint_policy(
        args.checkpoint,
        args.adapter,
        env,
        threads=1,
        n_action_steps=4,
        clamp_state=True,
        hide_touch=args.hide_touch,
    )
    keep = declared_keys(policy)
    episodes, confusion = [], np.zeros((BUTTONS, BUTTONS + 1), int)
    for seed in range(args.seed, args.seed + args.episodes):
        if args.hold_left:
            obs, action = left_held_to_the_read(env, seed, policy, keep)
        else:
            obs = to_the_read(env, seed)
            policy.reset(episode_seed=seed)
            action = policy.select_action(select_keys(obs, keep))
        cls = int(env.task.stiffness_class)
        handover = env.steps
        while True:
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
            action = policy.select_action(select_keys(obs, keep))
        first = int(env.task.measures(env.model, env.data)["first_button"])
        confusion[cls, first] += 1  # -1 (none pressed) lands in the last column
        episodes.append(
            {"seed": seed, "class": cls, "first_button": first, "success": bool(info["success"]),
             "failure": info.get("failure"), "handover_step": handover, "steps": env.steps}
        )  # fmt: skip
        print(f"seed {seed}: class {cls}, first button {first}, success {info['success']}", flush=True)
    summary = {
        "checkpoint": args.checkpoint,
        "adapter": args.adapter,
        "hide_touch": args.hide_touch,
        "hold_left": args.hold_left,
        "successes": f"{sum(e['success'] for e in episodes)}/{len(episodes)}",
        "columns": ["soft button", "medium button", "hard button", "none"],
        "confusion_class_by_first_button": confusion.tolist(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"summary": summary, "episodes": episodes}, indent=1))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
