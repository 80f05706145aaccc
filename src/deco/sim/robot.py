"""The DECO-Sim robot, written as MJCF from Python: torso, two 7-DoF arms, two Inspire-style hands, a head.

Frames: the robot faces +x, its left is +y, z is up, the table top is z = 0. The left arm is the mirror
image of the right one (y -> -y), so a joint vector for one side mirrors onto the other by flipping the
signs of the roll and yaw joints only.

Each hand has six actuated joints in the Inspire order (little, ring, middle, index, thumb_bend,
thumb_rotation). A finger is two links whose distal joint follows the proximal one through an equality
constraint, like the Inspire's linkage. The 17 tactile pads are box geoms on the contact faces; each pad's
local frame has +z along the outward normal, +y along the taxel rows' direction (towards the tip) and +x
along the columns, which is all `deco.sim.tactile` needs to map contacts onto taxels.

All geometry is boxes and capsules, there is no self-collision inside the robot (contype/conaffinity), and
the links carry gravity compensation so that position actuators track their targets.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from deco.constants import ARM_JOINTS, FPS, HAND_JOINTS, INSPIRE_HAND, JOINT_NAMES

SIDES = ("left", "right")
PHYSICS_STEPS_PER_CONTROL = 15  # physics substeps per 30 Hz control step
TIMESTEP = 1.0 / (FPS * PHYSICS_STEPS_PER_CONTROL)

# Collision classes: robot geoms touch the world but not each other; world geoms touch everything.
ROBOT_COLLISION = 'contype="1" conaffinity="2"'
WORLD_COLLISION = 'contype="2" conaffinity="3"'

# Arm geometry (metres).
SHOULDER_POS = (-0.12, 0.20, 0.38)  # left shoulder; the right one mirrors y
UPPER_ARM = 0.30
FOREARM = 0.28
PALM_LENGTH = 0.09  # wrist to finger bases
PALM_WIDTH = 0.08
PALM_THICK = 0.024
HEAD_POS = (-0.10, 0.0, 0.58)
CAMERA_BASELINE = 0.06
CAMERA_FOVY = 62.0

# Finger geometry: (lateral offset from the palm centre line towards the thumb side, proximal, distal).
FINGERS = {
    "index": (0.03, 0.045, 0.035),
    "middle": (0.01, 0.048, 0.037),
    "ring": (-0.01, 0.045, 0.035),
    "little": (-0.03, 0.038, 0.030),
}
FINGER_HALF_WIDTH = 0.0085
FINGER_HALF_THICK = 0.007
DISTAL_RATIO = 1.1  # distal joint = ratio * proximal joint (Inspire linkage, approximately)
THUMB_MIDDLE_RATIO = 0.7
THUMB_DISTAL_RATIO = 0.7

# Joint ranges (radians) and position-actuator gains.
ARM_RANGES = {
    "shoulder_pitch": (-3.0, 1.5),
    "shoulder_roll": (-0.6, 2.2),
    "shoulder_yaw": (-2.6, 2.6),
    "elbow": (-2.6, 0.3),
    "wrist_roll": (-2.8, 2.8),
    "wrist_pitch": (-1.4, 1.4),
    "wrist_yaw": (-1.4, 1.4),
}
HAND_RANGES = {
    "little": (0.0, 1.6),
    "ring": (0.0, 1.6),
    "middle": (0.0, 1.6),
    "index": (0.0, 1.6),
    "thumb_bend": (0.0, 1.0),
    "thumb_rotation": (0.0, 2.3),
}
HEAD_RANGES = {"head_yaw": (-1.2, 1.2), "head_pitch": (-0.3, 1.3)}
ARM_KP, HAND_KP, HEAD_KP = 600.0, 3.0, 30.0
# The arm and head servos' fastest target motion (rad/s), as a real arm controller limits joint speed: a
# target further from the last one than one control step allows is approached at this speed instead. The
# scripted experts move at most 1.9 rad/s. The hands need no limit: their force-limited actuators bound
# their speed (at most 8 rad/s measured).
MAX_JOINT_SPEED = 3.0
HAND_FORCE_LIMIT = 0.4  # N m per finger actuator: bounds the grasp force


@dataclass(frozen=True)
class PadSpec:
    """Where one tactile pad sits: its geom and the taxel grid on the geom's +z face."""

    side: str  # "left" or "right" hand
    pad: str  # pad name in deco.constants.INSPIRE_HAND
    geom: str  # MJCF geom name
    rows: int
    cols: int


def pad_geom_name(side: str, pad: str) -> str:
    return f"{side}_pad_{pad}"


