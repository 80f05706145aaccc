"""`deco info` and `deco import-reference`."""

from __future__ import annotations

import argparse
import json
from typing import Any


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="parameter counts, token counts and the resolved config of a preset")
    p.add_argument("--preset", default="deco", help="preset name (see `deco info --list`)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--list", action="store_true", help="list the presets and exit")
    p.set_defaults(func=_info)

    p = sub.add_parser("import-reference", help="convert a reference DECO state dict to a deco checkpoint")
    p.add_argument("state_dict", help="reference .pth (read with weights_only=True) or .safetensors")
    p.add_argument("out_dir", help="checkpoint directory to write")
    p.add_argument(
        "--preset",
        help="preset whose shapes the state dict has; default: found from the tensor names and shapes",
    )
    p.add_argument("--stats", help="dataset statistics JSON (`deco stats`), stored as normalization.json")
    p.set_defaults(func=_import_reference)


def preset_info(name: str) -> dict[str, Any]:
    from deco.config import get_preset, to_dict
    from deco.model import DECO, count_parameters, mark_trainable

    preset = get_preset(name)
    cfg = preset.model
    if cfg.policy != "deco":  # DP, DP.t, ACT
        from deco.baselines.policies import baseline_info

        return baseline_info(preset)
    model = DECO(cfg)
    total = count_parameters(model)
    mark_trainable(model, preset.train.stage)
    tac_tokens = 0
    if cfg.tactile == "taxels" and cfg.pathway == "decoupled":
        tac_tokens = model.tac_encoder.num_features
    elif cfg.tactile == "images":
        tac_tokens = model.tac_encoder.pos_embed.shape[1] * cfg.tactile_sensors
    unused = model.unused_parameter_names()
    return {
        "preset": preset.name,
        "description": preset.description,
        "stage": preset.train.stage,
        "total_params": total,
        "trainable_params": count_parameters(model, trainable_only=True),
        "unused_params": sum(p.numel() for n, p in model.named_parameters() if n in unused),
        "unused_param_names": unused,
        "tokens": {
            "image": cfg.num_image_tokens,
            "image_per_view": cfg.num_image_tokens // cfg.num_views,
            "action": cfg.chunk_size,
            "tactile": tac_tokens,
            "state": cfg.state_dim if cfg.pathway == "permuted" else 0,
        },
        "model": to_dict(cfg),
        "train": to_dict(preset.train),
    }


def _info(args: argparse.Namespace) -> int:
    from deco.config import PRESETS

    if args.list:
        for p in PRESETS.values():
            print(f"{p.name:18s} {p.description}")
        return 0
    info = preset_info(args.preset)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    t = info["tokens"]
    print(f"preset      {info['preset']}: {info['description']}")
    print(
        f"parameters  {info['total_params']:,} total, {info['trainable_params']:,} trainable ({info['stage']} stage)"
    )
    if info["unused_params"]:
        print(
            f"            {info['unused_params']:,} in the last block's image stream are kept but never run"
        )
    print(
        f"tokens      image {t['image']} ({t['image_per_view']} per view), action {t['action']}, "
        f"tactile {t['tactile']}, state {t['state']}"
    )
    print("model       " + json.dumps(info["model"]))
    print("train       " + json.dumps(info["train"]))
    return 0


def _import_reference(args: argparse.Namespace) -> int:
    from deco.checkpoint import save_checkpoint
    from deco.config import get_preset, to_dict
    from deco.model import DECO
    from deco.model.reference import detect_preset, import_reference_state_dict, read_reference_state_dict

    ref = read_reference_state_dict(args.state_dict)
    name = args.preset
    if name is None:
        name = detect_preset(ref)
        cfg = get_preset(name).model
        print(
            f"preset {name} (found from the shapes of {len(ref)} tensors): action {cfg.action_dim}, "
            f"state {cfg.state_dim}, chunk {cfg.chunk_size}, {cfg.num_views} views, tasks {cfg.num_tasks}, "
            f"tactile {cfg.tactile}, adapter rank {cfg.adapter_rank}; image size {cfg.image_size[0]}x"
            f"{cfg.image_size[1]} is the preset's (shapes do not fix it; pass --preset to choose another)"
        )
    preset = get_preset(name)
    model = DECO(preset.model)
    weights = import_reference_state_dict(model, ref)
    model.load_state_dict(weights)
    stats = None
    if args.stats:
        with open(args.stats) as f:
            stats = json.load(f)
    save_checkpoint(args.out_dir, model, stats=stats, preset=preset.name, train=to_dict(preset.train))
    print(f"wrote {args.out_dir} ({len(weights)} tensors from {args.state_dict})")
    if stats is None:
        print("note: no --stats given; add normalization.json (from `deco stats`) before running the policy")
    return 0
