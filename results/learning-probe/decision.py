"""Which button a policy's chunk heads for at the moment the expert decides, on the expert's own states.

    python results/learning-probe/decision.py OUT.json --checkpoint CKPT [--adapter A] [--hide-touch] \
        [--episodes 100] [--seed 100000] [--draws 4]

Closed-loop success mixes the decision with everything around it (the reach, the press, recovering from
one's own drift). This isolates the decision: the touch expert drives each episode up to the step at which
it reads the pads and chooses; there the policy samples `--draws` chunks from the very observation the
expert read. Each chunk's commanded palm of the deciding hand (HAND), `AHEAD` steps on, is compared with where
the expert's is commanded `AHEAD` steps on when it chooses each of the three buttons (the touch-blind expert
with that button, from the same seed: the same states up to the decision), and with where it was
commanded just before the decision (a chunk that waits). The nearest of the four is the chunk's choice.
A policy that reads the class picks the class's button; one that cannot picks by the class-blind odds of
its training, whatever the class.

Writes OUT.json: per episode the drawn class, the chosen buttons per draw and the distances, and a summary
(the confusion of class against chosen button; the share of draws on the right button).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from deco.observation import declared_keys, select_keys
from deco.runtime import PolicyRuntime
from deco.sim.env import DecoSimEnv
from deco.sim.experts import make_expert
from deco.sim.experts.base import ARM_SLICES
from deco.sim.experts.probe_button import ProbeButtonExpert

# The hand that presses the button: the right one since the seventh design (f37deb2), which probes the sample
# and then presses; the left one before it (its tables in the logbook ran this script as committed at 860de0f).
HAND = "right"
# Control steps after the read. By then the expert's right palm has covered 6.5-8.7 cm (seeds 0-29 but 19,
# where the expert's hand knocks a wrong button down on its way), and the three branches' palms lie 6.8 cm
# apart at least (seeds 0-9). (The left hand's, before the seventh design: 5.7-15 cm and 7.2 cm.)
AHEAD = 8
BUTTONS = 3
CHOICES = ("soft button", "medium button", "hard button", "wait")


def decision_point(env: DecoSimEnv, seed: int, blind: dict[str, float] | None = None):
    """(observation at the decision, the expert's arm commands of HAND from the step before it) for one seed."""
    expert = make_expert(env, blind=blind)
    obs, _ = env.reset(seed=seed)
    expert.reset()
    decided: list[int] = []
    choose = ProbeButtonExpert._choose

    def spy(self):
        decided.append(env.steps)
        return choose(self)

    ProbeButtonExpert._choose = spy  # restored below; the script is the only user of this process
    try:
        at_decision, commands, previous = None, [], None
        while len(commands) <= AHEAD + 1:
            action = expert.select_action(obs)
            if decided and at_decision is None:
                at_decision = obs
                commands.append(previous)
            if at_decision is not None:
                commands.append(action[ARM_SLICES[HAND]].copy())
            previous = action[ARM_SLICES[HAND]].copy()
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                raise RuntimeError(f"seed {seed}: the episode ended before {AHEAD} steps past the decision")
    finally:
        ProbeButtonExpert._choose = choose
    return at_decision, np.stack(commands)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--adapter")
    ap.add_argument("--hide-touch", action="store_true")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=100000)
    ap.add_argument("--draws", type=int, default=4)
    ap.add_argument("--image-size", type=int, nargs=2, default=(96, 128))
    args = ap.parse_args()

    policy = PolicyRuntime.from_checkpoint(
        args.checkpoint, args.adapter, clamp_state=True, hide_touch=args.hide_touch
    )
    seen = DecoSimEnv("probe_button", image_size=tuple(args.image_size))
    blind = DecoSimEnv("probe_button", render=False)
    fk = make_expert(blind).ik[HAND]

    def palm(q: np.ndarray) -> np.ndarray:
        """The palm's position that HAND's arm joints command."""
        return fk.forward(q)[0]

    keep = declared_keys(policy)  # a vision-only policy is shown no taxels
    generator = torch.Generator().manual_seed(args.seed)
    episodes, confusion = [], np.zeros((BUTTONS, len(CHOICES)), int)
    for seed in range(args.seed, args.seed + args.episodes):
        obs, commands = decision_point(seen, seed)
        cls = int(seen.task.stiffness_class)
        branches = [
            palm(decision_point(blind, seed, {"button": float(b)})[1][1 + AHEAD]) for b in range(BUTTONS)
        ]
        branches = np.stack([*branches, palm(commands[0])])
        chosen, distances = [], []
        for _ in range(args.draws):
            chunk = policy.predict_action_chunk(select_keys(obs, keep), generator=generator)
            d = np.linalg.norm(branches - palm(chunk[AHEAD][ARM_SLICES[HAND]]), axis=1)
            chosen.append(int(np.argmin(d)))
            distances.append([round(float(x), 4) for x in d])
            confusion[cls, chosen[-1]] += 1
        episodes.append({"seed": seed, "class": cls, "chosen": chosen, "distances_m": distances})
        print(f"seed {seed}: class {cls}, chose {chosen}, {np.round(distances, 3).tolist()}", flush=True)
    right = int(np.trace(confusion))
    summary = {
        "checkpoint": args.checkpoint,
        "adapter": args.adapter,
        "hide_touch": args.hide_touch,
        "ahead": AHEAD,
        "hand": HAND,
        "draws": args.draws,
        "choices": CHOICES,
        "confusion_class_by_choice": confusion.tolist(),
        "right_button": f"{right}/{int(confusion.sum())}",
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"summary": summary, "episodes": episodes}, indent=1))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