def palm_site_name(side: str) -> str:
    return f"{side}_palm"


def pad_specs(side: str) -> tuple[PadSpec, ...]:
    """The 17 pads of one hand in INSPIRE_HAND's flat order."""
    return tuple(
        PadSpec(side, p.name, pad_geom_name(side, p.name), p.rows, p.cols) for p in INSPIRE_HAND.pads
    )


# ---- small geometry helpers ---------------------------------------------------------------------------


def fmt_vec(x: Sequence[float] | np.ndarray) -> str:
    """Numbers as an MJCF attribute value ("0.1 0 0.25")."""
    return " ".join(f"{float(c):.6g}" for c in x)


def _pad_axes(normal, rows_dir) -> str:
    """`xyaxes` for a pad frame with +z along `normal` and +y along `rows_dir` (x = y cross z)."""
    n = np.asarray(normal, float)
    y = np.asarray(rows_dir, float)
    x = np.cross(y, n)
    return f'xyaxes="{fmt_vec(x)} {fmt_vec(y)}"'


def _box_pad(side: str, pad: str, center, normal, rows_dir, half_cols: float, half_rows: float, thick: float):
    """A box whose +z face (outward `normal`) carries the pad's taxels; `center` is the box centre."""
    return (
        f'<geom name="{pad_geom_name(side, pad)}" class="pad" type="box" pos="{fmt_vec(center)}" '
        f'{_pad_axes(normal, rows_dir)} size="{half_cols:.6g} {half_rows:.6g} {thick:.6g}"/>'
    )


# ---- the parts ------------------------------------------------------------------------------------------


def _finger_xml(side: str, finger: str, s: float) -> str:
    """A two-link finger hanging along -z from the palm's end, curling towards +x (the palm side)."""
    lateral, l1, l2 = FINGERS[finger]
    w, t = FINGER_HALF_WIDTH, FINGER_HALF_THICK
    base = (0.0, s * lateral, -PALM_LENGTH)
    lo, hi = HAND_RANGES[finger]
    name = f"{side}_hand_{finger}"
    # Pads: the proximal link's palm face ("palm" pad), the distal link's palm face ("top") and end ("tip").
    prox_pad = _box_pad(side, f"{finger}_palm", (0, 0, -l1 / 2), (1, 0, 0), (0, 0, -1), w, l1 / 2, t)
    dist_pad = _box_pad(
        side, f"{finger}_top", (0, 0, -l2 / 2 + 0.002), (1, 0, 0), (0, 0, -1), w, l2 / 2 - 0.002, t
    )
    tip_pad = _box_pad(
        side, f"{finger}_tip", (0, 0, -l2 + 0.002), (0, 0, -1), (1, 0, 0), w * 0.8, t * 0.8, 0.002
    )
    return f"""
      <body name="{name}_proximal" pos="{fmt_vec(base)}">
        <joint name="{name}" axis="0 -1 0" range="{lo} {hi}" class="finger"/>
        {prox_pad}
        <body name="{name}_distal" pos="0 0 {-l1:.6g}">
          <joint name="{name}_distal" axis="0 -1 0" range="{lo} {hi * DISTAL_RATIO:.6g}" class="finger"/>
          {dist_pad}
          {tip_pad}
        </body>
      </body>"""


