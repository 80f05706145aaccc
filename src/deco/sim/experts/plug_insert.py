"""The `plug_insert` expert: push the plug down in small steps, stop when the pads feel it seat.

With touch, the force while the plug slides is its friction; when the force rises clearly above that,
the plug is pressing its sprung seat: the expert backs off a little, holds, and lets go. Blind, the push is a fixed
depth below the first touch (`push_depth`, m): what a policy without touch can choose.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import ClassVar

import numpy as np

from deco.sim.experts.base import PALM_DOWN, ScriptedExpert, hand_force
from deco.sim.tasks.plug_insert import PlugInsert

PUSH_STEP = 0.0004  # m per control step while pushing: 0.8 N per step more once on the seat
SEAT_RISE = 2.0  # N above the sliding force that means "on the seat"
MAX_PUSH = 0.05  # m below the first touch at most


class PlugInsertExpert(ScriptedExpert):
    blind_grid: ClassVar[dict[str, tuple[float, ...]]] = {
        # below the first touch, which is 12 mm above the cap: 12 mm .. 46 mm in 2 mm steps
        "push_depth": tuple(round(0.012 + 0.002 * i, 3) for i in range(18)),
    }

    def script(self) -> Iterator[np.ndarray]:
        task: PlugInsert = self.env.task
        d = self.env.data
        above = yield from self.approach_from_above(d.xpos[task.plug], task.cap_top(d))
        touch = above.copy()
        touch[2] = task.cap_top(d) + 0.012
        yield from self.move(15, right=(touch, PALM_DOWN))
        pos = touch.copy()
        if self.blind is None:
            yield from self._push_by_touch(pos)
        else:
            goal = pos.copy()
            goal[2] -= self.blind["push_depth"]
            steps = max(2, int(np.ceil(self.blind["push_depth"] / PUSH_STEP)))
            yield from self.move(steps, right=(goal, PALM_DOWN))
        yield from self.hold(3)
        yield from self.move(15, right=(above, PALM_DOWN))
        yield from self.hold(60)

    def _push_by_touch(self, pos: np.ndarray) -> Iterator[np.ndarray]:
        sliding: list[float] = []
        start = pos[2]
        while start - pos[2] < MAX_PUSH:
            pos[2] -= PUSH_STEP
            yield from self.move(1, right=(pos, PALM_DOWN))
            force = hand_force(self.obs, "right")
            if force <= 0.0:
                continue  # not yet on the cap
            if len(sliding) >= 3 and force > float(np.median(sliding[-8:])) + SEAT_RISE:
                pos[2] += 2 * PUSH_STEP  # on the seat: ease off
                yield from self.move(2, right=(pos, PALM_DOWN))
                return
            sliding.append(force)
