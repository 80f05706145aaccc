"""Configs of the paper's baselines: Diffusion Policy (DP), DP.t and ACT (their presets are in deco.config).

Each config carries the fields the shared data pipeline, runtime and server read from a DECO
`ModelConfig` (action/state dims, chunk size, views, image size, tasks, tactile), plus its own network
fields, and a `policy` field that names the policy class in `config.json` ("dp" or "act"; a DECO
`ModelConfig` reports "deco"). Nothing here imports torch, and of the package only deco.constants: deco.config reads
these classes.

Parameter counts at paper scale are pinned, with their sources, in tests/test_baselines.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from deco.constants import TACTILE_SCALES, TactileScale

Backbone = Literal["resnet18", "resnet34"]
Objective = Literal["ddpm", "flow"]
TrunkNorm = Literal["frozen", "batch", "group"]


def _check_common(cfg: DPConfig | ACTConfig) -> None:
    for name in ("action_dim", "chunk_size", "num_views", "obs_horizon"):
        if getattr(cfg, name) < 1:
            raise ValueError(f"{name} must be >= 1, got {getattr(cfg, name)}")
    if cfg.state_dim < 0 or cfg.num_tasks < 0:
        raise ValueError(f"state_dim and num_tasks must be >= 0, got {cfg.state_dim}, {cfg.num_tasks}")
    if len(cfg.image_size) != 2 or min(cfg.image_size) < 32:
        raise ValueError(f"image_size must be (H, W) with both >= 32, got {cfg.image_size}")
    if cfg.tactile not in ("none", "taxels"):
        raise ValueError(f"baselines take tactile 'none' or 'taxels', got {cfg.tactile!r}")
    if cfg.tactile == "taxels":
        from deco.constants import PAD_LAYOUTS

        if cfg.tactile_layout not in PAD_LAYOUTS:
            raise ValueError(f"unknown tactile layout {cfg.tactile_layout!r}; known: {sorted(PAD_LAYOUTS)}")


class _Common:
    """Read-only facts the shared pipeline asks every model config."""

    tactile: str
    image_size: tuple[int, int]
    adapter_rank = 0  # no plug-in adapters: the plug-in stage refuses these models
    prompt_dim = 0  # no language prompts
    tactile_image_size = (0, 0)  # taxels only
    tactile_scale = "max"  # how the normaliser scales taxels (DPConfig makes it a field)

    @property
    def uses_tactile(self) -> bool:
        return self.tactile != "none"


@dataclass(frozen=True)
class DPConfig(_Common):
    """Diffusion Policy (Chi et al., CNN-based, as LeRobot implements it; the paper's U-Net widths).

    Defaults: DECO-50 shapes, ResNet-18 with GroupNorm and a 32-keypoint spatial softmax per view
    (one trunk shared by the views), features + state of the last `obs_horizon` frames as the global
    condition of a 1-D temporal U-Net with FiLM (scale and bias), DDPM with 100 steps in training and
    DDIM at inference. `tactile="taxels"` is DP.t: DECO's taxel encoder features join the condition.
    """

    policy: Literal["dp"] = "dp"  # names the policy class in config.json
    action_dim: int = 28  # A
    state_dim: int = 28  # S; 0 = no state in the condition
    chunk_size: int = 32  # T: the predicted horizon (DECO's chunk)
    num_views: int = 2  # V
    image_size: tuple[int, int] = (256, 256)  # (H, W) fed to the trunk
    backbone: Backbone = "resnet18"  # torchvision trunk
    pretrained: str | None = None  # GroupNorm replaces BatchNorm, so only None (as the original)
    obs_horizon: int = 2  # To: frames of observation in the condition (current and previous)
    num_tasks: int = 0  # one-hot task index joined to the condition; 0 = none
    keypoints: int = 32  # spatial-softmax keypoints per view (2 coordinates each)
    separate_view_encoders: bool = False  # one trunk per view instead of one shared trunk
    down_dims: tuple[int, ...] = (256, 512, 1024)  # U-Net widths (the paper's; the original 512/1024/2048)
    kernel_size: int = 5  # 1-D convolution kernel
    n_groups: int = 8  # GroupNorm groups in the U-Net
    step_embed_dim: int = 128  # diffusion step embedding width
    objective: Objective = "ddpm"  # ddpm (epsilon prediction, DDIM sampling) | flow (DECO's rectified flow)
    num_train_timesteps: int = 100  # DDPM steps (squared-cosine betas)
    clip_sample: bool = True  # clip the predicted clean sample to [-1, 1] (actions are min-max scaled)
    tactile: Literal["none", "taxels"] = "none"  # taxels = DP.t
    tactile_layout: str = "inspire"  # pad layout name in deco.constants.PAD_LAYOUTS
    tactile_sensors: int = 2  # taxel arrays (one per hand)
    tactile_hidden: int = 512  # hidden width of the taxel encoder's all-taxel MLP
    tactile_scale: TactileScale = "max"  # as DECO's ModelConfig.tactile_scale

    def __post_init__(self) -> None:
        _check_common(self)
        if self.tactile_scale not in TACTILE_SCALES:
            raise ValueError(f"unknown tactile_scale {self.tactile_scale!r}; choose one of {TACTILE_SCALES}")
        if not self.down_dims or min(self.down_dims) < 1:
            raise ValueError(f"down_dims must be positive widths, got {self.down_dims}")
        if any(d % self.n_groups for d in self.down_dims):
            raise ValueError(
                f"every down_dim must be divisible by n_groups {self.n_groups}: {self.down_dims}"
            )
        factor = 2 ** (len(self.down_dims) - 1)
        if self.chunk_size % factor:
            raise ValueError(
                f"chunk_size {self.chunk_size} must be divisible by {factor}: the U-Net halves it "
                f"{len(self.down_dims) - 1} times (down_dims {self.down_dims})"
            )
        if self.kernel_size % 2 == 0:
            raise ValueError(f"kernel_size must be odd, got {self.kernel_size}")
        if self.step_embed_dim % 2 or self.step_embed_dim < 4:
            raise ValueError(f"step_embed_dim must be even and >= 4, got {self.step_embed_dim}")
        if self.pretrained is not None:
            raise ValueError(
                "DP replaces the trunk's BatchNorm with GroupNorm: pretrained weights cannot load"
            )
        if self.objective not in ("ddpm", "flow"):
            raise ValueError(f"unknown objective {self.objective!r}; choose 'ddpm' or 'flow'")
        if self.num_train_timesteps < 2:
            raise ValueError(f"num_train_timesteps must be >= 2, got {self.num_train_timesteps}")


@dataclass(frozen=True)
class ACTConfig(_Common):
    """ACT (Zhao et al.), as LeRobot implements it: a ResNet-18 trunk shared by the views, a DETR-style
    transformer encoder over [latent, state, (task), image tokens] and decoder with one learned query
    per chunk step, a CVAE encoder over [CLS, state, actions] in training (KL weight 10), L1 loss.
    The original has 7 decoder layers of which only the first reaches the output; LeRobot and the paper
    use 1."""

    policy: Literal["act"] = "act"  # names the policy class in config.json
    action_dim: int = 28  # A
    state_dim: int = 28  # S; 0 = no state token
    chunk_size: int = 32  # T: queries (DECO's chunk)
    num_views: int = 2  # V
    image_size: tuple[int, int] = (256, 256)  # (H, W) fed to the trunk
    backbone: Backbone = "resnet18"  # torchvision trunk
    pretrained: str | None = None  # None, "torchvision" (ImageNet, as the original) or a local file
    trunk_norm: TrunkNorm = "frozen"  # frozen BatchNorm (original) | batch (trainable) | group
    num_tasks: int = 0  # learned task token in the encoder; 0 = none
    dim: int = 512  # D
    heads: int = 8  # H
    ffn_dim: int = 3200  # feed-forward width
    encoder_layers: int = 4  # transformer encoder layers
    decoder_layers: int = 1  # transformer decoder layers (original 7, of which only the first is used)
    vae_encoder_layers: int = 4  # CVAE encoder layers
    latent_dim: int = 32  # CVAE latent size
    dropout: float = 0.1  # transformer dropout
    kl_weight: float = 10.0  # weight of the KL term
    temporal_ensemble_coeff: float | None = 0.01  # the runtime's default at inference (ACT's); None = queue
    obs_horizon: int = 1  # ACT sees the current frame only
    tactile: Literal["none"] = "none"  # ACT is vision-only in the paper
    tactile_layout: str = "inspire"  # unused (no tactile)
    tactile_sensors: int = 2  # unused (no tactile)

    def __post_init__(self) -> None:
        _check_common(self)
        if self.dim % self.heads:
            raise ValueError(f"dim {self.dim} is not divisible by heads {self.heads}")
        if self.dim % 4:
            raise ValueError(f"dim {self.dim} must be divisible by 4 for the 2-D sine embedding")
        for name in ("encoder_layers", "decoder_layers", "vae_encoder_layers", "latent_dim", "ffn_dim"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.obs_horizon != 1:
            raise ValueError(
                f"ACT conditions on the current frame only: obs_horizon must be 1, got {self.obs_horizon}"
            )
        if self.trunk_norm == "group" and self.pretrained is not None:
            raise ValueError("trunk_norm='group' replaces BatchNorm: pretrained weights cannot load")
        if self.kl_weight < 0 or not 0 <= self.dropout < 1:
            raise ValueError(
                f"need kl_weight >= 0 and dropout in [0, 1), got {self.kl_weight}, {self.dropout}"
            )
        if self.temporal_ensemble_coeff is not None and self.temporal_ensemble_coeff < 0:
            raise ValueError(
                f"temporal_ensemble_coeff must be >= 0 or None, got {self.temporal_ensemble_coeff}"
            )


BaselineConfig = DPConfig | ACTConfig
CONFIG_CLASSES: dict[str, type] = {"dp": DPConfig, "act": ACTConfig}
