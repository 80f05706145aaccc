"""The `pick_place` expert: both hands at once, the left drags the plate while the right grasps the block.

It reads no touch: the grasps close to fixed postures, so its blind version is itself.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import ClassVar

import numpy as np

from deco.sim.experts.base import PALM_DOWN, ScriptedExpert, hand_closed, rotation_about_z
from deco.sim.tasks.pick_place import (
    BLOCK_HALF,
    HANDLE_HALF,
    HANDLE_OFFSET,
    PLATE_GOAL_Y,
    PLATE_HALF,
    PickPlace,
)


class PickPlaceExpert(ScriptedExpert):
    """Both hands go at once: the left drags the plate while the right grasps the block; then the placement."""

    # Metres added to each palm's (x, y) aim (world frame), to measure how far off a grasp still works.
    aim_shift: ClassVar[dict[str, tuple[float, float]]] = {"left": (0.0, 0.0), "right": (0.0, 0.0)}

    def script(self) -> Iterator[np.ndarray]:
        task: PickPlace = self.env.task
        m, d = self.env.model, self.env.data
        palm = {side: m.site(f"{side}_palm").id for side in ("left", "right")}
        handle = d.xpos[task.plate] + np.array(HANDLE_OFFSET)
        block = d.xpos[task.block].copy()
        yaw = box_yaw(d.xmat[task.block].reshape(3, 3))
        left_rot, right_rot = PALM_DOWN, rotation_about_z(yaw) @ PALM_DOWN
        # Each palm aims at the middle of the region where its grasp holds (LEFT_GRIP, RIGHT_GRIP), so that a
        # policy's centimetre of error still grasps; the fingers wrap the object's front, the thumb its back.
        lift = np.array([0.0, 0.0, 0.06])
        shift = {side: np.array([*self.aim_shift[side], 0.0]) for side in ("left", "right")}
        left_grip = handle + np.array([*LEFT_GRIP, HANDLE_HALF[2] + 0.004]) + shift["left"]
        right_grip = (
            block
            + rotation_about_z(yaw) @ np.array([*RIGHT_GRIP, 0.0])
            + np.array([0, 0, BLOCK_HALF[2] + 0.004])
            + shift["right"]
        )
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
        # Drag the plate to the middle while lifting the block: to a place on the table, so that one frame shows
        # whether the drag is done (the distance from where the plate started it does not).
        left_drag = left_grip + np.array([0.0, PLATE_GOAL_Y - d.xpos[task.plate][1], 0.003])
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


# The palm centre's (x, y) from the object's centre (the block's: in its own frame) where each grasp is aimed:
# the middle of the window where the grasp holds. `python benchmarks/grasp_window.py` shifts the aim on a grid.
# Aimed at the centre less 1.25 cm, as before (measured on seeds 0-1 with the same loop before the script
# existed), the handle's grasp held for shifts of x -4..+1 cm and y 0..+4 cm
# (nearer the plate the fingers land on it), and the block's for x -5..0 cm, y -3..+1 cm: a policy a
# centimetre off the expert failed. Aimed here, it holds for shifts of +-2 cm (the block's: y -2..+1 cm).
LEFT_GRIP = (-0.025, 0.02)
RIGHT_GRIP = (-0.025, -0.01)
PRE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.25])  # open, thumb beside the palm: clear of the object
OPPOSED = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2.1])  # open, thumb swung under the palm behind the object


def box_yaw(rot: np.ndarray) -> float:
    """The box's yaw folded into [-pi/4, pi/4] (a square block looks the same every quarter turn)."""
    yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
    return (yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4
