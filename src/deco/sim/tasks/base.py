"""What a DECO-Sim task is: scene objects, a seeded initial state, success and stages, and its expert."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import mujoco
import numpy as np

from deco.sim.robot import scene_xml


@dataclass(frozen=True)
class TaskStatus:
    """The task's view of the current simulator state."""

    success: bool
    stage: int  # how many of the task's stages are complete now (0 .. len(stages))
    failure: str | None = None  # an unrecoverable failure seen now ("drop"), or None
    # Each stage's own condition now (one per stage, in order), independent of the other stages; the
    # environment ORs them over the episode into `info["stages_reached"]`. Empty: derive from `stage`.
    conditions: tuple[bool, ...] = ()


class Task:
    """Base class of a task. Subclasses set the class attributes and override the hooks.

    The environment calls `bind` once after compiling the scene, `reset` at each episode start (after the
    robot is at home), `after_substep` after each physics substep, `after_step` after each control step's
    physics, then `evaluate`. A task knows
    nothing of policies: its scripted expert lives in `deco.sim.experts`, which imports the task.
    """

    name: ClassVar[str]
    task_index: ClassVar[int]  # the task's index in datasets recorded from DECO-Sim
    max_steps: ClassVar[int]  # episode length limit at 30 Hz
    stages: ClassVar[tuple[str, ...]]  # names of the stages, in order; the last one is success
    description: ClassVar[str] = ""
    touch: ClassVar[str] = "weak"  # "weak": vision suffices; "strong": the pads carry what nothing else does

    def bodies_xml(self) -> str:
        return ""

    def assets_xml(self) -> str:
        return ""

    def extra_xml(self) -> str:
        return ""

    def scene_xml(self) -> str:
        return scene_xml(self.bodies_xml(), self.assets_xml(), self.extra_xml())

    def bind(self, model: mujoco.MjModel) -> None:
        """Look up the ids the task needs in a compiled model."""

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        """Randomise the initial state (objects' poses, properties) from `rng`."""

    def drawn(self, model: mujoco.MjModel) -> dict[str, float]:
        """What the last `reset` drew: the episode's hidden and visible random parameters, by name."""
        return {}

    def measures(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, float]:
        """What the episode has done so far to the mechanics `drawn` hides (the deepest push, the largest
        force...), by name: set beside what was drawn, whether a policy acted on what only touch tells."""
        return {}

    def after_substep(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Task mechanics that must see every physics substep (how fast something struck), not only the
        state a control step ends in."""

    def after_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Task mechanics that run once per control step (latches and the like)."""

    def evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskStatus:
        raise NotImplementedError


def _named_id(model: mujoco.MjModel, obj: mujoco.mjtObj, kind: str, name: str) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise ValueError(f"the scene has no {kind} named {name!r}")
    return i


def body_id(model: mujoco.MjModel, name: str) -> int:
    return _named_id(model, mujoco.mjtObj.mjOBJ_BODY, "body", name)


def geom_id(model: mujoco.MjModel, name: str) -> int:
    return _named_id(model, mujoco.mjtObj.mjOBJ_GEOM, "geom", name)


def joint_id(model: mujoco.MjModel, name: str) -> int:
    return _named_id(model, mujoco.mjtObj.mjOBJ_JOINT, "joint", name)


def set_free_pose(model: mujoco.MjModel, data: mujoco.MjData, body: int, pos, yaw: float = 0.0) -> None:
    """Place a free-jointed body at `pos` with a rotation `yaw` about z, at rest."""
    j = model.body_jntadr[body]
    qa, da = model.jnt_qposadr[j], model.jnt_dofadr[j]
    data.qpos[qa : qa + 3] = pos
    data.qpos[qa + 3 : qa + 7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    data.qvel[da : da + 6] = 0.0


def touching(model: mujoco.MjModel, data: mujoco.MjData, bodies_a: set[int], bodies_b: set[int]) -> bool:
    """Whether any active contact joins a geom of `bodies_a` and a geom of `bodies_b`."""
    for i in range(data.ncon):
        c = data.contact[i]
        b1, b2 = model.geom_bodyid[c.geom[0]], model.geom_bodyid[c.geom[1]]
        if (b1 in bodies_a and b2 in bodies_b) or (b1 in bodies_b and b2 in bodies_a):
            return True
    return False


def contact_force(
    model: mujoco.MjModel, data: mujoco.MjData, bodies_a: set[int], bodies_b: set[int]
) -> float:
    """Total normal force (N) of the active contacts that join a geom of `bodies_a` and one of `bodies_b`."""
    total, wrench = 0.0, np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        b1, b2 = model.geom_bodyid[c.geom[0]], model.geom_bodyid[c.geom[1]]
        if (b1 in bodies_a and b2 in bodies_b) or (b1 in bodies_b and b2 in bodies_a):
            mujoco.mj_contactForce(model, data, i, wrench)
            total += float(wrench[0])
    return total


def subtree_bodies(model: mujoco.MjModel, root: int) -> set[int]:
    """The body `root` and all its descendants."""
    out = {root}
    for b in range(root + 1, model.nbody):
        if model.body_parentid[b] in out:
            out.add(b)
    return out


def robot_bodies(model: mujoco.MjModel) -> set[int]:
    """Both hands' bodies (palms, fingers, pads): what a task's objects must start clear of."""
    return subtree_bodies(model, body_id(model, "right_hand")) | subtree_bodies(
        model, body_id(model, "left_hand")
    )


def place_clear(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    rng: np.random.Generator,
    body: int,
    xs: tuple[float, float],
    ys: tuple[float, float],
    clear_of: set[int],
    tries: int = 50,
) -> None:
    """Put a fixed `body` at a random (x, y) in the ranges where no geom of it touches `clear_of`.

    Used for objects the resting robot must not touch at the start: a hand resting on a lid would press
    it by an amount that depends on the hidden spring, and the cameras would see it.
    """
    tree = subtree_bodies(model, body)
    for _ in range(tries):
        model.body_pos[body] = [rng.uniform(*xs), rng.uniform(*ys), 0.0]
        mujoco.mj_forward(model, data)
        if not touching(model, data, tree, clear_of):
            return
    raise RuntimeError(f"no place for body {model.body(body).name!r} clear of the robot in {tries} tries")


def lower_limit_force(
    data: mujoco.MjData, joint: int, qadr: int, lower: float, within: float = 0.0005
) -> float:
    """Force (N) a slide joint's lower limit takes now (0 unless the joint is within `within` of it).

    A joint limit in MuJoCo is one constraint row for whichever side is active; checking the position keeps
    the upper side (a rest, a latch holding against a spring) out of it.
    """
    if data.qpos[qadr] > lower + within:
        return 0.0
    n = data.nefc
    mask = (data.efc_type[:n] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT) & (data.efc_id[:n] == joint)
    return float(data.efc_force[:n][mask].sum())
