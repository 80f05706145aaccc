"""The `probe_button` expert: press the sample's cap a fixed depth, read its force, press the matching button.

With touch, the pads' total force on the pressed sample tells its class (CLASS_FORCE's thresholds lie
between the classes' readings). Blind, the button is a fixed one (`button`, the class's index): what a
policy without touch can choose. The right hand does both: it probes the sample, then goes straight
from the read to the button; the left hand stays at rest.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import ClassVar

import numpy as np

from deco.sim.experts.base import PALM_DOWN, ScriptedExpert, ease_out, hand_force
from deco.sim.tasks.probe_button import BUTTON_DOWN, PROBE_DEPTH, ProbeButton

# Pad readings (N) between the classes' forces at the read (their geometric means): the pads read 0.22 / 1.33 /
# 4.4 N there (seeds 0-29).
CLASS_FORCE = (0.54, 2.42)
PROBE_STEP = 0.0008  # m per control step while pressing the sample
PRESS_STEP = 0.001  # m per control step while pressing a button
READ_STEPS = 1  # control steps held on the sample before reading it
# The first leg from the read: its control steps, the share of the way to the button it covers, its rise (m).
OFF_STEPS = 4
OFF_SHARE = 0.25
OFF_RISE = 0.03
TOUCH_ABOVE = 0.012  # palm site this far above a top face: just touching it


class ProbeButtonExpert(ScriptedExpert):
    blind_grid: ClassVar[dict[str, tuple[float, ...]]] = {"button": (0.0, 1.0, 2.0)}

    def script(self) -> Iterator[np.ndarray]:
        task: ProbeButton = self.env.task
        d = self.env.data
        sample = task.sample_top(d).copy()
        above_sample = yield from self.approach_from_above(sample, sample[2])
        touch = above_sample.copy()
        touch[2] = sample[2] + TOUCH_ABOVE
        yield from self.move(15, right=(touch, PALM_DOWN))
        pos = touch.copy()
        for _ in range(40):
            if task.probe_depth(d) >= PROBE_DEPTH:
                break
            pos[2] -= PROBE_STEP
            yield from self.move(1, right=(pos, PALM_DOWN))
        yield from self.hold(READ_STEPS)

        button = self._choose()
        top = task.button_top(d, button).copy()
        above = np.array([top[0] - 0.01, top[1], top[2] + 0.05])
        # Off at once towards the button, rising faster than it goes (the thumb clears the buttons on
        # the way): the frames after the read already show which button, so a policy that re-plans every
        # few steps carries on towards it instead of waiting on the sample.
        off = pos + OFF_SHARE * (above - pos)
        off[2] = pos[2] + OFF_RISE
        yield from self.move(OFF_STEPS, right=(off, PALM_DOWN), profile=ease_out)
        yield from self.move(14, right=(above, PALM_DOWN))
        press = above.copy()
        press[2] = top[2] + TOUCH_ABOVE
        yield from self.move(10, right=(press, PALM_DOWN))
        for _ in range(30):
            if task.button_depth(d, button) >= BUTTON_DOWN + 0.001:
                break
            press[2] -= PRESS_STEP
            yield from self.move(1, right=(press, PALM_DOWN))
        yield from self.hold(30)

    def _choose(self) -> int:
        """The button to press: by the pads' force on the sample, or the blind parameter's fixed one."""
        if self.blind is not None:
            return int(self.blind["button"])
        force = hand_force(self.obs, "right")
        return int(np.searchsorted(CLASS_FORCE, force))
