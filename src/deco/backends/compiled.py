"""The torch-compile backend: a DecoPolicy whose sampler is compiled by torch.compile (Inductor).

The whole chunk, the observation's encoding and the few Euler steps of the velocity, is one compiled
function of the network's inputs and the noise, so Inductor fuses across the steps as well as inside
them; the input preparation (normalisation, tactile scaling) and the noise stay eager, as in
DecoPolicy. The schedule's times are constants of the graph: another `num_steps` compiles again.

Compilation happens at load (`compile_sampler(policy)` runs one chunk of a zero observation at batch 1),
so a robot's first chunk does not pay it; it takes minutes on a small CPU. Each further batch size (the
server batches its clients' requests) compiles once more when it first appears. Where the compiled
graph computes as eager PyTorch does (the same GEMMs, sums in the same order), its actions equal eager
fp32's; benchmarks/inference.py reports the difference and the speed.

DP and ACT stay on the torch backend.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import Tensor

from deco.flow import euler_sample
from deco.model.deco import DECO
from deco.observation import observation_features
from deco.policy import DecoPolicy


def chunk_function(
    model: DECO, inputs: Mapping[str, Tensor | None], noise: Tensor, times: list[float]
) -> Tensor:
    """Encode, then Euler from times[0] (noise) to times[-1] (data): DecoPolicy.sample_chunk's arithmetic."""
    ctx = model.encode(**inputs)
    return euler_sample(lambda x, t: model.velocity(ctx, x, t), noise, times)


def example_batch(policy: DecoPolicy, batch_size: int = 1) -> dict[str, Tensor]:
    """A zero observation batch of the policy's inputs (deco.observation's features, prepared as a batch:
    images uint8 [B, 3, H, W] at their fitted size, vectors [B, n], the task index 0)."""
    dev, batch = policy.device, {}
    for key, f in observation_features(policy).items():
        if f.kind == "image":
            batch[key] = torch.zeros(batch_size, 3, *f.fitted_to, dtype=torch.uint8, device=dev)
        elif f.kind == "vector":
            batch[key] = torch.zeros(batch_size, f.size, device=dev)
        else:
            batch[key] = torch.zeros(batch_size, dtype=torch.long, device=dev)
    return batch


def compile_sampler(policy: DecoPolicy, **compile_options: Any) -> DecoPolicy:
    """Compile `policy`'s sampler in place (torch.compile of `chunk_function`, one graph per batch size)
    and pay the compilation now, on a zero observation at batch 1. Returns the policy."""
    if not isinstance(policy, DecoPolicy):
        raise ValueError(
            f"the torch-compile backend compiles DECO's sampler; a {type(policy).__name__} runs on the torch "
            "backend"
        )
    options = {"dynamic": False, **compile_options}
    policy.compiled_sampler = None
    # Inputs made outside inference_mode and sampled inside it, as PolicyRuntime does, and an eager chunk
    # first, which fills the network's caches (the RoPE tables): the guards of the graph compiled next then
    # hold for the first real chunk.
    batch = example_batch(policy)
    noise = policy._noise(1, torch.Generator().manual_seed(0))
    with torch.inference_mode():
        policy.predict_action_chunk(batch, noise=noise)
    policy.compiled_sampler = torch.compile(chunk_function, **options)
    with torch.inference_mode():
        policy.predict_action_chunk(batch, noise=noise)
    return policy