def _thumb_xml(side: str, s: float) -> str:
    """The thumb: a rotation joint swings it from beside the palm to in front of it, then three links bend.

    At zero rotation the thumb points sideways (+y for the left hand, -y for the right) and bends towards
    -z; rotated by ~90 degrees it points out of the palm (+x) and bends towards the fingers.
    """
    name = f"{side}_hand_thumb"
    t = FINGER_HALF_THICK
    w = FINGER_HALF_WIDTH * 1.1
    l1, l2, l3 = 0.030, 0.014, 0.022
    along = (0.0, s, 0.0)  # the thumb's length direction at rest
    bend_axis = (-s, 0.0, 0.0)
    lo_r, hi_r = HAND_RANGES["thumb_rotation"]
    lo_b, hi_b = HAND_RANGES["thumb_bend"]

    def seg(length: float) -> tuple[float, float, float]:
        return (0.0, s * length, 0.0)

    def pad(pad_name: str, length: float) -> str:
        return _box_pad(side, pad_name, (0, s * length / 2, 0), (0, 0, -1), along, w, length / 2, t)

    tip = _box_pad(side, "thumb_tip", (0, s * (l3 - 0.002), 0), along, (1, 0, 0), w * 0.8, t * 0.8, 0.002)
    return f"""
      <body name="{name}_base" pos="{fmt_vec((0.0, s * (PALM_WIDTH / 2 + 0.004), -0.025))}">
        <joint name="{side}_hand_thumb_rotation" axis="0 0 {-s:g}" range="{lo_r} {hi_r}" class="finger"/>
        <inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
        <geom class="robot_visual" type="sphere" size="0.011"/>
        <body name="{name}_proximal" pos="{fmt_vec(seg(0.008))}">
          <joint name="{side}_hand_thumb_bend" axis="{fmt_vec(bend_axis)}" range="{lo_b} {hi_b}" class="finger"/>
          {pad("thumb_palm", l1)}
          <body name="{name}_middle" pos="{fmt_vec(seg(l1))}">
            <joint name="{name}_middle" axis="{fmt_vec(bend_axis)}" range="0 {hi_b * THUMB_MIDDLE_RATIO:.6g}" class="finger"/>
            {pad("thumb_middle", l2)}
            <body name="{name}_distal" pos="{fmt_vec(seg(l2))}">
              <joint name="{name}_distal" axis="{fmt_vec(bend_axis)}" range="0 {hi_b * THUMB_DISTAL_RATIO:.6g}" class="finger"/>
              {pad("thumb_top", l3 - 0.004)}
              {tip}
            </body>
          </body>
        </body>
      </body>"""


def _hand_xml(side: str, s: float) -> str:
    palm_pad = _box_pad(
        side,
        "palm",
        (0.0, 0.0, -PALM_LENGTH / 2),
        (1, 0, 0),
        (0, 0, -1),
        PALM_WIDTH / 2,
        PALM_LENGTH / 2,
        PALM_THICK / 2,
    )
    fingers = "".join(_finger_xml(side, f, s) for f in ("little", "ring", "middle", "index"))
    # The palm site: x towards the fingers, z out of the palm; the experts' IK targets this frame.
    site = (
        f'<site name="{palm_site_name(side)}" pos="{PALM_THICK / 2 + 0.002:.6g} 0 {-PALM_LENGTH / 2:.6g}" '
        f'xyaxes="0 0 -1 {fmt_vec(np.cross((1, 0, 0), (0, 0, -1)))}" size="0.006" rgba="1 0.3 0.3 1" group="4"/>'
    )
    return f"""
    <body name="{side}_hand" pos="0 0 -0.03" quat="0 0 0 1">
      <inertial pos="0 0 -0.045" mass="0.4" diaginertia="4e-4 4e-4 2e-4"/>
      {palm_pad}
      {site}
      {fingers}
      {_thumb_xml(side, s)}
    </body>"""


def _arm_xml(side: str) -> str:
    s = 1.0 if side == "left" else -1.0
    sx, sy, sz = SHOULDER_POS
    axes = {
        "shoulder_pitch": (0, 1, 0),
        "shoulder_roll": (s, 0, 0),
        "shoulder_yaw": (0, 0, s),
        "elbow": (0, 1, 0),
        "wrist_roll": (0, 0, s),
        "wrist_pitch": (0, 1, 0),
        "wrist_yaw": (s, 0, 0),
    }

    def joint(j: str) -> str:
        lo, hi = ARM_RANGES[j]  # the same range on both sides: the axes carry the mirroring
        return f'<joint name="{side}_{j}" axis="{fmt_vec(axes[j])}" range="{lo:.6g} {hi:.6g}" class="arm"/>'

    return f"""
    <body name="{side}_shoulder" pos="{sx} {s * sy} {sz}">
      {joint("shoulder_pitch")}
      <inertial pos="0 0 0" mass="0.6" diaginertia="1e-3 1e-3 1e-3"/>
      <geom class="robot_visual" type="sphere" size="0.045"/>
      <body name="{side}_upper_arm_roll">
        {joint("shoulder_roll")}
        <inertial pos="0 0 0" mass="0.3" diaginertia="5e-4 5e-4 5e-4"/>
        <body name="{side}_upper_arm">
          {joint("shoulder_yaw")}
          <inertial pos="0 0 {-UPPER_ARM / 2}" mass="1.2" diaginertia="8e-3 8e-3 1e-3"/>
          <geom class="robot_link" type="capsule" fromto="0 0 -0.03 0 0 {-UPPER_ARM + 0.03}" size="0.036"/>
          <body name="{side}_forearm" pos="0 0 {-UPPER_ARM}">
            {joint("elbow")}
            <inertial pos="0 0 {-FOREARM / 2}" mass="0.8" diaginertia="5e-3 5e-3 6e-4"/>
            <geom class="robot_visual" type="sphere" size="0.038"/>
            <geom class="robot_link" type="capsule" fromto="0 0 -0.02 0 0 {-FOREARM + 0.04}" size="0.03"/>
            <body name="{side}_wrist_roll_link" pos="0 0 {-FOREARM}">
              {joint("wrist_roll")}
              <inertial pos="0 0 0" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
              <geom class="robot_visual" type="cylinder" size="0.03 0.012"/>
              <body name="{side}_wrist_pitch_link">
                {joint("wrist_pitch")}
                <inertial pos="0 0 0" mass="0.1" diaginertia="5e-5 5e-5 5e-5"/>
                <body name="{side}_wrist_yaw_link">
                  {joint("wrist_yaw")}
                  <inertial pos="0 0 0" mass="0.1" diaginertia="5e-5 5e-5 5e-5"/>
                  {_hand_xml(side, s)}
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>"""


