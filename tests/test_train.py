import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from deco.checkpoint import CheckpointError, load_model, load_with_adapter, save_checkpoint
from deco.config import TrainConfig, get_preset
from deco.data.synthetic import write_synthetic_deco50
from deco.model import DECO, is_plugin_parameter
from deco.train.trainer import latest_checkpoint
from helpers import wake

ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
FAST = ["--set", "augment=false", "--set", "num_workers=0", "--no-progress", "--device", "cpu"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data") / "d50"
    write_synthetic_deco50(root, [14, 12, 16, 10], tasks=[0, 1, 0, 1], height=48, width=64)
    return root


def deco(*args: str, check: bool = True, timeout: float = 300) -> subprocess.CompletedProcess:
    r = subprocess.run(
        [sys.executable, "-m", "deco", *args], capture_output=True, text=True, env=ENV, timeout=timeout
    )
    if check:
        assert r.returncode == 0, r.stderr[-3000:]
    return r


def weights(run: Path) -> dict[str, torch.Tensor]:
    return load_file(str(latest_checkpoint(run) / "training_state" / "weights.safetensors"))


def test_cli_trains_debug_preset_and_writes_a_usable_run(dataset, tmp_path):
    run = tmp_path / "run"
    deco(
        "train",
        "--preset",
        "debug",
        "--data",
        str(dataset),
        "--out",
        str(run),
        "--steps",
        "6",
        "--set",
        "val_every=3",
        *FAST,
    )
    for name in ("config.json", "stats.json", "metrics.jsonl", "loss.png", "best/model.safetensors"):
        assert (run / name).exists(), name
    assert list((run / "tb").iterdir())
    cfg = json.loads((run / "config.json").read_text())
    assert set(cfg["train_episodes"]).isdisjoint(cfg["val_episodes"]) and cfg["val_episodes"]
    metrics = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert any("val/l1_per_chunk_step" in m and len(m["val/l1_per_chunk_step"]) == 8 for m in metrics)
    from deco.policy import DecoPolicy

    policy = DecoPolicy.from_checkpoint(latest_checkpoint(run))
    assert policy.checkpoint_config["data"]["cameras"] == ["left", "right"]


def test_overfitting_one_batch_lowers_the_loss_tenfold(dataset):
    from deco.data import ChunkDataset, open_dataset
    from deco.data.stats import compute_stats
    from deco.policy import DecoPolicy
    from deco.train.optim import make_optimizer

    torch.manual_seed(0)
    src = open_dataset(dataset)
    preset = get_preset("debug")
    ds = ChunkDataset(src, [0], preset.model.chunk_size, image_size=preset.model.image_size)
    batch = torch.utils.data.default_collate([ds[i] for i in (0, 5, 9, 13)])
    model = DECO(preset.model)
    model.img_tokens.trunk.requires_grad_(False)  # keeps the test fast; the transformer must still fit
    policy = DecoPolicy(model, compute_stats(src))
    params = [p for p in policy.parameters() if p.requires_grad]
    opt = make_optimizer(params, preset.train.__class__(lr=1e-3, lr_min=1e-6))
    g = torch.Generator().manual_seed(0)
    noise, t = torch.randn(4, 8, 28, generator=g), torch.rand(4, generator=g)
    losses = []
    for _ in range(200):
        loss, _ = policy.compute_loss(batch, noise=noise, t=t)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0] / 10, (losses[0], losses[-1])


@pytest.fixture(scope="module")
def vision_base(dataset, tmp_path_factory) -> Path:
    """A stand-in for a trained vision checkpoint (non-zero head, so gradients reach the adapter)."""
    from deco.data import open_dataset
    from deco.data.stats import compute_stats

    torch.manual_seed(0)
    vision = DECO(get_preset("debug").model)
    with torch.no_grad():
        vision.final.weight.normal_(std=0.05)
    path = tmp_path_factory.mktemp("base") / "vision"
    save_checkpoint(path, vision, stats=compute_stats(open_dataset(dataset)), preset="debug")
    return path


