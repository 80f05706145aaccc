"""What `plug_insert`'s pads read while the plug slides and once it is on its seat, for the touch expert
pushing at several speeds and for a trained policy's own push.

    python benchmarks/pad_levels.py                                      # the expert at 0.4 .. 1.6 mm/step
    python benchmarks/pad_levels.py --checkpoint CK [--adapter A] --json out.json   # and the policy

A policy that reads one frame of touch can stop on the seat only if the pads' reading on the seat differs
from their reading while the plug slides, at the speeds the policy itself pushes. Since the bore's
friction is dry (`deco.sim.tasks.plug_insert`) the sliding reading is the friction drawn, at most 1 N, at
every speed, and the expert's stop rule is one frame above SEAT_LEVEL; before, the bore resisted in
proportion to the speed, and this script showed a push at 1.6 mm/step reading what the expert's
0.4 mm/step push read only on the seat.

Per pusher, over the control steps where the hand presses the plug (more than TOUCH_FORCE between them):
the right pads' summed reading while the plug slides (its seat spring slack, after the first 2 mm of
travel) and while it is on the seat, as 10th/50th/90th percentiles in N, with the plug's travel per
sliding step in mm, and per episode the median sliding reading beside the friction the reset drew. The
expert runs physics only; the policy renders its cameras and executes `--n-action-steps` of each chunk
(noise seed 0), as the learning benchmark's evaluation does. Seeds from 100,000 are that evaluation's.

And per episode the moment the pusher starts to let go: the first step after the first press whose
commanded thumb rotation passes RELEASE_THUMB (the expert's release starts with the thumb, 0.24 rad): the
most the pads read in the 4 steps before it, whether the plug was seated then, and how far short of its
seat it was. A pusher that lets go on what its pads read at its own speed lets go of sliding plugs.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from deco.bench.learning import code_version
from deco.constants import RIGHT_HAND_SLICE
from deco.sim.env import DecoSimEnv
from deco.sim.experts import make_expert
from deco.sim.experts.base import hand_force
from deco.sim.tasks.base import contact_force
from deco.sim.tasks.plug_insert import TOUCH_FORCE

SLIDING_FROM = 0.002  # m of travel before a step counts as sliding (the first touch's transient is over)
RELEASE_THUMB = 0.1  # rad of commanded thumb rotation that starts a release (the push holds it at 0)
THUMB = RIGHT_HAND_SLICE.start + 5  # the right thumb's rotation in the 28-D action


def push_readings(
    env: DecoSimEnv, act: Callable[[dict], np.ndarray], reset: Callable[[], None], seed: int
) -> dict:
    """One episode: the pads' readings while pressing the sliding plug and on its seat, the sliding travel."""
    task = env.task
    obs, info = env.reset(seed=seed)
    reset()
    sliding, seated, travel, recent = [], [], [], []
    previous, pressed, release = 0.0, False, None
    while True:
        action = act(obs)
        if pressed and release is None and action[THUMB] > RELEASE_THUMB:
            release = {
                "pads_before": max(recent[-4:], default=0.0),
                "seated": bool(task.seated),
                "short_mm": round(1000.0 * (task.seat_depth - task.travel(env.data)), 2),
            }
        obs, _, terminated, truncated, info = env.step(action)
        d = env.data
        now = task.travel(d)
        recent.append(hand_force(obs, "right"))
        if contact_force(env.model, d, {task.plug}, task.hand) > TOUCH_FORCE:
            pressed = True
            if task.seat_force(d) > 0.0:
                seated.append(recent[-1])
            elif now > SLIDING_FROM:
                sliding.append(recent[-1])
                travel.append(1000.0 * (now - previous))
        previous = now
        if terminated or truncated:
            break
    return {
        "seed": seed,
        "friction": info["drawn"]["friction"],
        "success": bool(info["success"]),
        "sliding": sliding,
        "seated": seated,
        "travel": travel,
        "release": release,
    }


def percentiles(values: list[float]) -> list[float] | None:
    return [round(float(v), 3) for v in np.percentile(values, [10, 50, 90])] if values else None