def _head_xml() -> str:
    hx, hy, hz = HEAD_POS
    lo_y, hi_y = HEAD_RANGES["head_yaw"]
    lo_p, hi_p = HEAD_RANGES["head_pitch"]
    b = CAMERA_BASELINE / 2
    # Cameras look along their local -z with +y up: xyaxes "0 -1 0 0 0 1" looks along +x.
    cams = "".join(
        f'<camera name="{cam}" pos="0.075 {y:.6g} 0" xyaxes="0 -1 0 0 0 1" fovy="{CAMERA_FOVY}"/>'
        for cam, y in (("left", b), ("right", -b))
    )
    return f"""
    <body name="head_neck" pos="{hx} {hy} {hz}">
      <joint name="head_yaw" axis="0 0 1" range="{lo_y} {hi_y}" class="head"/>
      <inertial pos="0 0 0" mass="0.3" diaginertia="5e-4 5e-4 5e-4"/>
      <geom class="robot_visual" type="cylinder" size="0.02 0.03" pos="0 0 -0.03"/>
      <body name="head">
        <joint name="head_pitch" axis="0 1 0" range="{lo_p} {hi_p}" class="head"/>
        <inertial pos="0.03 0 0" mass="0.4" diaginertia="6e-4 6e-4 6e-4"/>
        <geom class="robot_visual" type="box" size="0.045 0.07 0.035" pos="0.015 0 0" rgba="0.2 0.2 0.22 1"/>
        {cams}
      </body>
    </body>"""


def _torso_xml() -> str:
    return f"""
    <body name="torso" pos="{SHOULDER_POS[0]} 0 0">
      <geom class="robot_visual" type="box" size="0.09 0.15 0.22" pos="-0.04 0 0.20" rgba="0.35 0.37 0.4 1"/>
    </body>"""


def _defaults_xml() -> str:
    return f"""
  <default>
    <default class="robot">
      <joint damping="0.5" armature="0.01"/>
      <default class="arm">
        <joint damping="8" armature="0.05"/>
      </default>
      <default class="finger">
        <joint damping="0.05" armature="0.001"/>
      </default>
      <default class="head">
        <joint damping="2" armature="0.01"/>
      </default>
      <default class="robot_link">
        <geom {ROBOT_COLLISION} rgba="0.72 0.74 0.78 1" density="0"/>
      </default>
      <default class="robot_visual">
        <geom contype="0" conaffinity="0" rgba="0.55 0.57 0.6 1" density="0"/>
      </default>
      <default class="pad">
        <geom {ROBOT_COLLISION} rgba="0.12 0.12 0.14 1" friction="1.2 0.02 0.001" mass="0.004"
              solref="0.01 1" solimp="0.95 0.99 0.001"/>
      </default>
    </default>
  </default>"""


def _actuators_xml() -> str:
    lines = []
    for name in JOINT_NAMES:
        short = name.removeprefix("left_").removeprefix("right_").removeprefix("hand_")
        if short in ARM_JOINTS:
            kp, extra = ARM_KP, 'dampratio="1"'
        elif short in HAND_JOINTS:
            kp, extra = HAND_KP, f'forcerange="{-HAND_FORCE_LIMIT} {HAND_FORCE_LIMIT}" dampratio="1"'
        else:
            kp, extra = HEAD_KP, 'dampratio="1"'
        lines.append(f'<position name="{name}" joint="{name}" kp="{kp}" {extra} inheritrange="1"/>')
    return "\n    ".join(lines)