def test_two_gloo_processes_match_one_process_with_the_same_global_batch(dataset, vision_base, tmp_path):
    # The plug-in stage keeps the trunk's BatchNorm frozen, so per-process batch statistics (CPU has no
    # SyncBatchNorm) do not enter; what is compared is DDP's gradient averaging and the batch layout.
    common = [
        "--preset",
        "debug-p",
        "--init-from",
        str(vision_base),
        "--data",
        str(dataset),
        "--steps",
        "3",
        "--set",
        "ema_decay=0",
        "--set",
        "val_fraction=0",
        "--set",
        "warmup_steps=1",
        "--lr",
        "1e-3",
        *FAST,
    ]
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "torch.distributed.run",
            "--standalone",
            "--nproc_per_node",
            "2",
            "-m",
            "deco",
            "train",
            "--out",
            str(tmp_path / "ddp"),
            "--batch-size",
            "2",
            *common,
        ],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "weights equal on all 2 processes" in r.stdout
    deco("train", "--out", str(tmp_path / "single"), "--batch-size", "4", *common)
    assert json.loads((tmp_path / "ddp" / "config.json").read_text())["world_size"] == 2
    a, b = weights(tmp_path / "ddp"), weights(tmp_path / "single")
    init = load_file(str(vision_base / "model.safetensors"))
    moved = max(b[k].abs().max().item() for k in b if "_ad.up." in k)
    assert moved > 1e-4  # the adapters trained
    assert all(torch.equal(a[k], init[k]) for k in init)
    worst = max((a[k] - b[k]).abs().max().item() for k in a)
    assert worst < 1e-5, worst


def test_resume_equals_uninterrupted_training(dataset, tmp_path):
    common = [
        "--preset",
        "debug",
        "--data",
        str(dataset),
        "--steps",
        "4",
        "--set",
        "save_every=2",
        "--set",
        "val_fraction=0",
        "--set",
        "keep_last=5",
        *FAST,
    ]
    deco("train", "--out", str(tmp_path / "full"), *common)
    deco("train", "--out", str(tmp_path / "cut"), *common)
    import shutil

    shutil.rmtree(tmp_path / "cut" / "checkpoints" / "step_0000004")  # as if the run died after step 2
    assert latest_checkpoint(tmp_path / "cut").name == "step_0000002"
    deco("train", "--resume", str(tmp_path / "cut"), *FAST)
    a, b = weights(tmp_path / "full"), weights(tmp_path / "cut")
    assert all(torch.equal(a[k], b[k]) for k in a)
    ema_a = load_file(str(latest_checkpoint(tmp_path / "full") / "model.safetensors"))
    ema_b = load_file(str(latest_checkpoint(tmp_path / "cut") / "model.safetensors"))
    assert all(torch.equal(ema_a[k], ema_b[k]) for k in ema_a)


def test_plugin_stage_trains_only_the_adapter(dataset, vision_base, tmp_path):
    run = tmp_path / "plugin"
    deco(
        "train",
        "--preset",
        "debug-p",
        "--data",
        str(dataset),
        "--out",
        str(run),
        "--steps",
        "3",
        "--init-from",
        str(vision_base),
        "--lr",
        "1e-3",
        "--set",
        "warmup_steps=1",
        *FAST,
    )
    trained = weights(run)
    base = load_file(str(vision_base / "model.safetensors"))
    for k, v in base.items():  # every base parameter and BatchNorm buffer, bit for bit
        assert torch.equal(trained[k], v), k
    fresh = DECO(get_preset("debug-p").model).state_dict()
    changed = [k for k in trained if k not in base and not torch.equal(trained[k], fresh[k])]
    assert changed and all(is_plugin_parameter(k) for k in changed)
    model, _, _ = load_with_adapter(vision_base, run / "adapter")
    ema = load_file(str(latest_checkpoint(run) / "model.safetensors"))
    assert torch.equal(
        model.state_dict()["blocks.0.act_mlp_ad.up.weight"], ema["blocks.0.act_mlp_ad.up.weight"]
    )
    other = tmp_path / "other"
    save_checkpoint(
        other, DECO(get_preset("debug").model), stats=json.loads((run / "stats.json").read_text())
    )
    with pytest.raises(CheckpointError, match="refusing"):
        load_with_adapter(other, run / "adapter")


