"""The `lid_press` expert: feel the spring on the way down, press just into the latch's band, let go.

With touch, the pads' force while the lid travels down is the spring's force, which grows linearly with
the compression; a fit of the two gives the spring's force at the stop, and with it the latch's band. The
expert then presses until the pads feel the middle of the band, holds, and lets go. If the lid springs
back up (visible), it presses again a little harder.

Blind, the press beyond the stop is a fixed depth (`press_depth`, m), scaled by `retry_scale` on each
retry: what a policy without touch can choose.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import ClassVar

import numpy as np

from deco.sim.experts.base import PALM_DOWN, ScriptedExpert, hand_force
from deco.sim.tasks.lid_press import LATCH_BAND, LID_TRAVEL, SPRING_PRELOAD, LidPress

TRAVEL_STEP = 0.0008  # m per control step while the lid travels to its stop
ON_STOP = 0.0003  # the lid is on its stop within this distance
SLOW_ZONE = 0.004  # m above the stop where the travel slows down
PRESS_GAIN = 1e-4  # m per newton of force error per control step, while pressing into the band
PRESS_MAX_STEP = 0.0005  # m per control step at most, while pressing
PRESS_STEPS = 25  # control steps of force control on the stop
HOLD_STEPS = 6  # control steps on the band before letting go
ATTEMPTS = 3


class LidPressExpert(ScriptedExpert):
    blind_grid: ClassVar[dict[str, tuple[float, ...]]] = {
        "press_depth": (0.0005, 0.001, 0.0015, 0.002, 0.003, 0.004, 0.006),
        "retry_scale": (1.0, 1.5, 2.0),
    }
    target = 0.5 * (LATCH_BAND[0] + LATCH_BAND[1])  # aim at the middle of the band

    def script(self) -> Iterator[np.ndarray]:
        task: LidPress = self.env.task
        d = self.env.data
        above = yield from self.approach_from_above(d.xpos[task.lid], task.lid_top(d))
        scale = 1.0
        for _attempt in range(ATTEMPTS):
            touch = above.copy()
            touch[2] = task.lid_top(d) + 0.012
            yield from self.move(15, right=(touch, PALM_DOWN))
            pos = touch.copy()
            felt: list[tuple[float, float]] = []  # (spring compression, pad force) on the way down
            for _ in range(60):
                if d.qpos[task.qadr] < -LID_TRAVEL + ON_STOP:
                    break
                # Slower over the last few millimetres: the arm lags its command, and arriving fast would
                # slam the lid onto the stop.
                near = d.qpos[task.qadr] < -LID_TRAVEL + SLOW_ZONE
                pos[2] -= TRAVEL_STEP * (0.4 if near else 1.0)
                yield from self.move(1, right=(pos, PALM_DOWN))
                if self.blind is None and d.qpos[task.qadr] > -LID_TRAVEL + ON_STOP:
                    felt.append((SPRING_PRELOAD - float(d.qpos[task.qadr]), hand_force(self.obs, "right")))
            if self.blind is None:
                yield from self._press_by_touch(pos, felt, scale)
            else:
                yield from self._press_blind(pos, scale * self.blind["press_depth"])
            yield from self.hold(HOLD_STEPS)
            yield from self.move(15, right=(above, PALM_DOWN))
            yield from self.hold(4)
            if task.jammed or d.qpos[task.qadr] < -0.5 * LID_TRAVEL:  # the lid stayed down: latched
                break
            scale *= 1.1 if self.blind is None else self.blind["retry_scale"]
        yield from self.hold(60)

    def _press_by_touch(self, pos: np.ndarray, felt: list[tuple[float, float]], scale: float):
        """Hold the pads on the spring's force at the stop plus the band's middle (force control)."""
        at_stop, spring = spring_at_stop(felt)
        goal = at_stop + spring * min(self.target * scale, 0.95 * LATCH_BAND[1])
        for _ in range(PRESS_STEPS):
            error = goal - hand_force(self.obs, "right")
            pos[2] -= float(np.clip(PRESS_GAIN * error, -PRESS_MAX_STEP, PRESS_MAX_STEP))
            yield from self.move(1, right=(pos, PALM_DOWN))

    def _press_blind(self, pos: np.ndarray, depth: float):
        steps = max(2, int(np.ceil(depth / PRESS_MAX_STEP)))
        goal = pos.copy()
        goal[2] -= depth
        yield from self.move(steps, right=(goal, PALM_DOWN))
        pos[:] = goal


def spring_at_stop(felt: list[tuple[float, float]]) -> tuple[float, float]:
    """From (compression, pad force) samples on the way down: the pads' reading at the stop and the
    spring's force there. The pads read the force's changes faithfully but not all of a light load (part
    of it rests on the fingers' unsensed links), so the spring is judged from the slope of a line fit."""
    samples = np.array([(c, f) for c, f in felt if f > 0], dtype=np.float64).reshape(-1, 2)
    if len(samples) < 4:
        raise RuntimeError("the pads felt too little of the lid's travel to judge its spring")
    slope, offset = np.polyfit(samples[:, 0], samples[:, 1], 1)
    full = SPRING_PRELOAD + LID_TRAVEL
    return float(offset + slope * full), float(max(slope, 0.0) * full)
