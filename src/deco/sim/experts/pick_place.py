"""The `pick_place` expert: both hands at once, the left drags the plate while the right grasps the block.

It reads no touch: the grasps close to fixed postures, so its blind version is itself.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from deco.sim.experts.base import PALM_DOWN, ScriptedExpert, hand_closed, rotation_about_z
from deco.sim.tasks.pick_place import (
    BLOCK_HALF,
    HANDLE_HALF,
    HANDLE_OFFSET,
    PLATE_HALF,
    PLATE_MOVE,
    PickPlace,
)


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