def _start(run: Path, dataset: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "deco",
            "train",
            "--preset",
            "debug",
            "--data",
            str(dataset),
            "--out",
            str(run),
            "--steps",
            "100000",
            "--set",
            "val_fraction=0",
            *FAST,
            *extra,
        ],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for(pred, timeout=120.0):
    end = time.time() + timeout
    while time.time() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def test_sigterm_writes_a_checkpoint_and_exits_cleanly(dataset, tmp_path):
    run = tmp_path / "run"
    p = _start(run, dataset)
    assert _wait_for(lambda: (run / "metrics.jsonl").is_file() and (run / "metrics.jsonl").stat().st_size > 0)
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err[-2000:]
    ck = latest_checkpoint(run)
    state = json.loads((ck / "training_state" / "state.json").read_text())
    assert state["progress"]["reason"] == "signal" and state["progress"]["step"] >= 1
    load_model(ck)


def test_sigkill_while_checkpointing_leaves_the_previous_checkpoint_loadable(dataset, tmp_path):
    run = tmp_path / "run"
    p = _start(run, dataset, "--set", "save_every=1", "--set", "keep_last=2")
    ckpts = run / "checkpoints"
    assert _wait_for(lambda: len(list(ckpts.glob("step_*"))) >= 1)
    # kill while the next checkpoint is being staged
    _wait_for(lambda: any(ckpts.glob(".*tmp")), timeout=30)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    ck = latest_checkpoint(run)
    assert ck is not None
    model, _, _ = load_model(ck)
    load_file(str(ck / "training_state" / "optimizer.safetensors"))


def test_shape_mismatch_names_the_set_keys_that_fix_it(dataset, tmp_path):
    for sets, hint in (
        (["num_views=3", "num_tasks=1"], "--set num_views=2"),
        (["num_tasks=1"], "--set num_tasks=2"),
    ):
        args = [a for kv in sets for a in ("--set", kv)]
        run = ["train", "--preset", "debug", "--data", str(dataset), "--out", str(tmp_path / hint[6:15])]
        r = deco(*run, "--steps", "1", *args, *FAST, check=False)
        assert r.returncode == 2 and hint in r.stderr, r.stderr[-2000:]


def test_weighted_epochs_draw_by_weight_the_same_on_every_rank(monkeypatch):
    from deco.train import optim
    from deco.train.optim import StepBatches

    w = torch.tensor([0.0, 1.0, 1.0, 6.0] * 50)
    layouts = [StepBatches(200, 4, 1, 2, rank, seed=3, weights=w) for rank in (0, 1)]
    assert layouts[0].steps_per_epoch == 25  # the same steps per epoch as without weights
    order = layouts[0].epoch_order(0)
    assert torch.equal(order, layouts[1].epoch_order(0)) and not torch.equal(order, layouts[0].epoch_order(1))
    kinds = torch.bincount(order % 4, minlength=4).tolist()
    assert kinds[0] == 0  # weight 0: never drawn
    assert kinds[3] > 3 * (kinds[1] + kinds[2]) / 2  # 6 times as likely as each weight-1 sample
    ranks = [sum(layouts[r].micro_batches(0), []) for r in (0, 1)]
    assert sorted(ranks[0] + ranks[1]) == sorted(order.tolist())  # the ranks split one draw between them
    # beyond torch.multinomial's 2^24 categories: the same distribution by inverse CDF
    monkeypatch.setattr(optim, "MULTINOMIAL_LIMIT", 10)
    order = StepBatches(200, 4, 1, 1, 0, seed=3, weights=w).epoch_order(0)
    kinds = torch.bincount(order % 4, minlength=4).tolist()
    assert len(order) == 200 and kinds[0] == 0 and kinds[3] > 3 * (kinds[1] + kinds[2]) / 2
    for bad in (torch.ones(199), torch.zeros(200), torch.full((200,), -1.0), torch.full((200,), math.nan)):
        with pytest.raises(ValueError, match="weights"):
            StepBatches(200, 4, 1, 1, 0, seed=0, weights=bad)
    with pytest.raises(ValueError, match="contact_weight must be a positive"):
        TrainConfig(contact_weight=0.0)


