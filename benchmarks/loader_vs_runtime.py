"""Does a policy see at evaluation what it was trained on? The training loader against the live runtime.

    python benchmarks/loader_vs_runtime.py CHECKPOINT --data DEMOS [--task pick_place] [--seed 0]

The scripted expert replays demonstration `seed` in DECO-Sim (deterministic: the same frames the recording
wrote). Every `--every` steps the frame goes to the network twice: as `deco train` reads it from the
dataset (`ChunkDataset`: the stored JPEG views decoded and fitted) and as `deco eval` hands it over live
(`PolicyRuntime.to_batch`: the fresh render fitted), each with the same noise. Printed: the mean absolute
pixel difference of the two views (of 255) and the largest difference between the two chunks (rad).
The episode is `TASK/episode_{seed:06d}` unless `--episode` names it: recording numbers the kept episodes,
so the two agree when the expert failed no seed before it (a recording's summary lists its failed seeds).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--data", required=True, help="the demonstrations the checkpoint was trained on")
    ap.add_argument("--task", default="pick_place")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episode", default=None, help="dataset episode name (default TASK/episode_SEED)")
    ap.add_argument("--every", type=int, default=6)
    ap.add_argument("--image-size", type=int, nargs=2, default=[96, 128], metavar=("H", "W"))
    args = ap.parse_args()
    torch.set_num_threads(1)

    from deco.constants import OBS_STATE
    from deco.data import open_dataset
    from deco.data.chunks import ChunkDataset
    from deco.runtime import PolicyRuntime
    from deco.sim.env import DecoSimEnv
    from deco.sim.experts import make_expert

    rt = PolicyRuntime.from_checkpoint(args.checkpoint)
    cfg = rt.net.cfg
    source = open_dataset(args.data)
    name = args.episode or f"{args.task}/episode_{args.seed:06d}"
    episode = source.episode_names.index(name)
    stored = ChunkDataset(
        source, [episode], cfg.chunk_size, image_size=tuple(cfg.image_size), resize=rt.resize
    )
    env = DecoSimEnv(args.task, image_size=tuple(args.image_size))
    expert = make_expert(env)
    obs, _ = env.reset(seed=args.seed)
    expert.reset()
    noise = torch.Generator().manual_seed(0)
    pixels, actions = [], []
    for t in range(source.episode_lengths[episode]):
        live = rt.to_batch({k: v for k, v in obs.items() if k in rt.features})
        sample = stored.sample(t)
        if not np.allclose(sample[OBS_STATE].numpy(), obs[OBS_STATE], atol=1e-5):
            raise SystemExit(f"{name} frame {t} is not seed {args.seed}'s episode: pass --episode")
        if t % args.every == 0:
            batch = {k: v[None] for k, v in sample.items() if k in rt.features}
            pixels += [
                float((batch[k].float() - live[k].float()).abs().mean()) for k in live if "images" in k
            ]
            z = torch.randn((1, cfg.chunk_size, cfg.action_dim), generator=noise)
            chunks = rt.predict_batch([batch, live], torch.cat([z, z]))
            actions.append(float(np.abs(chunks[0] - chunks[1]).max()))
        obs, _, terminated, truncated, _ = env.step(expert.select_action(obs))
        if terminated or truncated:
            break
    print(
        json.dumps(
            {
                "checkpoint": args.checkpoint,
                "episode": name,
                "frames_compared": len(actions),
                "mean_abs_pixel_difference": round(float(np.mean(pixels)), 2),
                "max_abs_pixel_difference_per_frame": round(float(np.max(pixels)), 2),
                "max_chunk_difference_rad": float(f"{max(actions):.2g}"),
            }
        )
    )


if __name__ == "__main__":
    main()
