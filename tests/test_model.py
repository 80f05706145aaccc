import dataclasses
import math

import pytest
import torch

from deco.baselines.policies import build_network
from deco.config import PRESETS, ModelConfig, get_preset
from deco.model import DECO, count_parameters, is_plugin_parameter, mark_trainable
from deco.model.layers import Rope2D, apply_rope
from deco.policy import DecoPolicy
from helpers import identity_stats, random_batch

PAPER_COUNTS = {  # preset: (total, trainable in its stage)
    "deco": (83_052_892, 83_052_892),
    "deco-cs": (84_140_380, 84_140_380),
    "deco-ds": (89_414_542, 89_414_542),
    "deco-p": (91_019_278, 7_966_386),
    "deco-r18": (72_944_732, 72_944_732),
    "deco-p-r18": (80_911_118, 7_966_386),
    "univtac": (83_014_473, 83_014_473),
    "univtac-p": (101_333_001, 18_318_528),
    "libero": (83_028_295, 83_028_295),
    "robotwin": (86_303_054, 86_303_054),
}


@pytest.mark.parametrize("name", sorted(PAPER_COUNTS))
def test_parameter_counts_match_the_paper_and_reference(name):
    preset = get_preset(name)
    model = DECO(preset.model)
    mark_trainable(model, preset.train.stage)
    assert (count_parameters(model), count_parameters(model, trainable_only=True)) == PAPER_COUNTS[name]


@pytest.mark.parametrize("name", ["sim-small-rel-p", "sim-small-rel-p-blind"])
def test_cpu_adapter_trains_under_a_tenth_of_the_plugin_model(name):
    # The paper's plug-in claim: under 10% of the parameters. sim-small-p (taxel MLP 512 wide) is at 10.7%.
    preset = get_preset(name)
    model = DECO(preset.model)
    mark_trainable(model, preset.train.stage)
    total, trainable = count_parameters(model), count_parameters(model, trainable_only=True)
    assert (total, trainable) == (24_658_830, 2_144_562)
    assert trainable < 0.1 * total


def test_config_validation_and_preset_lookup():
    with pytest.raises(ValueError, match="not divisible"):
        ModelConfig(dim=100, heads=8)
    with pytest.raises(ValueError, match="adapters need"):
        ModelConfig(adapter_rank=8)
    with pytest.raises(KeyError, match="did you mean 'deco-p'"):
        get_preset("deco_p")


def _pair(seed=0):
    torch.manual_seed(seed)
    vision = DECO(get_preset("debug").model).eval()
    with torch.no_grad():  # stand in for a trained base: a zero head would block every gradient
        vision.final.weight.normal_(std=0.05)
        vision.act_pos.normal_(std=0.05)
    plugin = DECO(get_preset("debug-p").model).eval()
    missing, unexpected = plugin.load_state_dict(vision.state_dict(), strict=False)
    assert not unexpected and missing and all(is_plugin_parameter(k) for k in missing)
    return vision, plugin


def test_fresh_plugin_model_is_bit_identical_to_its_vision_base():
    vision, plugin = _pair()
    stats = identity_stats()
    pv, pp = DecoPolicy(vision, stats), DecoPolicy(plugin, stats)
    batch = random_batch(plugin.cfg)
    noise = torch.randn(2, plugin.cfg.chunk_size, plugin.cfg.action_dim)
    with torch.inference_mode():
        a = pv.sample_chunk(batch, noise=noise)
        b = pp.sample_chunk(batch, noise=noise)
    assert torch.equal(a, b)


