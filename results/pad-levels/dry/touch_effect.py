"""What the adapter's touch changes in its own chunks, in closed loop on `plug_insert`.

The adapter drives as in a learning-benchmark evaluation (cameras at 96x128, 4 of 32 actions executed,
noise seed 0). At every chunk it samples, the same network is also given the same observation with every
taxel as zero and the same starting noise; both chunks' first 4 actions (the executed part) are compared,
per bin of what the right pads read at that step. A policy that reads touch plans differently when its
pads read the seat (above SEAT_LEVEL) than when it is shown none; one that does not, plans alike.

    python results/pad-levels/dry/touch_effect.py RUN/runs/DECO/checkpoints/step_0002000 RUN/runs/DECO.p/adapter \
        --episodes 10 --json out.json [--driver expert]

With `--driver expert` the scripted expert moves the hand and the adapter is asked for a chunk at every step
of its path: on the demonstrations' own states (unseen seeds), does touch change what the adapter plans?

Columns per bin: chunks, the median and 90th percentile of the largest difference in a right-arm joint
target over the executed actions (rad), how many chunks with touch / with none command the thumb's
release (rotation past 0.1 rad) within them, the commanded palm's height at the last executed action with
touch minus with none (mm; above 0, touch lifts it), and how far it travels over the executed actions.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from deco.constants import RIGHT_ARM_SLICE, RIGHT_HAND_SLICE
from deco.observation import declared_keys, select_keys
from deco.runtime import PolicyRuntime, check_actions
from deco.sim.env import DecoSimEnv
from deco.sim.experts import make_expert
from deco.sim.experts.base import hand_force
from deco.sim.ik import ArmIK
from deco.sim.tasks.plug_insert import SEAT_LEVEL

BINS = (
    ("no touch", 0.0, 1e-9),
    ("sliding (0-1 N]", 1e-9, 1.0),
    ("1-2 N", 1.0, SEAT_LEVEL),
    ("above 2 N", SEAT_LEVEL, np.inf),
)
THUMB = RIGHT_HAND_SLICE.start + 5
RELEASE_THUMB = 0.1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint")
    ap.add_argument("adapter")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=100_000)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument(
        "--driver",
        choices=("policy", "expert"),
        default="policy",
        help="who moves the hand: the adapter (its chunks, 4 actions each) or the scripted expert, with the "
        "adapter asked for a chunk at every step of the expert's path (the demonstrations' states, on unseen seeds)",
    )
    args = ap.parse_args()
    torch.set_num_threads(1)
    rt = PolicyRuntime.from_checkpoint(args.checkpoint, args.adapter, n_action_steps=4, seed=0)
    untouched = PolicyRuntime(rt.net, n_action_steps=4, hide_touch=True)  # the same network, every taxel zero
    keep = declared_keys(rt)
    rows: dict[str, list] = {name: [] for name, *_ in BINS}
    with DecoSimEnv("plug_insert", image_size=(96, 128)) as env:
        ik = ArmIK(env.model, "right")

        def palm_z(actions: np.ndarray) -> np.ndarray:  # mm, the commanded palm's height per action
            return np.array([1000 * ik.forward(q[RIGHT_ARM_SLICE].astype(np.float64))[0][2] for q in actions])

        for k in range(args.episodes):
            obs, info = env.reset(seed=args.seed + k)
            rt.reset()
            expert = make_expert(env) if args.driver == "expert" else None
            if expert is not None:
                expert.reset()
            done = False
            while not done:
                chunk = None
                if expert is not None or rt.needs_chunk():
                    shown = select_keys(obs, keep)
                    batch = rt.observe(shown)
                    hidden = untouched.to_batch(shown)
                    noise = rt.draw_noise()[None]
                    chunk = check_actions(rt.predict_batch([batch], noise)[0])
                    blind = rt.predict_batch([hidden], noise)[0]
                    a, b = chunk[: rt.n_action_steps], blind[: rt.n_action_steps]
                    za, zb = palm_z(a), palm_z(b)
                    force = hand_force(obs, "right")
                    name = next(n for n, lo, hi in BINS if lo <= force < hi)
                    rows[name].append(
                        (
                            float(np.abs(a[:, RIGHT_ARM_SLICE] - b[:, RIGHT_ARM_SLICE]).max()),
                            bool((a[:, THUMB] > RELEASE_THUMB).any()),
                            bool((b[:, THUMB] > RELEASE_THUMB).any()),
                            float(za[-1] - zb[-1]),
                            float(za[-1] - za[0]),
                        )
                    )
                action = expert.select_action(obs) if expert is not None else rt.take_action(chunk)
                obs, _, terminated, truncated, info = env.step(np.asarray(action, np.float64))
                done = terminated or truncated
            print(
                f"episode {k} (seed {args.seed + k}): {'success' if info['success'] else info.get('failure') or 'timeout'}"
            )
    out = []
    for name, r in rows.items():
        if not r:
            out.append({"pads": name, "chunks": 0})
            continue
        d = np.array([x[0] for x in r])
        out.append(
            {
                "pads": name,
                "chunks": len(r),
                "arm_diff_rad_p50": float(np.median(d)),
                "arm_diff_rad_p90": float(np.quantile(d, 0.9)),
                "release_with_touch": int(sum(x[1] for x in r)),
                "release_touch_hidden": int(sum(x[2] for x in r)),
                # the commanded palm's height at the last executed action, with touch minus with none (mm):
                # above 0, what the adapter feels lifts the palm
                "palm_z_touch_minus_hidden_mm_p10_p50_p90": np.quantile([x[3] for x in r], [0.1, 0.5, 0.9])
                .round(2)
                .tolist(),
                # over the executed actions with touch: below 0 the palm goes on down
                "palm_z_travel_mm_p50": float(np.median([x[4] for x in r])),
            }
        )
        print(json.dumps(out[-1]))
    if args.json is not None:
        args.json.write_text(
            json.dumps({"checkpoint": args.checkpoint, "adapter": args.adapter, "rows": out}, indent=1)
        )


if __name__ == "__main__":
    main()