def summarize(name: str, episodes: list[dict]) -> dict:
    pool = {k: [v for e in episodes for v in e[k]] for k in ("sliding", "seated", "travel")}
    return {
        "pusher": name,
        "episodes": len(episodes),
        "successes": sum(e["success"] for e in episodes),
        "sliding_steps": len(pool["sliding"]),
        "sliding_pads_n": percentiles(pool["sliding"]),
        "sliding_travel_mm": percentiles(pool["travel"]),
        "seated_steps": len(pool["seated"]),
        "seated_pads_n": percentiles(pool["seated"]),
        "releases": sum(e["release"] is not None for e in episodes),
        "releases_unseated": sum(e["release"] is not None and not e["release"]["seated"] for e in episodes),
        "per_episode": [
            {
                "seed": e["seed"],
                "friction": round(e["friction"], 3),
                "sliding_median_n": round(float(np.median(e["sliding"])), 3) if e["sliding"] else None,
                "release": e["release"],
            }
            for e in episodes
        ],
    }


def fmt_percentiles(v: list[float] | None, unit: str, missing: str = "-") -> str:
    """`percentiles`' output as "p10 / p50 / p90 unit"."""
    return missing if v is None else f"{v[0]:.2f} / {v[1]:.2f} / {v[2]:.2f} {unit}"


def line(s: dict) -> str:
    q = fmt_percentiles
    return (
        f"{s['pusher']}: {s['successes']}/{s['episodes']} successes; sliding {s['sliding_steps']} steps, pads "
        f"{q(s['sliding_pads_n'], 'N')}, travel {q(s['sliding_travel_mm'], 'mm/step')}; on the seat "
        f"{s['seated_steps']} steps, pads {q(s['seated_pads_n'], 'N')}; let go in {s['releases']} episodes, "
        f"{s['releases_unseated']} of them before the plug was seated"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--speeds", type=float, nargs="*", default=[0.4, 0.8, 1.2, 1.6], help="the expert's push, mm/step"
    )
    ap.add_argument("--checkpoint", default=None, help="also a trained policy's own push")
    ap.add_argument("--adapter", default=None)
    ap.add_argument("--n-action-steps", type=int, default=4)
    ap.add_argument("--image-size", type=int, nargs=2, default=[96, 128], metavar=("H", "W"))
    ap.add_argument("--seed", type=int, default=100_000)
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    if args.episodes < 1:
        ap.error("--episodes must be at least 1")
    if any(v <= 0 for v in args.speeds):
        ap.error("--speeds must be positive (mm per control step)")
    if args.adapter and not args.checkpoint:
        ap.error("--adapter needs --checkpoint")
    seeds = range(args.seed, args.seed + args.episodes)
    results = []

    env = DecoSimEnv("plug_insert", render=False)
    for speed in args.speeds:
        expert = make_expert(env)
        expert.push_step = speed / 1000.0
        episodes = [push_readings(env, expert.select_action, expert.reset, s) for s in seeds]
        results.append(summarize(f"touch expert, {speed:g} mm/step", episodes))
        print(line(results[-1]), flush=True)
    env.close()

    if args.checkpoint:
        import torch

        from deco.runtime import PolicyRuntime

        torch.set_num_threads(1)
        runtime = PolicyRuntime.from_checkpoint(
            args.checkpoint, adapter=args.adapter, n_action_steps=args.n_action_steps, seed=0
        )
        env = DecoSimEnv("plug_insert", image_size=tuple(args.image_size))

        def policy(obs: dict) -> np.ndarray:
            return runtime.select_action({k: v for k, v in obs.items() if k in runtime.features})

        episodes = [push_readings(env, policy, runtime.reset, s) for s in seeds]
        name = "policy" + (" with its adapter" if args.adapter else "")
        results.append(summarize(name, episodes))
        print(line(results[-1]), flush=True)
        env.close()

    if args.json:
        out = {
            "commit": code_version(),
            "checkpoint": args.checkpoint,
            "adapter": args.adapter,
            "n_action_steps": args.n_action_steps,
            "seeds": [args.seed, args.seed + args.episodes - 1],
            "results": results,
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
