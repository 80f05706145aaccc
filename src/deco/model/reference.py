"""Parameter names of the public DECO reference code, mapped onto ours.

The top-level module names follow reference spec §1 and §6 (`img_encoder`, `img_head`,
`pos_idx_embedd`, `obs_encoder`, `task_encoder`, `prompt_head`, `time_embedd`, `action_encoder`,
`action_embedd`, `linear`, `mmattn.<i>.*`, `*_pi` adapters, `tactile_key/value`, and for DECO-50 tactile
`tactile_encoder`, `gated`, `pos_tac_embedd`; for image tactile `tac_encoder`, `tac_head`,
`tac_pos_embed`, `tac_idx_embedd`). Inside those modules the reference builds Sequentials whose index
we follow: `time_embedd` and `pos_tac_embedd` start with the parameter-free sinusoid (so their Linears
are .1 and .3), MLPs are Linear-act-Linear (.0, .2), and the QK norm holds `query_norm.scale` /
`key_norm.scale` as in flux. The adaLN module keeps its Linear under the attribute `linear`
(`mmattn.N.img_bais.linear.weight`), as in the reference's real state dicts
(`shared/reference/reference-state-dict/*.txt`).

Files come as the reference's training script writes them: a bare state dict (`best.pth`,
`epoch_*.pth`), or the `last_weights.pth` dictionary whose `model` entry holds it, with or without
the `module.` prefix of DistributedDataParallel. The published checkpoints carry no config, so
`detect_preset` finds the preset whose tensor names and shapes match exactly.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import torch

from deco.config import PRESETS, ModelConfig
from deco.model.deco import DECO

# (our name pattern, reference name template); the first match wins.
_RULES: list[tuple[str, str]] = [
    (r"img_tokens\.trunk\.(.+)", r"img_encoder.\1"),
    (r"img_tokens\.head\.(.+)", r"img_head.\1"),
    (r"img_tokens\.view_embed\.weight", r"pos_idx_embedd.weight"),
    (r"state_in\.(.+)", r"obs_encoder.\1"),
    (r"task_embed\.weight", r"task_encoder.weight"),
    (r"prompt_in\.(.+)", r"prompt_head.\1"),
    (r"time_in\.0\.(.+)", r"time_embedd.1.\1"),
    (r"time_in\.2\.(.+)", r"time_embedd.3.\1"),
    (r"act_in\.(.+)", r"action_encoder.\1"),
    (r"act_pos", r"action_embedd"),
    (r"final\.(.+)", r"linear.\1"),
    # taxel encoder (DECO-50)
    (r"tac_encoder\.taxel_mlp\.(.+)", r"tactile_encoder.\1"),
    (r"tac_encoder\.gate\.weight", r"gated.weight"),
    (r"tac_encoder\.value_embed\.mlp\.0\.(.+)", r"pos_tac_embedd.1.\1"),
    (r"tac_encoder\.value_embed\.mlp\.2\.(.+)", r"pos_tac_embedd.3.\1"),
    # tactile-image encoder (UniVTAC)
    (r"tac_encoder\.trunk\.(.+)", r"tac_encoder.\1"),
    (r"tac_encoder\.head\.(.+)", r"tac_head.\1"),
    (r"tac_encoder\.pos_embed", r"tac_pos_embed"),
    (r"tac_encoder\.sensor_embed\.weight", r"tac_idx_embedd.weight"),
    # blocks
    (r"blocks\.(\d+)\.(img|act)_mod\.lin\.(.+)", r"mmattn.\1.\2_bais.linear.\3"),
    (r"blocks\.(\d+)\.(img|act)_(qkv|proj|mlp)_ad\.(.+)", r"mmattn.\1.\2_\3_pi.\4"),
    (r"blocks\.(\d+)\.tac_(key|value)\.(.+)", r"mmattn.\1.tactile_\2.\3"),
    (r"blocks\.(\d+)\.(.+)", r"mmattn.\1.\2"),
]


class ReferenceImportError(ValueError):
    pass


def reference_name(ours: str) -> str:
    for pattern, template in _RULES:
        m = re.fullmatch(pattern, ours)
        if m:
            return m.expand(template)
    raise ReferenceImportError(f"parameter {ours!r} has no counterpart in the reference code")


def export_reference_state_dict(model: DECO) -> dict[str, torch.Tensor]:
    """Our weights under the reference's names (for tests and for users going the other way)."""
    return {reference_name(k): v for k, v in model.state_dict().items()}


