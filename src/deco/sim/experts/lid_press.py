"""The `lid_press` expert: take the lid down to its stop, press on until the pads feel the latch's force, let go.

With touch, the pads read the total force on the lid, which is what the latch responds to: the expert
presses on past the stop, quickly while the force is well below the band and slowly near it, stops in the
band, holds and lets go. If the lid springs back up (visible), it presses again.

Blind, the press past the stop is a fixed depth (`press_depth`, m, below where the lid first reached its
stop), scaled by `retry_scale` on each retry: what a policy without touch can choose.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import ClassVar

import numpy as np

from deco.sim.experts.base import PALM_DOWN, ScriptedExpert, hand_force
from deco.sim.tasks.lid_press import LATCH_FORCE, LID_TRAVEL, LidPress

TRAVEL_STEP = 0.0008  # m per control step while the lid travels to its stop
ON_STOP = 0.0003  # the lid is on its stop within this distance
SLOW_ZONE = 0.004  # m above the stop where the travel slows down
PRESS_FAST, PRESS_SLOW = 0.0005, 0.0002  # m per control step past the stop: far from the band, near it
SLOW_WITHIN = 3.0  # N below the target where the press slows down
MAX_PRESS = 0.04  # m past the stop at most
HOLD_STEPS = 6  # control steps on the band before letting go
ATTEMPTS = 3


class LidPressExpert(ScriptedExpert):
    blind_grid: ClassVar[dict[str, tuple[float, ...]]] = {
        "press_depth": (0.002, 0.003, 0.004, 0.005, 0.006, 0.008, 0.01, 0.012, 0.015, 0.02),
        "retry_scale": (1.0, 1.25, 1.5, 2.0),
    }
    # The pads read about 1 N less than the lid takes (part of the load rests on the fingers' unsensed
    # links) and the arm goes on pressing for a step after the command stops: a reading a fifth of the way
    # into the band puts the force near its middle.
    target = LATCH_FORCE[0] + 0.2 * (LATCH_FORCE[1] - LATCH_FORCE[0])

    def script(self) -> Iterator[np.ndarray]:
        task: LidPress = self.env.task
        above = yield from self.approach_from_above(self.env.data.xpos[task.lid], task.lid_top(self.env.data))
        yield from self._presses(above)

    def resume(self) -> Iterator[np.ndarray]:
        """Taken over from a policy (`take_over`, usually at the pads' first reading): take the lid on to its
        stop from the measured palm, its x and y kept, press by touch and let go; retry as the script does."""
        task: LidPress = self.env.task
        d = self.env.data
        lid = d.xpos[task.lid]
        above = np.array([lid[0] - 0.01, lid[1], task.lid_top(d) + 0.06])
        yield from self._presses(above, start=self.pose["right"][0].copy())

    def _presses(self, above: np.ndarray, start: np.ndarray | None = None) -> Iterator[np.ndarray]:
        """Up to ATTEMPTS presses from `above` (the first from `start` when given), until the lid latches."""
        task: LidPress = self.env.task
        d = self.env.data
        scale = 1.0
        for _attempt in range(ATTEMPTS):
            if start is None:
                touch = above.copy()
                touch[2] = task.lid_top(d) + 0.012
                yield from self.move(15, right=(touch, PALM_DOWN))
                pos = touch.copy()
            else:
                pos, start = start, None
            for _ in range(60):
                if d.qpos[task.qadr] < -LID_TRAVEL + ON_STOP:
                    break
                # Slower over the last few millimetres: the arm lags its command, and arriving fast would
                # slam the lid onto the stop.
                near = d.qpos[task.qadr] < -LID_TRAVEL + SLOW_ZONE
                pos[2] -= TRAVEL_STEP * (0.4 if near else 1.0)
                yield from self.move(1, right=(pos, PALM_DOWN))
            if self.blind is None:
                yield from self._press_by_touch(pos)
            else:
                yield from self._press_blind(pos, scale * self.blind["press_depth"])
            yield from self.hold(HOLD_STEPS)
            yield from self.move(15, right=(above, PALM_DOWN))
            yield from self.hold(4)
            if task.jammed or d.qpos[task.qadr] < -0.5 * LID_TRAVEL:  # the lid stayed down: latched
                break
            if self.blind is not None:
                scale *= self.blind["retry_scale"]
        yield from self.hold(60)

    def _press_by_touch(self, pos: np.ndarray) -> Iterator[np.ndarray]:
        """Press on past the stop until the pads read `target`, slowing down near it."""
        start = pos[2]
        while start - pos[2] < MAX_PRESS:
            force = hand_force(self.obs, "right")
            if force >= self.target:
                return
            pos[2] -= PRESS_SLOW if force > self.target - SLOW_WITHIN else PRESS_FAST
            yield from self.move(1, right=(pos, PALM_DOWN))

    def _press_blind(self, pos: np.ndarray, depth: float) -> Iterator[np.ndarray]:
        steps = max(2, int(np.ceil(depth / PRESS_FAST)))
        goal = pos.copy()
        goal[2] -= depth
        yield from self.move(steps, right=(goal, PALM_DOWN))
        pos[:] = goal