def test_contact_oversampling_is_recorded_in_the_run(dataset, tmp_path):
    def train(out: Path, *sets: str, check: bool = True) -> subprocess.CompletedProcess:
        args = ["--set", "contact_weight=4", *(a for kv in sets for a in ("--set", kv))]
        return deco(
            "train",
            "--preset",
            "debug",
            "--data",
            str(dataset),
            "--out",
            str(out),
            "--steps",
            "2",
            *args,
            *FAST,
            check=check,
        )

    run = tmp_path / "run"
    r = train(run)
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["train"]["contact_weight"] == 4.0 and 0 < cfg["contact_frames"] <= 42
    assert "contact oversampling:" in r.stdout
    r = train(tmp_path / "none", "contact_change=1e12", check=False)
    assert r.returncode != 0 and "no contact to oversample" in r.stderr
    # the weights reach the batch layout, aligned with the samples, through the plug-in stage's token cache
    # (every frame of these random taxels is an event but each episode's first)
    from deco.train.trainer import RunSpec, Trainer

    preset = get_preset("debug-p")
    cfg = dataclasses.replace(
        preset.train,
        augment=False,
        num_workers=0,
        contact_weight=3.0,
        contact_change=0.0,
        contact_margin=0,
        token_cache_dir=str(tmp_path / "tokens"),
    )
    spec = RunSpec(
        preset="debug-p",
        model=preset.model,
        train=cfg,
        data=str(dataset),
        out=tmp_path / "plugin",
        steps=1,
        init_from=str(latest_checkpoint(run)),
    )
    trainer = Trainer(spec)
    trainer.setup()
    events = trainer.train_set.base.contact_events(cfg.contact_change, cfg.contact_margin)
    assert type(trainer.train_set).__name__ == "TokenDataset"
    expected = torch.where(torch.from_numpy(events), 3.0, 1.0).double()
    assert torch.equal(trainer.batches.weights, expected) and 0 < events.sum() < len(events)


def test_fused_adamw_makes_the_per_tensor_update():
    from deco.train.optim import make_optimizer

    torch.manual_seed(0)
    a = [torch.nn.Parameter(torch.randn(5, 3)), torch.nn.Parameter(torch.randn(7))]
    b = [torch.nn.Parameter(p.detach().clone()) for p in a]
    cfg = TrainConfig(lr=1e-2, lr_min=1e-6, weight_decay=0.1)
    fused = make_optimizer(a, cfg)
    plain = torch.optim.AdamW(b, lr=cfg.lr, betas=cfg.betas, weight_decay=cfg.weight_decay)
    assert fused.param_groups[0]["fused"]
    for _ in range(5):
        grads = [torch.randn_like(p) for p in a]
        for p, q, g in zip(a, b, grads):
            p.grad, q.grad = g.clone(), g.clone()
        fused.step()
        plain.step()
    for p, q in zip(a, b):
        torch.testing.assert_close(p, q, atol=1e-6, rtol=1e-6)


def test_bf16_autocast_trains_on_the_cpu_when_asked(dataset, tmp_path):
    from deco.train.trainer import autocast

    with autocast(torch.device("cpu"), "bf16"):
        assert torch.get_autocast_dtype("cpu") == torch.bfloat16 and torch.is_autocast_enabled("cpu")
    with autocast(torch.device("cpu"), "auto"):
        assert not torch.is_autocast_enabled("cpu")  # "auto" is bf16 on CUDA only
    run = tmp_path / "run"
    deco("train", "--preset", "debug", "--data", str(dataset), "--out", str(run), "--steps", "3",
         "--set", "precision=bf16", *FAST)  # fmt: skip
    assert json.loads((run / "config.json").read_text())["train"]["precision"] == "bf16"
    losses = [json.loads(line)["train/loss"] for line in (run / "metrics.jsonl").read_text().splitlines()
              if "train/loss" in line]  # fmt: skip
    assert losses and all(math.isfinite(x) for x in losses)
    with pytest.raises(ValueError, match="precision"):
        TrainConfig(precision="fp16")


