"""Image-token cache for the plug-in stage: the frozen trunk's tokens of each frame, computed once.

In the plug-in stage the image tokenizer (ResNet trunk, projection and view embeddings) is frozen and its
BatchNorm is in eval mode, so without augmentation a frame's image tokens are the same at every step.
`cached_dataset` computes them once for every sample of a `ChunkDataset`, stores them under a key made
of the dataset's fingerprint (its files' names, sizes and modification times, the episodes, the image
size and fitting) and a hash of the tokenizer's weights, and returns a dataset that hands out the tokens
(`observation.image_tokens`, float32 [L_img, D]) instead of decoding images. A change to either the data
or the trunk gives a new key, so a stale cache is never read. Files are safetensors, written atomically.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from deco.constants import OBS_IMAGE_TOKENS, image_key
from deco.data.chunks import ChunkDataset


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "deco" / "image_tokens"


def module_hash(module: torch.nn.Module) -> str:
    """sha256 of a module's parameters and buffers (names, dtypes, shapes and bytes)."""
    h = hashlib.sha256()
    for name, t in sorted(module.state_dict().items()):
        t = t.detach().cpu().contiguous().reshape(-1)
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def dataset_fingerprint(ds: ChunkDataset) -> str:
    """sha256 of what a sample's images depend on: the source's files, the episodes, the image fitting."""
    src = ds.source
    h = hashlib.sha256()
    meta = {
        "source": type(src).__name__,
        "root": str(Path(src.root).resolve()),
        "episodes": [src.episode_names[e] for e in ds.episodes],
        "lengths": [int(src.episode_lengths[e]) for e in ds.episodes],
        "cameras": list(src.cameras),
        "image_size": list(ds.image_size),
        "resize": ds.resize,
    }
    h.update(json.dumps(meta, sort_keys=True).encode())
    root = Path(src.root)
    files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
    for p in files:
        st = p.stat()
        h.update(f"{p.relative_to(root) if p != root else p.name}|{st.st_size}|{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


class TokenDataset(torch.utils.data.Dataset):
    """A `ChunkDataset` whose images are replaced by cached image tokens (same indices, same samples)."""

    def __init__(self, base: ChunkDataset, tokens: torch.Tensor) -> None:
        if len(tokens) != len(base):
            raise ValueError(f"{len(tokens)} cached token rows for a dataset of {len(base)} samples")
        self.base = base
        self.tokens = tokens  # [N, L_img, D]

    def __len__(self) -> int:
        return len(self.base)

    def set_epoch(self, epoch: int) -> None:
        self.base.set_epoch(epoch)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        sample = self.base.sample(int(index), images=False)
        sample[OBS_IMAGE_TOKENS] = self.tokens[int(index)]
        return sample


def cached_dataset(
    ds: ChunkDataset,
    encode: Callable[[dict[str, torch.Tensor]], torch.Tensor],
    trunk: torch.nn.Module,
    cache_dir: str | Path | None = None,
    batch_size: int = 32,
    log: Callable[[str], None] = print,
) -> TokenDataset:
    """`ds` with its image tokens from the cache, computing and storing them first when missing.

    `encode` maps a collated batch (uint8 images) to tokens [B, L_img, D] with the frozen tokenizer
    `trunk` (whose weights are part of the key). `ds` must not augment: augmented images differ each
    epoch and cannot be cached.
    """
    if ds.augment:
        raise ValueError("image tokens of an augmented dataset change every epoch: turn augmentation off")
    if ds.obs_horizon != 1:
        raise ValueError(f"the token cache holds one frame per sample, not obs_horizon={ds.obs_horizon}")
    key = hashlib.sha256(f"{dataset_fingerprint(ds)}|{module_hash(trunk)}".encode()).hexdigest()[:32]
    path = Path(cache_dir) if cache_dir else default_cache_dir()
    file = path / f"{key}.safetensors"
    if file.exists():
        tokens = load_file(str(file))["tokens"]
        if len(tokens) == len(ds):
            log(f"image tokens: {len(ds)} samples from the cache {file}")
            return TokenDataset(ds, tokens)
    tokens = compute_tokens(ds, encode, batch_size)
    path.mkdir(parents=True, exist_ok=True)
    tmp = file.with_name(f".{file.name}.{os.getpid()}.tmp")
    save_file({"tokens": tokens}, str(tmp))
    os.replace(tmp, file)
    log(f"image tokens: {len(ds)} samples computed once and cached in {file}")
    return TokenDataset(ds, tokens)


@torch.no_grad()
def compute_tokens(
    ds: ChunkDataset, encode: Callable[[dict[str, torch.Tensor]], torch.Tensor], batch_size: int = 32
) -> torch.Tensor:
    cams = [image_key(c) for c in ds.source.cameras]
    out = []
    for start in range(0, len(ds), batch_size):
        samples = [ds.sample(i, images=True) for i in range(start, min(start + batch_size, len(ds)))]
        batch = {k: torch.stack([s[k] for s in samples]) for k in cams}
        out.append(encode(batch).float().cpu())
    return torch.cat(out).contiguous()  # [N, L_img, D]