def test_plugin_step_leaves_every_base_parameter_and_bn_buffer_unchanged():
    _, plugin = _pair()
    policy = DecoPolicy(plugin, identity_stats())
    trainable = mark_trainable(plugin, "plugin")
    assert trainable and all(is_plugin_parameter(n) for n in trainable)
    policy.train()
    bn = [m for m in plugin.img_tokens.trunk.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    assert bn and not any(m.training for m in bn)  # frozen trunk keeps its BN statistics
    before = {k: v.clone() for k, v in plugin.state_dict().items()}
    opt = torch.optim.AdamW([p for p in plugin.parameters() if p.requires_grad], lr=1e-2)
    for _ in range(2):
        loss, _ = policy.compute_loss(random_batch(plugin.cfg))
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = plugin.state_dict()
    changed = [k for k in before if not torch.equal(before[k], after[k])]
    assert changed and all(is_plugin_parameter(k) for k in changed)
    assert any(".act_mlp_ad.up." in k for k in changed)


def test_cached_encodings_equal_recomputing_every_step():
    torch.manual_seed(0)
    model = DECO(get_preset("debug-ds").model).eval()
    for p in model.parameters():  # tactile values start at zero: make the cross path matter
        p.data.add_(0.01 * torch.randn_like(p))
    policy = DecoPolicy(model, identity_stats())
    batch = random_batch(model.cfg)
    noise = torch.randn(2, model.cfg.chunk_size, model.cfg.action_dim)
    with torch.inference_mode():
        cached = policy.sample_chunk(batch, noise=noise)
        inputs = policy.model_inputs(batch)
        from deco.flow import euler_sample

        recomputed = euler_sample(lambda x, t: model(x, t, **inputs), noise, policy.schedule())
    assert torch.equal(cached, recomputed)


def test_last_block_skip_matches_full_computation():
    torch.manual_seed(0)
    model = DECO(get_preset("debug").model).eval()
    for p in model.parameters():
        p.data.add_(0.02 * torch.randn_like(p))
    policy = DecoPolicy(model, identity_stats())
    ctx = policy.encode(random_batch(model.cfg))
    x, t = torch.randn(2, 8, 28), torch.tensor([0.3, 0.9])
    with torch.inference_mode():
        fast = model.velocity(ctx, x, t)
        vec = ctx.cond + model.time_in(
            __import__("deco.model.layers", fromlist=["x"]).timestep_embedding(t, model.cfg.dim)
        )
        img, act = ctx.img, model.act_in(x) + model.act_pos
        for i, blk in enumerate(model.blocks):
            img, act = blk(img, act, vec, ctx.rope, model.cfg.num_views, ctx.cross[i], img_out=True)
        full = model.final(act)
    assert torch.allclose(fast, full, atol=1e-6, rtol=1e-5)
    assert any("blocks.1.img_mlp" in n for n in model.unused_parameter_names())


def test_rope_positions_follow_the_reference_pixel_grid():
    rope = Rope2D(64, (180, 320))
    cos, sin = rope.tables(6, 10, torch.device("cpu"), torch.float32)  # UniVTAC: rows 30 i, cols 32 j
    assert cos.shape == (60, 64)
    theta = 10_000 ** (-torch.arange(16) * 2 / 32)
    token = 2 * 10 + 3  # row 2, column 3
    ang = torch.cat([60 * theta, 96 * theta])
    assert torch.allclose(cos[token], torch.cat([ang, ang]).cos(), atol=1e-5)
    assert rope.tables(6, 10, torch.device("cpu"), torch.float32)[0] is cos  # cached
    # every view gets the same rotation; RoPE preserves norms
    x = torch.randn(1, 2, 2 * 60, 64)
    y = apply_rope(x, cos, sin, num_views=2)
    assert torch.allclose(y[:, :, :60], apply_rope(x[:, :, :60], cos, sin, 1))
    assert torch.allclose(y.norm(dim=-1), x.norm(dim=-1), atol=1e-4)


@pytest.mark.parametrize("name", ["debug", "debug-cs", "debug-ds", "debug-p", "debug-permuted"])
def test_variants_produce_velocity_of_the_chunk_shape_and_train(name):
    torch.manual_seed(0)
    preset = get_preset(name)
    model = DECO(preset.model)
    mark_trainable(model, "scratch")
    policy = DecoPolicy(model, identity_stats())
    batch = random_batch(model.cfg)
    loss, _ = policy.compute_loss(batch)
    assert loss.isfinite()
    loss.backward()
    assert model.final.weight.grad is not None and model.final.weight.grad.abs().sum() > 0
    with torch.inference_mode():
        chunk = policy.predict_action_chunk(batch, generator=torch.Generator().manual_seed(0))
    assert chunk.shape == (2, model.cfg.chunk_size, model.cfg.action_dim)


def test_prompt_and_tactile_image_variants():
    base = get_preset("debug").model
    cfg = dataclasses.replace(
        base, prompt_dim=16, tactile="images", tactile_image_size=(64, 96), adapter_rank=4
    )
    model = DECO(cfg).eval()
    assert model.tac_encoder.pos_embed.shape[1] == 2 * 3  # 64x96 -> 2x3 tokens per sensor
    b = 2
    imgs = torch.randn(b, 2, 3, 64, 64)
    prompt, mask = torch.randn(b, 5, 16), torch.tensor([[1, 1, 1, 0, 0], [1, 1, 1, 1, 1]], dtype=torch.bool)
    tac = torch.randn(b, 2, 3, 64, 96)
    x, t = torch.randn(b, 8, 28), torch.rand(b)
    kw = dict(images=imgs, state=torch.randn(b, 28), task=torch.zeros(b, dtype=torch.long), tactile=tac)
    v = model(x, t, prompt=prompt, prompt_mask=mask, **kw)
    assert v.shape == (b, 8, 28)
    prompt2 = prompt.clone()
    prompt2[0, 3:] = 1e3  # masked-out prompt tokens change nothing
    assert torch.allclose(model(x, t, prompt=prompt2, prompt_mask=mask, **kw)[0], v[0], atol=1e-5)


def test_timestep_embedding_uses_raw_time_sin_first():
    from deco.model.layers import timestep_embedding

    e = timestep_embedding(torch.tensor([0.5]), 512)
    f = torch.exp(-math.log(10_000) * torch.arange(256) / 255)
    assert torch.allclose(e[0, :256], torch.sin(0.5 * f)) and torch.allclose(e[0, 256:], torch.cos(0.5 * f))


def test_taxel_value_scale_turns_the_sinusoid_so_nearby_forces_give_distinct_tokens():
    """The paper's taxel tokens embed a value in [0, 1] with frequencies of at most 1: two palm readings 0.30
    and 0.38 (sliding and seated on plug_insert) give tokens under 1% apart. Scaled by 1000 they differ by
    a fifth of a token's norm or more. A scale of 1 is the paper's computation exactly."""
    from deco.constants import PAD_LAYOUTS
    from deco.model.tactile import TaxelEncoder

    torch.manual_seed(0)
    enc = TaxelEncoder(PAD_LAYOUTS["inspire"], 2, 64, 32)
    x = torch.zeros(2, 2, 1062)
    x[0, 1, -112:], x[1, 1, -112:] = 0.30, 0.38  # the right palm pad
    with torch.no_grad():
        paper = enc(x)
        enc.value_scale = 1000.0
        scaled = enc(x)
        enc.value_scale = 1.0
        assert torch.equal(enc(x), paper)
    gap = lambda t: ((t[0] - t[1]).norm() / t[0].norm()).item()  # noqa: E731
    assert gap(paper) < 0.01 < 0.2 < gap(scaled)
    cfg = ModelConfig(tactile="taxels", tactile_value_scale=1000.0)
    assert DECO(dataclasses.replace(cfg, dim=64, heads=2, depth=1)).tac_encoder.value_scale == 1000.0
    with pytest.raises(ValueError, match="tactile_value_scale must be > 0"):
        ModelConfig(tactile="taxels", tactile_value_scale=0.0)


def test_presets_all_build_and_validate():
    for name, preset in PRESETS.items():
        if name.startswith(("debug", "sim-small")):
            build_network(preset.model)  # DECO, or a baseline (deco.baselines)
