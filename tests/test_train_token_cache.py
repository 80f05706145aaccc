"""The plug-in stage's image-token cache: same loss as decoding images, keyed by data and trunk."""

from __future__ import annotations

import os

import pytest
import torch

from deco.config import get_preset
from deco.constants import OBS_IMAGE_TOKENS, image_key
from deco.data import ChunkDataset, open_dataset
from deco.data.synthetic import write_synthetic_deco50
from deco.model import DECO, mark_trainable
from deco.policy import DecoPolicy
from deco.train.token_cache import cached_dataset
from helpers import identity_stats


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("tok") / "d50"
    write_synthetic_deco50(root, [9, 7], tasks=[0, 1], height=48, width=64)
    return root


def _policy(seed: int = 0) -> DecoPolicy:
    torch.manual_seed(seed)
    model = DECO(get_preset("debug-p").model)
    mark_trainable(model, "plugin")
    return DecoPolicy(model, identity_stats()).eval()


def _chunks(root) -> ChunkDataset:
    cfg = get_preset("debug-p").model
    return ChunkDataset(open_dataset(root), [0, 1], cfg.chunk_size, image_size=cfg.image_size)


def test_cached_tokens_give_the_loss_of_decoded_images(dataset, tmp_path):
    policy, ds = _policy(), _chunks(dataset)
    logs: list[str] = []
    cached = cached_dataset(ds, policy.image_tokens, policy.model.img_tokens, tmp_path, log=logs.append)
    assert "computed once" in logs[-1]
    idx = [0, 3, 8, 12]
    plain = torch.utils.data.default_collate([ds[i] for i in idx])
    fast = torch.utils.data.default_collate([cached[i] for i in idx])
    assert OBS_IMAGE_TOKENS in fast and image_key("left") not in fast
    noise = torch.randn(len(idx), policy.cfg.chunk_size, policy.cfg.action_dim)
    t = torch.rand(len(idx))
    with torch.no_grad():
        a, _ = policy.compute_loss(plain, noise=noise, t=t)
        b, _ = policy.compute_loss(fast, noise=noise, t=t)
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    for key in fast:  # everything but the images is the same sample
        if key != OBS_IMAGE_TOKENS:
            assert torch.equal(fast[key], plain[key]), key


def test_cache_is_reused_and_invalidated_by_data_or_trunk(dataset, tmp_path):
    policy, ds = _policy(), _chunks(dataset)
    logs: list[str] = []
    cached_dataset(ds, policy.image_tokens, policy.model.img_tokens, tmp_path, log=logs.append)
    cached_dataset(ds, policy.image_tokens, policy.model.img_tokens, tmp_path, log=logs.append)
    assert "from the cache" in logs[-1]
    assert len(list(tmp_path.glob("*.safetensors"))) == 1
    # Another trunk (different weights): a new entry, computed afresh.
    other = _policy(seed=1)
    cached_dataset(ds, other.image_tokens, other.model.img_tokens, tmp_path, log=logs.append)
    assert "computed once" in logs[-1] and len(list(tmp_path.glob("*.safetensors"))) == 2
    # A data file rewritten (newer mtime): a new entry too.
    jpg = next(dataset.rglob("*.jpg"))
    st = jpg.stat()
    os.utime(jpg, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    cached_dataset(_chunks(dataset), policy.image_tokens, policy.model.img_tokens, tmp_path, log=logs.append)
    assert "computed once" in logs[-1] and len(list(tmp_path.glob("*.safetensors"))) == 3


def test_augmented_datasets_are_not_cached(dataset, tmp_path):
    cfg = get_preset("debug-p").model
    ds = ChunkDataset(open_dataset(dataset), [0], cfg.chunk_size, image_size=cfg.image_size, augment=True)
    policy = _policy()
    with pytest.raises(ValueError, match="augment"):
        cached_dataset(ds, policy.image_tokens, policy.model.img_tokens, tmp_path)
