"""Typed configs and the named presets.

Every field has a one-line comment; `__post_init__` checks values loudly. Presets are Python: the
paper's DECO-50 family (`deco`, `deco-cs`, `deco-ds`, `deco-p`, `deco-ds-permuted`, `deco-r18`,
`deco-p-r18`), shapes of the reference's simulation configs (`univtac`, `univtac-p`, `libero`,
`robotwin`), a CPU-sized `sim-small` family, and a tiny `debug` family for tests; and the baselines'
(`dp`, `dp-t`, `act` and their `sim-small-*`, `debug-*` sizes), whose configs are in deco.baselines.config.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
from dataclasses import dataclass, field
from typing import Any, Literal

from deco.baselines.config import CONFIG_CLASSES, ACTConfig, BaselineConfig, DPConfig
from deco.constants import ACTION_FRAMES, TACTILE_SCALES, ActionFrame, TactileScale

Backbone = Literal["resnet18", "resnet34"]
TactileKind = Literal["none", "taxels", "images", "coupled"]
Pathway = Literal["decoupled", "permuted"]
Stage = Literal["vision", "plugin", "scratch"]


@dataclass(frozen=True)
class ModelConfig:
    """The DECO network. Defaults are the paper's DECO-50 vision model (83,052,892 parameters)."""

    action_dim: int = 28  # A: action DoF (joint position targets)
    state_dim: int = 28  # S: proprioception DoF; 0 = no state conditioning
    chunk_size: int = 32  # T: actions per chunk
    num_views: int = 2  # V: camera views, sharing one trunk
    image_size: tuple[int, int] = (256, 256)  # (H, W) fed to the trunk
    rope_axes_dim: tuple[int, int] | None = None  # RoPE reference grid; None = image_size
    backbone: Backbone = "resnet34"  # torchvision trunk for images
    pretrained: str | None = None  # None (random init), "torchvision" (ImageNet, downloads), or a file
    dim: int = 512  # D: hidden size
    heads: int = 8  # H: attention heads
    depth: int = 6  # joint blocks
    mlp_ratio: int = 4  # MLP hidden = mlp_ratio * D
    num_tasks: int = 10  # task-index embedding rows; 0 = no task conditioning
    tactile: TactileKind = "none"  # none | taxels (pads, cross-attn) | images (GelSight) | coupled (AdaLN)
    tactile_layout: str = "inspire"  # pad layout name in deco.constants.PAD_LAYOUTS
    tactile_sensors: int = 2  # taxel arrays / tactile cameras (one per hand)
    tactile_hidden: int = 512  # hidden width of the all-taxel MLP
    tactile_scale: TactileScale = "max"  # taxels into [0, 1]: max | log | zero (deco.constants)
    tactile_region_embedding: bool = False  # learned embedding per tactile token (off in the paper)
    # The taxel features (in [0, 1]) are multiplied by this before their sinusoidal embedding. 1 in the paper:
    # its frequencies run from 1 down to 1e-4, so over [0, 1] every channel but a few barely turns and tokens
    # of different forces are nearly alike; 1000 turns them as DiT's time embedding turns for its steps.
    tactile_value_scale: float = 1.0
    tactile_image_size: tuple[int, int] = (180, 240)  # (h, w) of tactile images
    tactile_backbone: Backbone = "resnet18"  # trunk for tactile images
    adapter_rank: int = 0  # rank of the plug-in adapters; 0 = none
    adapter_placement: Literal["reference", "parallel"] = "reference"  # where the MLP adapter reads
    prompt_dim: int = 0  # width of precomputed language embeddings (768 for T5-base); 0 = none
    pathway: Pathway = "decoupled"  # decoupled (paper) | permuted (state by cross-attn, tactile by AdaLN)
    action_frame: ActionFrame = "absolute"  # absolute targets (paper) | state: targets minus the state

    def __post_init__(self) -> None:
        if self.dim % self.heads:
            raise ValueError(f"dim {self.dim} is not divisible by heads {self.heads}")
        if (self.dim // self.heads) % 4:
            raise ValueError(f"head dim {self.dim // self.heads} must be divisible by 4 for 2-D RoPE")
        for name in ("action_dim", "chunk_size", "num_views", "depth", "dim", "heads"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.state_dim < 0 or self.num_tasks < 0 or self.adapter_rank < 0:
            raise ValueError("state_dim, num_tasks and adapter_rank must be >= 0")
        if self.adapter_rank and self.tactile not in ("taxels", "images"):
            raise ValueError(f"adapters need a cross-attention tactile encoder, got tactile={self.tactile!r}")
        if self.pathway == "permuted" and (self.tactile != "taxels" or self.state_dim == 0):
            raise ValueError("the permuted pathway needs tactile='taxels' and a state (state_dim > 0)")
        if self.tactile == "coupled" and self.state_dim == 0:
            raise ValueError("tactile='coupled' concatenates taxels to the state: state_dim must be > 0")
        if self.tactile in ("taxels", "coupled"):
            from deco.constants import PAD_LAYOUTS

            if self.tactile_layout not in PAD_LAYOUTS:
                raise ValueError(
                    f"unknown tactile layout {self.tactile_layout!r}; known: {sorted(PAD_LAYOUTS)}"
                )
        if len(self.image_size) != 2 or min(self.image_size) < 32:
            raise ValueError(f"image_size must be (H, W) with both >= 32, got {self.image_size}")
        if not self.tactile_value_scale > 0:
            raise ValueError(f"tactile_value_scale must be > 0, got {self.tactile_value_scale}")
        if self.tactile_scale not in TACTILE_SCALES:
            raise ValueError(f"unknown tactile_scale {self.tactile_scale!r}; choose one of {TACTILE_SCALES}")
        if self.action_frame not in ACTION_FRAMES:
            raise ValueError(f"unknown action_frame {self.action_frame!r}; choose one of {ACTION_FRAMES}")
        if self.action_frame == "state" and self.state_dim != self.action_dim:
            raise ValueError(
                f"action_frame='state' predicts targets minus the state: state_dim ({self.state_dim}) must "
                f"equal action_dim ({self.action_dim})"
            )

    @property
    def head_dim(self) -> int:
        return self.dim // self.heads

    @property
    def rope_grid(self) -> tuple[int, int]:
        return tuple(self.rope_axes_dim or self.image_size)  # type: ignore[return-value]

    @property
    def feature_hw(self) -> tuple[int, int]:
        """Trunk output size: ceil-halving five times (stride 32)."""
        return stride32_size(self.image_size)

    @property
    def num_image_tokens(self) -> int:
        h, w = self.feature_hw
        return self.num_views * h * w

    @property
    def uses_tactile(self) -> bool:
        return self.tactile != "none"

    @property
    def policy(self) -> str:
        """The policy class a checkpoint of this config loads as (baselines: deco.baselines.config)."""
        return "deco"

    @property
    def obs_horizon(self) -> int:
        """Frames of observation the network sees: DECO sees the current one."""
        return 1


def stride32_size(hw: tuple[int, int]) -> tuple[int, int]:
    def down(n: int) -> int:
        for _ in range(5):
            n = (n + 1) // 2
        return n

    return down(hw[0]), down(hw[1])


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation and bookkeeping for `deco train`."""

    stage: Stage = "vision"  # vision | plugin (frozen base + adapter) | scratch (everything trains)
    batch_size: int = 8  # per-process batch
    grad_accum: int = 1  # micro-batches per optimiser step
    lr: float = 1e-4  # peak learning rate, for the global batch of the recipe
    lr_min: float = 1e-6  # cosine floor (5e-6 in the DECO-50 recipe)
    warmup_steps: int = 300  # linear warm-up from 0
    betas: tuple[float, float] = (0.95, 0.999)  # AdamW betas
    weight_decay: float = 1e-6  # AdamW weight decay
    grad_clip: float = 0.0  # max grad norm; 0 = off (the reference does not clip)
    ema_decay: float = 0.999  # EMA of the weights for validation and export; 0 = off
    time_sampling: Literal["logit_normal", "uniform"] = "logit_normal"  # flow time distribution
    num_steps: int = 5  # Euler steps at inference and validation
    schedule: Literal["shifted", "uniform"] = "shifted"  # reference FLUX-shifted or uniform
    val_fraction: float = 0.1  # held-out episodes
    val_every: int = 500  # steps between validations (and best-checkpoint checks)
    save_every: int = 1000  # steps between checkpoints
    keep_last: int = 3  # checkpoints kept
    log_every: int = 10  # steps between logged scalars
    num_workers: int = 2  # DataLoader workers per process
    augment: bool = True  # colour jitter + blur on images
    resize: Literal["letterbox", "resize"] = "letterbox"  # image fitting
    token_cache: bool = True  # plug-in stage without augmentation: frozen-trunk image tokens computed once
    token_cache_dir: str = ""  # where those tokens are kept; "" = $XDG_CACHE_HOME/deco/image_tokens
    # Oversampling of contact events (ChunkDataset.contact_events): a frame where the pads' summed reading
    # (raw units, every taxel) changes by more than contact_change from the frame before, or one within
    # contact_margin frames of it, is drawn contact_weight times as often as the others (epochs become
    # draws with replacement); 1 = every frame once per epoch. What touch decides happens in a few frames
    # of an episode (a seat felt, a latch engaged, a part let go). DECO-Sim: the palm meeting the plug's cap
    # changes the sum by about 1500, the seat's spring by about 1300 a frame, sliding by under 40.
    contact_weight: float = 1.0
    # Gaussian noise of this std (in units of each joint's spread in the training data: the normalised
    # state's) added to every training sample's observed state before the network sees it; 0 = off. DECO's
    # policies only (a baseline refuses it). A policy that reads its next actions off a few hundredths of
    # a radian of its own joints (the logbook's section 30) plans from where the images and touch say.
    state_noise: float = 0.0
    contact_change: float = 300.0
    contact_margin: int = 2
    seed: int = 0  # global seed; rank r uses seed + r for its data order and noise
    # bf16 autocast of the forward pass (weights, optimiser and the flow's noise stay fp32): "auto" on CUDA
    # only; "bf16" on any device (on a CPU it pays only with AMX); "fp32" never
    precision: Literal["auto", "fp32", "bf16"] = "auto"
    # torch.compile backend for the network's forward and backward, compiled in place (the weights' names
    # unchanged): "inductor" (`--set compile=true`) pays on CUDA, and its first steps pay the compilation,
    # minutes on a small CPU; another torch.compile backend by name ("aot_eager" to debug); "" = eager
    compile: str = ""
    wandb: bool = False  # log to Weights & Biases too (never needed offline)

    def __post_init__(self) -> None:
        if self.batch_size < 1 or self.grad_accum < 1:
            raise ValueError(
                f"batch_size and grad_accum must be >= 1, got {self.batch_size}, {self.grad_accum}"
            )
        if not 0 < self.lr_min <= self.lr:
            raise ValueError(f"need 0 < lr_min <= lr, got lr={self.lr}, lr_min={self.lr_min}")
        if not 0 <= self.ema_decay < 1:
            raise ValueError(f"ema_decay must be in [0, 1), got {self.ema_decay}")
        if not 0 <= self.val_fraction < 1:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if not (math.isfinite(self.state_noise) and self.state_noise >= 0):
            raise ValueError(f"state_noise must be a non-negative number, got {self.state_noise}")
        if not (math.isfinite(self.contact_weight) and self.contact_weight > 0):
            raise ValueError(f"contact_weight must be a positive number, got {self.contact_weight}")
        if self.contact_margin < 0 or self.contact_change < 0:
            raise ValueError(
                f"contact_margin and contact_change must be >= 0, got {self.contact_margin}, {self.contact_change}"
            )
        if self.precision not in ("auto", "fp32", "bf16"):
            raise ValueError(f"precision must be auto, fp32 or bf16, got {self.precision!r}")
        if isinstance(self.compile, bool):  # --set compile=true / false
            object.__setattr__(self, "compile", "inductor" if self.compile else "")
        if not isinstance(self.compile, str):
            raise ValueError(
                f"compile must be a torch.compile backend name, true or false, got {self.compile!r}"
            )


@dataclass(frozen=True)
class Preset:
    name: str
    model: ModelConfig
    train: TrainConfig = field(default_factory=TrainConfig)
    description: str = ""  # one line for `deco info --list`: what it is and what it is for
    base: str | None = None  # the vision preset a plug-in preset adapts


def _d50(**kw: Any) -> ModelConfig:
    return ModelConfig(**kw)


_TAXELS = dict(tactile="taxels")
_PLUGIN = dict(tactile="taxels", adapter_rank=32)
_D50_TRAIN = TrainConfig(lr_min=5e-6)
_PLUGIN_TRAIN = TrainConfig(stage="plugin", lr_min=5e-6)
_SCRATCH_TRAIN = TrainConfig(stage="scratch", lr_min=5e-6)

# CPU-sized: a ResNet-18 trunk on 72x96 views (DECO-Sim's 240x320 cameras scaled, same aspect),
# 4 blocks of width 256; 3x3 image tokens per view. 72x96 trains 1.45x faster than 96x128 here
# (0.61 against 0.88 s per step of 16 on 2 cores), so the benchmark's budget buys 3x the steps.
_SMALL = dict(image_size=(72, 96), backbone="resnet18", dim=256, heads=4, depth=4, num_tasks=4)
# DECO-Sim's pads saturate (4095) in power grasps, while a plug seating on its spring reads 40-240
# counts: x / max would leave that signal in the bottom 1-6% of the input. The log keeps it in 45-66%.
_SIM_TOUCH = dict(tactile_scale="log")
# Joint targets minus the state at the chunk's start: a chunk's actions spread 1.1-3.1x less than the targets
# themselves on DECO-Sim's arms, and the network need not copy the state into them.
_RELATIVE = dict(action_frame="state")
# The relative family's taxel MLP is half sim-small-p's width (256, not 512): its first layer (2124 taxels in)
# is most of the adapter, and at 512 the adapter is 10.7% of the plug-in model, over the paper's 10%.
_REL_TAXELS = dict(tactile_hidden=256)  # the adapter and its blind control alike
_REL_TOUCH = dict(**_SIM_TOUCH, **_REL_TAXELS)
_SMALL_TRAIN = dict(
    lr=3e-4, lr_min=1e-5, warmup_steps=100, batch_size=16, val_every=250, save_every=500, resize="resize"
)
# Tiny, for tests.
_DEBUG = dict(image_size=(64, 64), backbone="resnet18", dim=64, heads=2, depth=2, chunk_size=8, num_tasks=2)
_DEBUG_TRAIN = dict(batch_size=2, warmup_steps=2, val_every=50, save_every=50, num_workers=0, log_every=1)

PRESETS: dict[str, Preset] = {
    p.name: p
    for p in [
        Preset(
            "deco", _d50(), _D50_TRAIN, "vision DECO, ResNet-34, DECO-50 shapes (28-D, 2 views, 10 tasks)"
        ),
        Preset("deco-cs", _d50(tactile="coupled"), _SCRATCH_TRAIN, "DECO.cs: raw taxels joined to the state"),
        Preset("deco-ds", _d50(**_TAXELS), _SCRATCH_TRAIN, "DECO.ds: tactile cross-attention from scratch"),
        Preset(
            "deco-p",
            _d50(**_PLUGIN),
            _PLUGIN_TRAIN,
            "DECO.p: frozen deco + plug-in tactile adapter (rank 32)",
            base="deco",
        ),
        Preset(
            "deco-p-blind",
            _d50(**_PLUGIN, tactile_scale="zero"),
            _PLUGIN_TRAIN,
            "control of deco-p: the same adapter, trained and run with every taxel read as zero",
            base="deco",
        ),
        Preset(
            "deco-ds-permuted",
            _d50(tactile="taxels", pathway="permuted"),
            _SCRATCH_TRAIN,
            "pathways swapped: state by cross-attention, tactile by AdaLN",
        ),
        Preset("deco-r18", _d50(backbone="resnet18"), _D50_TRAIN, "DECO-50 vision DECO with ResNet-18"),
        Preset(
            "deco-p-r18",
            _d50(backbone="resnet18", **_PLUGIN),
            _PLUGIN_TRAIN,
            "DECO.p on deco-r18: frozen ResNet-18 vision DECO + tactile adapter",
            base="deco-r18",
        ),
        Preset(
            "univtac",
            ModelConfig(action_dim=9, state_dim=9, chunk_size=16, image_size=(180, 320), num_tasks=8),
            description="UniVTAC shapes (reference deco_univtac_80m)",
        ),
        Preset(
            "univtac-p",
            ModelConfig(
                action_dim=9,
                state_dim=9,
                chunk_size=16,
                image_size=(180, 320),
                num_tasks=8,
                tactile="images",
                adapter_rank=32,
            ),
            TrainConfig(stage="plugin"),
            "UniVTAC DECO.p shapes: GelSight images through ResNet-18",
            base="univtac",
        ),
        Preset(
            "libero",
            ModelConfig(action_dim=7, state_dim=8, chunk_size=16, num_tasks=40),
            description="LIBERO shapes (reference README config)",
        ),
        Preset(
            "robotwin",
            ModelConfig(
                action_dim=14,
                state_dim=0,
                chunk_size=32,
                num_views=3,
                image_size=(192, 256),
                num_tasks=0,
                prompt_dim=768,
            ),
            description="RoboTwin 2.0 shapes: 3 views, T5 prompt cross-attention, no state",
        ),
        Preset(
            "sim-small",
            ModelConfig(**_SMALL),
            TrainConfig(**_SMALL_TRAIN),
            "CPU-sized vision DECO for DECO-Sim (ResNet-18, 72x96)",
        ),
        Preset(
            "sim-small-p",
            ModelConfig(**_SMALL, **_PLUGIN, **_SIM_TOUCH),
            TrainConfig(stage="plugin", **_SMALL_TRAIN),
            "CPU-sized DECO.p: frozen sim-small + tactile adapter",
            base="sim-small",
        ),
        Preset(
            "sim-small-p-blind",
            ModelConfig(**_SMALL, **_PLUGIN, tactile_scale="zero"),
            TrainConfig(stage="plugin", **_SMALL_TRAIN),
            "control of sim-small-p: the same adapter, trained and run with every taxel read as zero",
            base="sim-small",
        ),
        Preset(
            "sim-small-ds",
            ModelConfig(**_SMALL, **_TAXELS, **_SIM_TOUCH),
            TrainConfig(stage="scratch", **_SMALL_TRAIN),
            "CPU-sized DECO.ds: taxel encoder + tactile cross-attention, trained from scratch",
        ),
        Preset(
            "sim-small-cs",
            ModelConfig(**_SMALL, tactile="coupled", **_SIM_TOUCH),
            TrainConfig(stage="scratch", **_SMALL_TRAIN),
            "CPU-sized DECO.cs: raw taxels joined to the state (AdaLN), trained from scratch",
        ),
        # The same family predicting actions relative to the observed state (action_frame="state").
        Preset(
            "sim-small-rel",
            ModelConfig(**_SMALL, **_RELATIVE),
            TrainConfig(**_SMALL_TRAIN),
            "sim-small predicting joint targets minus the observed state",
        ),
        Preset(
            "sim-small-rel-p",
            ModelConfig(**_SMALL, **_PLUGIN, **_REL_TOUCH, **_RELATIVE),
            TrainConfig(stage="plugin", **_SMALL_TRAIN),
            "sim-small-p on sim-small-rel",
            base="sim-small-rel",
        ),
        Preset(
            "sim-small-rel-p-blind",
            ModelConfig(**_SMALL, **_PLUGIN, tactile_scale="zero", **_REL_TAXELS, **_RELATIVE),
            TrainConfig(stage="plugin", **_SMALL_TRAIN),
            "sim-small-p-blind on sim-small-rel",
            base="sim-small-rel",
        ),
        Preset(
            "sim-small-rel-ds",
            ModelConfig(**_SMALL, **_TAXELS, **_REL_TOUCH, **_RELATIVE),
            TrainConfig(stage="scratch", **_SMALL_TRAIN),
            "sim-small-ds predicting joint targets minus the observed state",
        ),
        Preset(
            "sim-small-rel-cs",
            ModelConfig(**_SMALL, tactile="coupled", **_SIM_TOUCH, **_RELATIVE),
            TrainConfig(stage="scratch", **_SMALL_TRAIN),
            "sim-small-cs predicting joint targets minus the observed state",
        ),
        Preset(
            "debug",
            ModelConfig(**_DEBUG),
            TrainConfig(**_DEBUG_TRAIN),
            "tiny vision DECO (64x64, width 64), for tests",
        ),
        Preset(
            "debug-p",
            ModelConfig(**_DEBUG, **_PLUGIN),
            TrainConfig(stage="plugin", **_DEBUG_TRAIN),
            "tiny DECO.p on debug, for tests",
            base="debug",
        ),
        Preset(
            "debug-p-blind",
            ModelConfig(**_DEBUG, **_PLUGIN, tactile_scale="zero"),
            TrainConfig(stage="plugin", **_DEBUG_TRAIN),
            "tiny touch-blind control of debug-p, for tests",
            base="debug",
        ),
        Preset(
            "debug-rel",
            ModelConfig(**_DEBUG, **_RELATIVE),
            TrainConfig(**_DEBUG_TRAIN),
            "tiny vision DECO predicting joint targets minus the state, for tests",
        ),
        Preset(
            "debug-rel-p",
            ModelConfig(**_DEBUG, **_PLUGIN, **_RELATIVE),
            TrainConfig(stage="plugin", **_DEBUG_TRAIN),
            "tiny DECO.p on debug-rel, for tests",
            base="debug-rel",
        ),
        Preset(
            "debug-cs",
            ModelConfig(**_DEBUG, tactile="coupled"),
            TrainConfig(stage="scratch", **_DEBUG_TRAIN),
            "tiny DECO.cs (taxels joined to the state), for tests",
        ),
        Preset(
            "debug-ds",
            ModelConfig(**_DEBUG, **_TAXELS),
            TrainConfig(stage="scratch", **_DEBUG_TRAIN),
            "tiny DECO.ds (tactile cross-attention from scratch), for tests",
        ),
        Preset(
            "debug-permuted",
            ModelConfig(**_DEBUG, tactile="taxels", pathway="permuted"),
            TrainConfig(stage="scratch", **_DEBUG_TRAIN),
            "tiny permuted-pathway ablation, for tests",
        ),
    ]
}


def _baseline_presets() -> list[Preset]:
    """`dp`, `dp-t`, `act` (paper scale), `sim-small-*` (CPU-sized, DECO-Sim's image size, views and chunk
    as `sim-small`), `debug-*` (tiny, for tests)."""
    dp_train = dict(time_sampling="uniform", num_steps=10)  # uniform DDPM steps; 10 DDIM steps (paper)
    shapes = lambda src: {k: src[k] for k in ("image_size", "chunk_size", "num_tasks") if k in src}  # noqa: E731
    small = shapes(_SMALL)
    debug = dict(shapes(_DEBUG), image_size=(32, 32))  # 1x1 trunk features: the tests stay fast
    small_dp = dict(small, down_dims=(96, 192, 384), step_embed_dim=64)  # about sim-small's size
    debug_dp = dict(debug, down_dims=(32, 64), step_embed_dim=16, keypoints=8, tactile_hidden=32)
    small_act = dict(small, trunk_norm="batch", dim=256, heads=4, ffn_dim=1024, encoder_layers=2)
    debug_act = dict(
        debug, trunk_norm="batch", dim=32, heads=2, ffn_dim=64, encoder_layers=1, vae_encoder_layers=1
    )
    small_act.update(vae_encoder_layers=2, latent_dim=16)
    taxels = dict(tactile="taxels")
    p_train, s_train, d_train = TrainConfig(lr_min=1e-6), _SMALL_TRAIN, _DEBUG_TRAIN
    dp_scratch = dict(stage="scratch", **dp_train)
    return [
        Preset(
            "dp",
            DPConfig(),
            TrainConfig(lr_min=1e-6, **dp_train),
            "Diffusion Policy (ResNet-18, U-Net 256/512/1024)",
        ),
        Preset(
            "dp-t",
            DPConfig(**taxels),
            TrainConfig(lr_min=1e-6, **dp_scratch),
            "DP.t: DP with DECO's taxel encoder",
        ),
        Preset(
            "act",
            ACTConfig(),
            p_train,
            "ACT (ResNet-18, CVAE, 1 decoder layer); --set pretrained=torchvision",
        ),
        Preset("sim-small-dp", DPConfig(**small_dp), TrainConfig(**s_train, **dp_train), "CPU-sized DP"),
        Preset(
            "sim-small-dp-t",
            DPConfig(**small_dp, **taxels, **_SIM_TOUCH),
            TrainConfig(**s_train, **dp_scratch),
            "CPU-sized DP.t",
        ),
        Preset("sim-small-act", ACTConfig(**small_act), TrainConfig(**s_train), "CPU-sized ACT"),
        Preset("debug-dp", DPConfig(**debug_dp), TrainConfig(**d_train, **dp_train), "tiny DP, for tests"),
        Preset(
            "debug-dp-t",
            DPConfig(**debug_dp, **taxels),
            TrainConfig(**d_train, **dp_scratch),
            "tiny DP.t, for tests",
        ),
        Preset("debug-act", ACTConfig(**debug_act), TrainConfig(**d_train), "tiny ACT, for tests"),
    ]


PRESETS.update((p.name, p) for p in _baseline_presets())  # DP, DP.t, ACT


def get_preset(name: str) -> Preset:
    try:
        return PRESETS[name]
    except KeyError:
        close = difflib.get_close_matches(name, PRESETS, n=3)
        hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
        raise KeyError(f"unknown preset {name!r}{hint} Known presets: {', '.join(PRESETS)}") from None


# ---- (de)serialisation: plain JSON, no code ---------------------------------------------------------
def to_dict(cfg: Any) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


def _from_dict(cls: type, data: dict[str, Any]) -> Any:
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ValueError(f"unknown {cls.__name__} fields {unknown}; known: {sorted(names)}")
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return cls(**kw)


def model_config_from_dict(data: dict[str, Any]) -> ModelConfig | BaselineConfig:
    """A model config from its `to_dict` form (config.json's "model"): DECO's, or a baseline's by its
    `policy` field."""
    kind = data.get("policy", "deco")
    if kind == "deco":
        return _from_dict(ModelConfig, data)
    if kind not in CONFIG_CLASSES:
        raise ValueError(
            f"unknown policy {kind!r} in a model config; known: deco, {', '.join(CONFIG_CLASSES)}"
        )
    return _from_dict(CONFIG_CLASSES[kind], data)


def train_config_from_dict(data: dict[str, Any]) -> TrainConfig:
    return _from_dict(TrainConfig, data)


def override(cfg: Any, assignments: list[str]) -> Any:
    """Apply `field=value` overrides (values parsed as JSON, else taken as strings)."""
    names = {f.name for f in dataclasses.fields(cfg)}
    changes: dict[str, Any] = {}
    for item in assignments:
        key, sep, raw = item.partition("=")
        if not sep:
            raise ValueError(f"override {item!r} is not of the form field=value")
        if key not in names:
            close = difflib.get_close_matches(key, names, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"unknown {type(cfg).__name__} field {key!r}{hint}")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        changes[key] = tuple(value) if isinstance(value, list) else value
    return dataclasses.replace(cfg, **changes)