def _unwrap(obj: object, where: str = "the file") -> dict[str, torch.Tensor]:
    """The state dict inside what the reference's training script saved: a bare one, or a dict whose
    `model` (or `state_dict`, `module`) entry holds it; strip DistributedDataParallel's `module.`."""
    if not isinstance(obj, Mapping):
        raise ReferenceImportError(f"{where} holds a {type(obj).__name__}, expected a state dict (a mapping)")
    for key in ("model", "state_dict", "module"):
        if key in obj and isinstance(obj[key], Mapping):
            return _unwrap(obj[key], f"{where}[{key!r}]")
    bad = [k for k, v in obj.items() if not isinstance(k, str) or not isinstance(v, torch.Tensor)]
    if bad or not obj:
        raise ReferenceImportError(
            f"{where} is not a state dict (a mapping of names to tensors, or a dict with a 'model' entry "
            f"holding one); top-level keys: {sorted(map(str, obj))[:10]}"
        )
    prefix = "module."
    if all(k.startswith(prefix) for k in obj):
        return {k[len(prefix) :]: v for k, v in obj.items()}
    return dict(obj)


def read_reference_state_dict(path: str | Path) -> Mapping[str, torch.Tensor]:
    """Read a reference .pth with weights_only=True (no code runs) or a .safetensors file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {path}")
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        return load_file(str(path))
    return _unwrap(torch.load(path, map_location="cpu", weights_only=True), str(path))


@functools.cache
def _expected_shapes(cfg: ModelConfig) -> dict[str, tuple[int, ...]]:
    # On the meta device: names and shapes without allocating 100 M parameters per preset.
    with torch.device("meta"):
        model = DECO(cfg)
    return {reference_name(k): tuple(v.shape) for k, v in model.state_dict().items()}


@dataclass(frozen=True)
class PresetMatch:
    name: str  # preset name
    mismatches: int  # keys missing, unknown or of another shape (0 = exact)


def rank_presets(ref: Mapping[str, torch.Tensor]) -> list[PresetMatch]:
    """Every preset, best first, by how many reference keys and shapes disagree with it."""
    shapes = {k: tuple(v.shape) for k, v in ref.items()}
    ranked = []
    for name, preset in PRESETS.items():
        if preset.model.policy != "deco":  # the baselines (DP, ACT) have no reference state dict
            continue
        try:
            want = _expected_shapes(preset.model)
        except ReferenceImportError:  # a design the reference does not have (the permuted pathway)
            continue
        bad = len(set(want) ^ set(shapes)) + sum(1 for k in want if k in shapes and shapes[k] != want[k])
        ranked.append(PresetMatch(name, bad))
    return sorted(ranked, key=lambda m: m.mismatches)


def detect_preset(ref: Mapping[str, torch.Tensor]) -> str:
    """The preset whose tensor names and shapes equal the state dict's. Shapes say nothing of the
    image size, so presets that differ only there tie; the first in PRESETS (the paper's) wins."""
    ranked = rank_presets(ref)
    exact = [m.name for m in ranked if m.mismatches == 0]
    if not exact:
        near = ", ".join(f"{m.name} ({m.mismatches} keys differ)" for m in ranked[:3])
        raise ReferenceImportError(
            f"no preset has the names and shapes of this state dict ({len(ref)} tensors); closest: {near}. "
            "Pass --preset NAME to see which keys differ."
        )
    return exact[0]


def import_reference_state_dict(model: DECO, ref: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Map a reference state dict onto `model`'s names; refuse unknown, missing or mis-shaped keys,
    listing all of them."""
    ours = model.state_dict()
    wanted = {reference_name(k): k for k in ours}
    missing = sorted(set(wanted) - set(ref))
    unknown = sorted(set(ref) - set(wanted))
    shapes = [
        f"{r}: file {tuple(ref[r].shape)}, model {tuple(ours[o].shape)}"
        for r, o in sorted(wanted.items())
        if r in ref and tuple(ref[r].shape) != tuple(ours[o].shape)
    ]
    if missing or unknown or shapes:
        parts = ["the state dict does not match the preset:"]
        if missing:
            parts.append(f"  missing keys ({len(missing)}): {missing}")
        if unknown:
            parts.append(f"  unknown keys ({len(unknown)}): {unknown}")
        if shapes:
            parts.append(f"  mis-shaped keys ({len(shapes)}): {shapes}")
        raise ReferenceImportError("\n".join(parts))
    return {o: ref[r].to(ours[o].dtype) for r, o in wanted.items()}
