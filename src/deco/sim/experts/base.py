"""Scripted experts: smooth Cartesian motions through arm IK, hand open/close primitives, tactile checks.

An expert is a policy with the same interface as `deco.runtime.PolicyRuntime` (`reset()`,
`select_action(obs)`), so the rollout harness and the demo recorder treat it like a learned policy. It
may read the simulator's state through the environment it was built for (where the objects are), and it
reads touch from the observation's taxels like a policy would.

A task's script is a generator: each `yield` is one 30 Hz action. Helpers such as `move` yield a
minimum-jerk motion of both palms and hands; `select_action` advances the generator by one step.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any, ClassVar, Protocol

import mujoco
import numpy as np

from deco.constants import (
    LEFT_ARM_SLICE,
    LEFT_HAND_SLICE,
    OBS_STATE,
    OBS_TACTILE,
    RIGHT_ARM_SLICE,
    RIGHT_HAND_SLICE,
    tactile_key,
)
from deco.sim.ik import ArmIK
from deco.sim.robot import home_action
from deco.sim.tactile import pad_force
from deco.sim.tasks.base import Task


class SimHandle(Protocol):
    """What an expert needs of an environment (`deco.sim.env.DecoSimEnv` is one)."""

    model: mujoco.MjModel
    data: mujoco.MjData
    task: Task


ARM_SLICES = {"left": LEFT_ARM_SLICE, "right": RIGHT_ARM_SLICE}
HAND_SLICES = {"left": LEFT_HAND_SLICE, "right": RIGHT_HAND_SLICE}

# Palm frame (x towards the fingers, z out of the palm) pointing down with the fingers forward.
PALM_DOWN = np.diag([1.0, -1.0, -1.0])

# Hand postures in HAND_JOINTS order (little, ring, middle, index, thumb_bend, thumb_rotation).
HAND_OPEN = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.2])
HAND_FLAT = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


def hand_closed(fingers: float = 1.45, thumb: float = 0.7, rotation: float = 2.1) -> np.ndarray:
    """A power grasp: the four fingers curl to `fingers`, the opposed thumb bends to `thumb`."""
    return np.array([fingers, fingers, fingers, fingers, thumb, rotation])


def min_jerk(s: float) -> float:
    return s**3 * (10 - 15 * s + 6 * s**2)


def ease_out(s: float) -> float:
    """Full speed at once, slowing to rest at the goal: the first step already says where the motion goes."""
    return 1.0 - (1.0 - s) ** 2


def rotation_about_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _slerp(r0: np.ndarray, r1: np.ndarray, s: float) -> np.ndarray:
    """Rotation a fraction `s` of the way from r0 to r1 (geodesic)."""
    rel = r0.T @ r1
    angle = np.arccos(np.clip((np.trace(rel) - 1) / 2, -1.0, 1.0))
    if angle < 1e-6:
        return r1.copy()
    axis = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
    axis /= max(np.linalg.norm(axis), 1e-12)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = s * angle
    return r0 @ (np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k)


def hand_force(obs: Mapping[str, Any], side: str) -> float:
    """Total normal force (N) the hand's pads feel, from the observation's raw taxels."""
    key = tactile_key(side)
    if key not in obs:
        raise KeyError(f"the observation has no {key!r}: a blind expert must not read the pads")
    return pad_force(obs[key])


class ScriptedExpert:
    """Base class: tracks commanded palm poses and hand postures, turns them into 28-D actions."""

    # Open-loop stand-ins for the script's touch decisions, with the values a blind sweep tries.
    blind_grid: ClassVar[dict[str, tuple[float, ...]]] = {}

    def __init__(self, env: SimHandle, blind: Mapping[str, float] | None = None) -> None:
        if blind is not None:
            unknown = set(blind) - set(self.blind_grid)
            missing = set(self.blind_grid) - set(blind)
            if unknown or missing:
                raise ValueError(
                    f"{type(self).__name__} blind parameters are {sorted(self.blind_grid)}; "
                    f"unknown {sorted(unknown)}, missing {sorted(missing)}"
                )
        self.blind = dict(blind) if blind is not None else None
        self.env = env
        self.ik = {side: ArmIK(env.model, side) for side in ("left", "right")}
        self.rest = home_action()
        self.obs: dict | None = None
        self.action = self.rest.copy()
        self.pose: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.hand: dict[str, np.ndarray] = {}
        self._script: Iterator[np.ndarray] | None = None
        self._resuming = False

    @classmethod
    def can_take_over(cls) -> bool:
        """Whether the expert has a `resume` script, to take over from a policy mid-episode."""
        return cls.resume is not ScriptedExpert.resume

    # ---- policy interface ---------------------------------------------------------------------
    def reset(self) -> None:
        self._script = None  # the script restarts from the next observation's posture
        self._resuming = False

    def take_over(self) -> None:
        """Take the robot over from whatever drove it so far (a learned policy, for DAgger-style data):
        the next `select_action` starts `resume()` from the measured posture, not the script's beginning."""
        if not self.can_take_over():
            raise NotImplementedError(f"{type(self).__name__} has no resume script: it cannot take over")
        self._script = None
        self._resuming = True

    def select_action(self, obs: dict) -> np.ndarray:
        if self.blind is not None:
            obs = {k: v for k, v in obs.items() if not k.startswith(OBS_TACTILE)}
        self.obs = obs
        if self._script is None:
            # Start from the measured arms and hands; the head keeps its home posture.
            self.action[:] = self.rest
            self.action[:26] = np.asarray(obs[OBS_STATE], dtype=np.float64)[:26]
            self.pose = {
                side: self.ik[side].forward(self.action[ARM_SLICES[side]]) for side in ("left", "right")
            }
            self.hand = {side: self.action[HAND_SLICES[side]].copy() for side in ("left", "right")}
            self._script = self.resume() if self._resuming else self.script()
        try:
            return next(self._script).astype(np.float32)
        except StopIteration:
            return self.action.astype(np.float32)

    def script(self) -> Iterator[np.ndarray]:
        raise NotImplementedError

    def resume(self) -> Iterator[np.ndarray]:
        """The rest of the task from a state the script did not bring about (`take_over`); an expert that
        has one overrides this."""
        raise NotImplementedError

    # ---- motion helpers -----------------------------------------------------------------------
    def move(
        self,
        steps: int,
        *,
        left: tuple[np.ndarray, np.ndarray] | None = None,
        right: tuple[np.ndarray, np.ndarray] | None = None,
        left_hand: np.ndarray | None = None,
        right_hand: np.ndarray | None = None,
        profile: Callable[[float], float] = min_jerk,
    ) -> Iterator[np.ndarray]:
        """Motion of the palms to (position, rotation) targets and hands to postures, along `profile`
        (the share of the way covered at each share of the time; minimum jerk unless told)."""
        goals = {"left": left, "right": right}
        hands = {"left": left_hand, "right": right_hand}
        start_pose = dict(self.pose)
        start_hand = {k: v.copy() for k, v in self.hand.items()}
        for k in range(1, steps + 1):
            s = profile(k / steps)
            for side in ("left", "right"):
                if goals[side] is not None:
                    (p0, r0), (p1, r1) = start_pose[side], goals[side]
                    pos, rot = p0 + s * (np.asarray(p1) - p0), _slerp(r0, np.asarray(r1), s)
                    sl = ARM_SLICES[side]
                    q, _ = self.ik[side].solve(self.action[sl], pos, rot, rest=self.rest[sl], iters=8)
                    self.action[sl] = q
                    self.pose[side] = (pos, rot)
                if hands[side] is not None:
                    h = start_hand[side] + s * (hands[side] - start_hand[side])
                    self.action[HAND_SLICES[side]] = h
                    self.hand[side] = h
            yield self.action.copy()

    def approach_from_above(
        self, centre: np.ndarray, top: float, side: str = "right"
    ) -> Iterator[np.ndarray]:
        """Lift the flat hand to 6 cm above `top`, then bring the palm down-facing over `centre` (x, y)."""
        above = np.array([centre[0] - 0.01, centre[1], top + 0.06])  # fingers stay on the object's face
        start = self.pose[side][0]
        lift = {side: (np.array([start[0], start[1], above[2]]), PALM_DOWN), f"{side}_hand": HAND_FLAT}
        yield from self.move(10, **lift)
        yield from self.move(20, **{side: (above, PALM_DOWN)})
        return above

    def hold(self, steps: int) -> Iterator[np.ndarray]:
        for _ in range(steps):
            yield self.action.copy()
