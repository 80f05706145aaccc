"""`pick_place`: the left hand drags a plate by its handle to the middle, the right hand puts a block on it.

Weakly tactile, like the paper's Task 1: vision and proprioception suffice. Randomised: the plate's and
the block's start positions and the block's yaw. Stages: the plate is moved (and held), the block is
lifted, the block stands on the plate released by the hand (success). A fall off the table is a "drop".
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from deco.sim.expert import PALM_DOWN, ScriptedExpert, hand_closed, rotation_about_z
from deco.sim.robot import WORLD_COLLISION, fmt_vec
from deco.sim.tasks.base import Task, TaskStatus, body_id, set_free_pose, subtree_bodies, touching

if TYPE_CHECKING:
    from deco.sim.env import DecoSimEnv

PLATE_HALF = (0.075, 0.075, 0.005)
HANDLE_HALF = (0.015, 0.015, 0.04)
# The handle is a tab standing on the table off the plate's left edge (offset from the plate's centre).
HANDLE_OFFSET = (0.0, 0.09, HANDLE_HALF[2] - PLATE_HALF[2])
BLOCK_HALF = (0.02, 0.02, 0.04)
PLATE_START_X, PLATE_START_Y = (0.25, 0.31), (0.11, 0.17)
PLATE_MOVE = 0.08  # the plate must come this far towards the middle (-y)
BLOCK_START_X, BLOCK_START_Y = (0.25, 0.32), (-0.22, -0.13)


class PickPlace(Task):
    name = "pick_place"
    task_index = 0
    max_steps = 330
    stages = ("plate_moved", "block_lifted", "block_on_plate")
    description = "drag the plate to the middle with the left hand, put the block on it with the right hand"

    def bodies_xml(self) -> str:
        px, py, pz = PLATE_HALF
        hx, hy, hz = HANDLE_HALF
        ox, oy, oz = HANDLE_OFFSET
        return f"""
    <body name="plate" pos="0.28 0.18 {pz}">
      <freejoint/>
      <geom name="plate" type="box" size="{px} {py} {pz}" rgba="0.9 0.9 0.85 1" mass="0.15"
            friction="0.3 0.005 0.0001" {WORLD_COLLISION}/>
      <geom name="plate_handle" type="box" pos="{ox} {oy} {oz}" size="{hx} {hy} {hz}" rgba="0.2 0.4 0.8 1"
            mass="0.03" friction="1.2 0.02 0.001" {WORLD_COLLISION}/>
    </body>
    <body name="block" pos="0.28 -0.18 {BLOCK_HALF[2]}">
      <freejoint/>
      <geom name="block" type="box" size="{fmt_vec(BLOCK_HALF)}" rgba="0.85 0.2 0.15 1" mass="0.08"
            friction="1.2 0.02 0.001" condim="4" {WORLD_COLLISION}/>
    </body>"""

    def bind(self, model: mujoco.MjModel) -> None:
        self.plate = body_id(model, "plate")
        self.block = body_id(model, "block")
        self.left_hand = subtree_bodies(model, body_id(model, "left_hand"))
        self.right_hand = subtree_bodies(model, body_id(model, "right_hand"))

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        self.plate_start = np.array([rng.uniform(*PLATE_START_X), rng.uniform(*PLATE_START_Y), PLATE_HALF[2]])
        block = np.array([rng.uniform(*BLOCK_START_X), rng.uniform(*BLOCK_START_Y), BLOCK_HALF[2]])
        set_free_pose(model, data, self.plate, self.plate_start)
        set_free_pose(model, data, self.block, block, yaw=rng.uniform(-0.5, 0.5))
        self.block_rest_z = BLOCK_HALF[2]

    def evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskStatus:
        plate, block = data.xpos[self.plate], data.xpos[self.block]
        moved = self.plate_start[1] - plate[1] >= PLATE_MOVE - 0.02
        held = touching(model, data, {self.plate}, self.left_hand)
        block_in_hand = touching(model, data, {self.block}, self.right_hand)
        lifted = block[2] > self.block_rest_z + 0.03 and block_in_hand
        rel = block - plate
        on_plate = (
            abs(rel[0]) < PLATE_HALF[0]
            and abs(rel[1]) < PLATE_HALF[1]
            and abs(rel[2] - (PLATE_HALF[2] + BLOCK_HALF[2])) < 0.01
            and data.xmat[self.block][8] > 0.95  # standing upright
            and touching(model, data, {self.block}, {self.plate})
        )
        success = on_plate and not block_in_hand and moved
        stage = 3 if success else 2 if (lifted or on_plate) else 1 if (moved and held) else 0
        dropped = block[2] < -0.05 or plate[2] < -0.05
        return TaskStatus(success=success, stage=stage, failure="drop" if dropped else None)

    def make_expert(self, env: DecoSimEnv) -> ScriptedExpert:
        return PickPlaceExpert(env)


class PickPlaceExpert(ScriptedExpert):
    """Both hands go at once: the left drags the plate while the right grasps the block; then the placement."""

    def script(self) -> Iterator[np.ndarray]:
        task: PickPlace = self.env.task
        m, d = self.env.model, self.env.data
        palm = {side: m.site(f"{side}_palm").id for side in ("left", "right")}
        handle = d.xpos[task.plate] + np.array(HANDLE_OFFSET)
        block = d.xpos[task.block].copy()
        yaw = _box_yaw(d.xmat[task.block].reshape(3, 3))
        left_rot, right_rot = PALM_DOWN, rotation_about_z(yaw) @ PALM_DOWN
        # Palm centre a little behind the object: the fingers wrap its front, the thumb its back.
        back = np.array([GRIP_BACK, 0.0, 0.0])
        lift = np.array([0.0, 0.0, 0.06])
        left_grip = handle - back + np.array([0, 0, HANDLE_HALF[2] + 0.004])
        right_grip = block - rotation_about_z(yaw) @ back + np.array([0, 0, BLOCK_HALF[2] + 0.004])
        yield from self.move(
            25,
            left=(left_grip + lift, left_rot),
            right=(right_grip + lift, right_rot),
            left_hand=PRE,
            right_hand=PRE,
        )
        yield from self.move(15, left=(left_grip, left_rot), right=(right_grip, right_rot))
        yield from self.move(6, left_hand=OPPOSED, right_hand=OPPOSED)
        yield from self.move(12, left_hand=hand_closed(), right_hand=hand_closed())
        yield from self.hold(4)
        # Drag the plate to the middle while lifting the block.
        left_drag = left_grip + np.array([0.0, -PLATE_MOVE, 0.003])
        yield from self.move(30, left=(left_drag, left_rot), right=(right_grip + 2 * lift, right_rot))
        # Carry the block over the plate's actual position, keeping the grasp's offset, and put it down.
        held = d.xpos[task.block] - d.site_xpos[palm["right"]]
        goal = d.xpos[task.plate] + np.array([0.0, -0.03, PLATE_HALF[2] + BLOCK_HALF[2] + 0.002])
        yield from self.move(30, right=(goal - held + lift, right_rot))
        yield from self.move(15, right=(goal - held, right_rot))
        yield from self.move(8, right_hand=OPPOSED)
        yield from self.move(6, right_hand=PRE)
        yield from self.move(15, right=(goal - held + np.array([-0.05, -0.10, 0.10]), right_rot))
        yield from self.hold(60)


GRIP_BACK = 0.0125  # palm centre this far behind the object's centre, along the fingers
PRE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.25])  # open, thumb beside the palm: clear of the object
OPPOSED = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2.1])  # open, thumb swung under the palm behind the object


def _box_yaw(rot: np.ndarray) -> float:
    """The box's yaw folded into [-pi/4, pi/4] (a square block looks the same every quarter turn)."""
    yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
    return (yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4