def _equalities_xml() -> str:
    lines = []
    for side in SIDES:
        for f in ("little", "ring", "middle", "index"):
            j = f"{side}_hand_{f}"
            lines.append(f'<joint joint1="{j}_distal" joint2="{j}" polycoef="0 {DISTAL_RATIO} 0 0 0"/>')
        t = f"{side}_hand_thumb"
        lines.append(
            f'<joint joint1="{t}_middle" joint2="{side}_hand_thumb_bend" polycoef="0 {THUMB_MIDDLE_RATIO} 0 0 0"/>'
        )
        lines.append(
            f'<joint joint1="{t}_distal" joint2="{side}_hand_thumb_bend" polycoef="0 {THUMB_DISTAL_RATIO} 0 0 0"/>'
        )
    return "\n    ".join(lines)


def scene_xml(task_bodies: str = "", task_assets: str = "", task_extra: str = "") -> str:
    """The whole MJCF: robot, table, lights, plus a task's bodies, assets and extra sections."""
    robot = _torso_xml() + _head_xml() + "".join(_arm_xml(side) for side in SIDES)
    robot = robot.replace("<body ", '<body gravcomp="1" ')  # gravcomp is per body, not a default
    return f"""<mujoco model="deco_sim">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP:.8g}" integrator="implicitfast" cone="elliptic" impratio="5"/>
  <size memory="8M"/>
  <visual>
    <quality shadowsize="0" offsamples="0"/>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="64" height="64" rgb1="0.42 0.36 0.3" rgb2="0.46 0.4 0.33"/>
    <material name="table" texture="grid" texrepeat="8 8"/>
    {task_assets}
  </asset>
{_defaults_xml()}
  <worldbody>
    <light name="top" pos="0.2 0 1.6" dir="0 0 -1" castshadow="false" diffuse="0.5 0.5 0.5"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="2 2 0.1" rgba="0.3 0.3 0.32 1" {WORLD_COLLISION}/>
    <geom name="table" type="box" pos="0.25 0 -0.02" size="0.35 0.5 0.02" material="table"
          friction="0.6 0.01 0.001" {WORLD_COLLISION}/>
    <body name="robot" childclass="robot">
      {robot}
    </body>
    {task_bodies}
  </worldbody>
  <equality>
    {_equalities_xml()}
  </equality>
  <actuator>
    {_actuators_xml()}
  </actuator>
  {task_extra}
</mujoco>
"""


# Home posture: forearms forward, palms down ~10 cm above the table, hands open, cameras on the table.
HOME = {
    "shoulder_pitch": 0.1,
    "shoulder_roll": 0.0,
    "shoulder_yaw": 0.0,
    "elbow": -1.7,
    "wrist_roll": 0.0,
    "wrist_pitch": 0.0,
    "wrist_yaw": 0.0,
    "thumb_rotation": 0.3,
    "head_pitch": 1.1,
}


def _side_free(joint: str) -> str:
    """A joint's name without its side: "hand_index", "elbow", "head_yaw"."""
    return joint.removeprefix("left_").removeprefix("right_")


def joint_step_limits(max_speed: float | None = MAX_JOINT_SPEED) -> np.ndarray:
    """[28] the most a joint target may move in one control step (rad), in JOINT_NAMES order.

    Arm and head joints move at most `max_speed` rad/s; hand joints and every joint with `max_speed`
    None are unlimited (inf)."""
    if max_speed is not None and not max_speed > 0:
        raise ValueError(f"max_speed must be positive (rad/s) or None for no limit, got {max_speed}")
    out = np.full(len(JOINT_NAMES), np.inf)
    if max_speed is not None:
        for i, name in enumerate(JOINT_NAMES):
            if not _side_free(name).startswith("hand_"):
                out[i] = max_speed / FPS
    return out


def home_action() -> np.ndarray:
    """The 28-D home posture in JOINT_NAMES order."""
    out = np.zeros(len(JOINT_NAMES))
    for i, name in enumerate(JOINT_NAMES):
        short = name.removeprefix("left_").removeprefix("right_").removeprefix("hand_")
        out[i] = HOME.get(short, 0.0)
    return out


def joint_ranges() -> np.ndarray:
    """[28, 2] lower/upper limits in JOINT_NAMES order (the mirrored joints' ranges mirrored)."""
    out = []
    for name in JOINT_NAMES:
        short = _side_free(name)
        if short.startswith("hand_"):
            out.append(HAND_RANGES[short.removeprefix("hand_")])
        elif short in ARM_RANGES:
            out.append(ARM_RANGES[short])
        else:
            out.append(HEAD_RANGES[short])
    return np.asarray(out, dtype=np.float64)
