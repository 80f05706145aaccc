"""The `plug_insert` expert: push the plug down in small steps, stop when the pads feel it seat.

With touch, the force while the plug slides is the bore's friction, at most 1 N at any speed; when one
frame reads more than SEAT_LEVEL, the plug is pressing its sprung seat: the expert backs off a little,
turns its thumb and lets go. It decides on one frame of touch, as a policy does. Blind, the push is a
fixed depth below the approach point (`push_depth`, m) at a fixed speed (`push_step`, m per control step; a
blow in one step): what a policy without touch can choose.

The cap's height is visible and the same in every episode, so the expert brings the palm quickly to a few
millimetres above where the pads meet it (APPROACH_CLEARANCE) and only then goes on at the pushing speed:
the slow creep with nothing felt is short, as a person's would be.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import ClassVar

import numpy as np

from deco.sim.experts.base import HAND_FLAT, HAND_OPEN, PALM_DOWN, ScriptedExpert, hand_force
from deco.sim.tasks.plug_insert import SEAT_LEVEL, PlugInsert

PUSH_STEP = 0.0004  # m per control step while pushing: 0.8 N per step more once on the seat
MAX_PUSH = 0.05  # m below the approach point at most
# The palm site is this far below the cap's top when the pads first read the cap (measured with the expert's
# push on seed 100,000: the first reading at palm z 0.0850, the cap's top at 0.0870).
FIRST_TOUCH = -0.002
APPROACH_CLEARANCE = 0.004  # m above the first touch where the quick approach ends
RESUME_SPEED = 0.002  # m per control step, about, of a resumed approach from above the cap
THUMB_TURNING = HAND_FLAT + 0.2 * (HAND_OPEN - HAND_FLAT)  # the first 0.24 rad of the thumb's turn to open


class PlugInsertExpert(ScriptedExpert):
    # m per control step of the push by touch (benchmarks/pad_levels.py varies it)
    push_step: float = PUSH_STEP
    blind_grid: ClassVar[dict[str, tuple[float, ...]]] = {
        # below the approach point, which is APPROACH_CLEARANCE above the first touch: 4 mm .. 38 mm in 2 mm
        # steps (the seats lie 4 .. 26 mm below the first touch)
        "push_depth": tuple(round(0.004 + 0.002 * i, 3) for i in range(18)),
        # m per control step: the expert's pushing speed, faster ones, and (1 m, more than any depth) the whole
        # push in one control step and straight back up, a hammer blow (which the sprung seat stops near it,
        # what a diffusion policy found; SLAM_SPEED breaks the pins of most)
        "push_step": (PUSH_STEP, 0.002, 0.005, 1.0),
    }

    def script(self) -> Iterator[np.ndarray]:
        task: PlugInsert = self.env.task
        d = self.env.data
        above = yield from self.approach_from_above(d.xpos[task.plug], task.cap_top(d))
        touch = above.copy()
        touch[2] = task.cap_top(d) + FIRST_TOUCH + APPROACH_CLEARANCE
        yield from self.move(15, right=(touch, PALM_DOWN))
        pos = touch.copy()
        if self.blind is None:
            yield from self._push_by_touch(pos)
        else:
            goal = pos.copy()
            goal[2] -= self.blind["push_depth"]
            steps = int(np.ceil(self.blind["push_depth"] / self.blind["push_step"]))
            if steps <= 1:  # a blow
                yield from self.move(1, right=(goal, PALM_DOWN))
                yield from self.move(1, right=(touch, PALM_DOWN))
            else:
                yield from self.move(steps, right=(goal, PALM_DOWN))
        yield from self._let_go(above)

    def resume(self) -> Iterator[np.ndarray]:
        """Taken over from a policy (`take_over`): from the measured palm, its x and y kept, come quickly down to
        the approach point over the cap where it now is if the hand is above it (a policy that lifted off),
        push on by touch, then let go as the script does."""
        task: PlugInsert = self.env.task
        d = self.env.data
        plug = d.xpos[task.plug]
        above = np.array([plug[0] - 0.01, plug[1], task.cap_top(d) + 0.06])
        pos = self.pose["right"][0].copy()
        clear = task.cap_top(d) + FIRST_TOUCH + APPROACH_CLEARANCE
        if pos[2] > clear or np.abs(self.hand["right"] - HAND_FLAT).max() > 0.05:
            # the flat hand pushes, as in the script (a policy's may have begun to open)
            pos[2] = min(pos[2], clear)
            steps = int(np.clip(np.ceil((self.pose["right"][0][2] - pos[2]) / RESUME_SPEED), 3, 15))
            yield from self.move(steps, right=(pos.copy(), PALM_DOWN), right_hand=HAND_FLAT)
        yield from self._push_by_touch(pos)
        yield from self._let_go(above)

    def _let_go(self, above: np.ndarray) -> Iterator[np.ndarray]:
        # Letting go starts with the thumb: its rotation, which stays at 0 through the approach and the push,
        # carries the decision to let go into the joints, so that one frame of the release (the hand still
        # on the cap, or a few millimetres above it) tells it from the push and from the approach.
        yield from self.move(3, right_hand=THUMB_TURNING)
        yield from self.move(15, right=(above, PALM_DOWN), right_hand=HAND_OPEN)
        yield from self.hold(60)

    def on_seat(self) -> bool:
        """The stop rule: this frame's pads read more than SEAT_LEVEL."""
        return hand_force(self.obs, "right") > SEAT_LEVEL

    def _push_by_touch(self, pos: np.ndarray) -> Iterator[np.ndarray]:
        start = pos[2]
        while start - pos[2] < MAX_PUSH:
            pos[2] -= self.push_step
            yield from self.move(1, right=(pos, PALM_DOWN))
            if self.on_seat():
                pos[2] += 2 * self.push_step  # on the seat: ease off
                yield from self.move(2, right=(pos, PALM_DOWN))
                return
