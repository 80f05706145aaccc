"""`pick_place`: the left hand drags a plate by its handle to the middle, the right hand puts a block on it.

Weakly tactile, like the paper's Task 1: vision and proprioception suffice. Randomised: the plate's and
the block's start positions and the block's yaw. Stages: the plate is moved (and held), the block is
lifted, the block stands on the plate released by the hand (success). A fall off the table is a "drop".
"""

from __future__ import annotations

import mujoco
import numpy as np

from deco.sim.robot import WORLD_COLLISION, fmt_vec
from deco.sim.tasks.base import Task, TaskStatus, body_id, set_free_pose, subtree_bodies, touching

PLATE_HALF = (0.075, 0.075, 0.005)
HANDLE_HALF = (0.015, 0.015, 0.04)
# The handle is a tab standing on the table off the plate's left edge (offset from the plate's centre).
HANDLE_OFFSET = (0.0, 0.09, HANDLE_HALF[2] - PLATE_HALF[2])
BLOCK_HALF = (0.02, 0.02, 0.04)
PLATE_START_X, PLATE_START_Y = (0.25, 0.31), (0.11, 0.17)
PLATE_MOVE = 0.08  # the plate must come this far towards the middle (-y), less 2 cm of tolerance
# Where the expert drags the plate's centre (y), wherever it started: 8-14 cm. A goal one frame shows (the plate
# at a place on the table), where "8 cm from where it started" is not, once the plate has moved.
PLATE_GOAL_Y = 0.03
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
        self.block_start = block
        self.block_yaw = float(rng.uniform(-0.5, 0.5))
        set_free_pose(model, data, self.block, block, yaw=self.block_yaw)
        self.block_rest_z = BLOCK_HALF[2]

    def drawn(self, model: mujoco.MjModel) -> dict[str, float]:
        (px, py, _), (bx, by, _) = self.plate_start, self.block_start
        return {
            "plate_x": float(px),
            "plate_y": float(py),
            "block_x": float(bx),
            "block_y": float(by),
            "block_yaw": self.block_yaw,
        }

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
        return TaskStatus(
            success=success,
            stage=stage,
            failure="drop" if dropped else None,
            conditions=(bool(moved and held), bool(lifted), bool(success)),
        )
