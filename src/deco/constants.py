"""Batch keys and embodiment layouts, named once for the whole package.

The DECO-50 embodiment (Unitree H1-2 arms, two Inspire RH56DFTP hands, an active binocular head) is
defined here and shared by the data readers, the presets and DECO-Sim.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Literal, get_args

# ---- batch keys (LeRobot-style names) -------------------------------------------------------------
OBS_IMAGES = "observation.images"  # prefix: observation.images.<camera>, uint8 [3, H, W]
OBS_STATE = "observation.state"  # float32 [S]
OBS_TACTILE = "observation.tactile"  # prefix: observation.tactile.<sensor>, float32 [N_taxels]
TASK_INDEX = "task_index"  # int64 []
OBS_IMAGE_TOKENS = "observation.image_tokens"  # float32 [L_img, D]: a frozen trunk's cached image tokens
ACTION = "action"  # float32 [T, A]
ACTION_RELATIVE = "action.relative"  # statistics entry: actions minus the chunk's starting state
ACTION_IS_PAD = "action_is_pad"  # bool [T]: True where the chunk ran past the episode's end

CAMERAS = ("left", "right")  # binocular head cameras, in DECO-50 file order (_color_0, _color_1)
TACTILE_SENSORS = ("left", "right")  # one taxel array per hand


def image_key(camera: str) -> str:
    return f"{OBS_IMAGES}.{camera}"


def tactile_key(sensor: str) -> str:
    return f"{OBS_TACTILE}.{sensor}"


# ---- DECO-50 joint layout (28-D state and action, in the dataset's own order) ---------------------
ARM_JOINTS = (
    "shoulder_pitch",
    "shoulder_roll",
    "shoulder_yaw",
    "elbow",
    "wrist_roll",
    "wrist_pitch",
    "wrist_yaw",
)
# The Inspire hand reports its six actuators little finger first, thumb rotation last.
HAND_JOINTS = ("little", "ring", "middle", "index", "thumb_bend", "thumb_rotation")
HEAD_JOINTS = ("head_yaw", "head_pitch")

JOINT_NAMES: tuple[str, ...] = (
    *(f"left_{j}" for j in ARM_JOINTS),
    *(f"left_hand_{j}" for j in HAND_JOINTS),
    *(f"right_{j}" for j in ARM_JOINTS),
    *(f"right_hand_{j}" for j in HAND_JOINTS),
    *HEAD_JOINTS,
)
STATE_DIM = len(JOINT_NAMES)  # 28
ACTION_DIM = STATE_DIM  # actions are target joint positions in the same order

# Slices of the 28-D vector, matching data.pkl's left_*, right_*, head_* columns (13 + 13 + 2).
LEFT_SLICE = slice(0, 13)
RIGHT_SLICE = slice(13, 26)
HEAD_SLICE = slice(26, 28)
LEFT_ARM_SLICE, LEFT_HAND_SLICE = slice(0, 7), slice(7, 13)
RIGHT_ARM_SLICE, RIGHT_HAND_SLICE = slice(13, 20), slice(20, 26)

FPS = 30  # control and recording rate of DECO-50


# ---- tactile pad layouts ----------------------------------------------------------------------------
@dataclass(frozen=True)
class TactilePad:
    name: str
    rows: int
    cols: int

    @property
    def size(self) -> int:
        return self.rows * self.cols


@dataclass(frozen=True)
class PadLayout:
    """The pads of one tactile sensor, in the flat order of its taxel vector."""

    name: str
    pads: tuple[TactilePad, ...]
    max_raw: int  # largest raw reading the sensor reports

    @cached_property
    def sizes(self) -> tuple[int, ...]:
        return tuple(p.size for p in self.pads)

    @cached_property
    def offsets(self) -> tuple[int, ...]:
        out, o = [], 0
        for s in self.sizes:
            out.append(o)
            o += s
        return tuple(out)

    @property
    def num_pads(self) -> int:
        return len(self.pads)

    @property
    def num_taxels(self) -> int:
        return sum(self.sizes)

    def pad_slice(self, name: str) -> slice:
        for pad, off in zip(self.pads, self.offsets):
            if pad.name == name:
                return slice(off, off + pad.size)
        raise KeyError(f"no pad named {name!r} in layout {self.name!r}; pads: {[p.name for p in self.pads]}")


def _inspire_pads() -> tuple[TactilePad, ...]:
    pads: list[TactilePad] = []
    for finger in ("little", "ring", "middle", "index"):
        pads += [
            TactilePad(f"{finger}_tip", 3, 3),
            TactilePad(f"{finger}_top", 12, 8),
            TactilePad(f"{finger}_palm", 10, 8),
        ]
    pads += [
        TactilePad("thumb_tip", 3, 3),
        TactilePad("thumb_top", 12, 8),
        TactilePad("thumb_middle", 3, 3),
        TactilePad("thumb_palm", 12, 8),
        TactilePad("palm", 8, 14),
    ]
    return tuple(pads)


# Inspire RH56DFTP: 17 pads, 1062 taxels per hand, raw values 0-4095 (paper, pad table).
INSPIRE_HAND = PadLayout(name="inspire", pads=_inspire_pads(), max_raw=4095)

# How a policy's normaliser scales raw taxel readings into [0, 1] (deco.data.normalize.Normalizer):
# "max"  x / max, the DECO-50 recipe;
# "log"  log1p(x) / log1p(max): light contact stays far from zero when firm grasps saturate the sensor;
# "zero" every reading 0, in training and at inference: the touch-blind control of a tactile policy (the
#        same network, parameters and steps, nothing felt), to measure what touch itself buys.
TactileScale = Literal["max", "log", "zero"]
TACTILE_SCALES: tuple[str, ...] = get_args(TactileScale)
# What the network's actions are: the joint targets themselves (the paper's), or the targets minus the
# state observed at the chunk's start, added back at inference (openpi's delta actions).
ActionFrame = Literal["absolute", "state"]
ACTION_FRAMES: tuple[str, ...] = get_args(ActionFrame)
assert INSPIRE_HAND.num_taxels == 1062 and INSPIRE_HAND.num_pads == 17

PAD_LAYOUTS: dict[str, PadLayout] = {INSPIRE_HAND.name: INSPIRE_HAND}

# Per-hand maxima the DECO-50 recipe divides raw taxels by (reference D50 README).
DECO50_TACTILE_MAX = {"left": 3486.0, "right": 4050.0}