def test_compiled_training_matches_eager_training(dataset, vision_base, tmp_path):
    # torch.compile's capture of the forward and backward (Dynamo, AOTAutograd) with the aot_eager backend:
    # Inductor's code generation for them takes minutes on two cores (benchmarks/train_throughput.py
    # --compile times it; test_onnx_backend compiles the sampler with Inductor). The plug-in stage on cached
    # trunk tokens keeps the graph to the transformer and its adapter.
    common = ["--preset", "debug-p", "--data", str(dataset), "--steps", "3", "--init-from", str(vision_base),
              "--lr", "1e-3", "--set", "val_fraction=0", "--set", f"token_cache_dir={tmp_path / 'tokens'}", *FAST]  # fmt: skip
    deco("train", "--out", str(tmp_path / "eager"), *common)
    deco("train", "--out", str(tmp_path / "compiled"), *common, "--set", "compile=aot_eager")
    assert json.loads((tmp_path / "compiled" / "config.json").read_text())["train"]["compile"] == "aot_eager"

    def losses(run: Path) -> list[float]:
        lines = (run / "metrics.jsonl").read_text().splitlines()
        return [json.loads(line)["train/loss"] for line in lines if "train/loss" in line]

    eager, compiled = losses(tmp_path / "eager"), losses(tmp_path / "compiled")
    # the same loss at every step: steps 2 and 3 run on the weights each run's own updates made
    assert len(eager) == len(compiled) == 3
    assert all(abs(x - y) <= 1e-4 * abs(x) for x, y in zip(eager, compiled))
    assert set(weights(tmp_path / "eager")) == set(weights(tmp_path / "compiled"))  # names unchanged
    assert TrainConfig(compile=True).compile == "inductor" and TrainConfig(compile=False).compile == ""
    r = deco("train", "--out", str(tmp_path / "bad"), *common, "--set", "compile=inductr", check=False)
    assert r.returncode != 0 and "not a torch.compile backend" in r.stderr


def test_state_noise_reaches_the_network_and_a_run(dataset, tmp_path):
    """TrainConfig.state_noise: the noise is added to the normalised state the network sees (zero noise is
    no noise); a debug run trains with it and records it; a baseline refuses it; a negative one is refused."""
    from deco.data import ChunkDataset, open_dataset
    from deco.data.stats import compute_stats
    from deco.policy import DecoPolicy

    src = open_dataset(dataset)
    preset = get_preset("debug")
    ds = ChunkDataset(src, [0], preset.model.chunk_size, image_size=preset.model.image_size)
    batch = torch.utils.data.default_collate([ds[i] for i in (0, 5)])
    torch.manual_seed(0)
    # woken from adaLN-zero's start, where the condition (the state among it) changes nothing
    policy = DecoPolicy(wake(DECO(preset.model), 0), compute_stats(src)).eval()
    g = torch.Generator().manual_seed(0)
    noise, t = torch.randn(2, 8, 28, generator=g), torch.rand(2, generator=g)
    with torch.no_grad():
        plain, _ = policy.compute_loss(batch, noise=noise, t=t)
        zero, _ = policy.compute_loss(batch, noise=noise, t=t, state_noise=torch.zeros(2, 28))
        noisy, _ = policy.compute_loss(batch, noise=noise, t=t, state_noise=torch.randn(2, 28, generator=g))
    assert torch.equal(plain, zero) and not torch.allclose(plain, noisy)
    with pytest.raises(ValueError, match="state_noise must be a non-negative"):
        TrainConfig(state_noise=-0.1)
    run = tmp_path / "run"
    deco(
        "train",
        "--preset",
        "debug",
        "--data",
        str(dataset),
        "--out",
        str(run),
        "--steps",
        "2",
        "--set",
        "state_noise=0.3",
        *FAST,
    )
    assert json.loads((run / "config.json").read_text())["train"]["state_noise"] == 0.3
    r = deco(
        "train",
        "--preset",
        "debug-dp",
        "--data",
        str(dataset),
        "--out",
        str(tmp_path / "dp"),
        "--steps",
        "1",
        "--set",
        "state_noise=0.3",
        *FAST,
        check=False,
    )
    assert r.returncode != 0 and "state_noise is for DECO's policies" in r.stderr
