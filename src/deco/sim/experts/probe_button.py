"""The `probe_button` expert: press the sample's cap a fixed depth, read its force, press the matching button.

With touch, the pads' total force on the pressed sample tells its class (CLASS_FORCE's thresholds lie
between the classes' readings). Blind, the button is a fixed one (`button`, the class's index): what a
policy without touch can choose. The right hand holds the sample down until the episode ends.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import ClassVar

import numpy as np

from deco.sim.experts.base import HAND_FLAT, PALM_DOWN, ScriptedExpert, ease_out, hand_force
from deco.sim.tasks.probe_button import BUTTON_DOWN, BUTTON_SPACING, PROBE_DEPTH, ProbeButton

# Pad readings (N) between the classes' forces at the read (their geometric means): the pads read 0.22 / 1.33 /
# 5.4 N there (seeds 0-29).
CLASS_FORCE = (0.54, 2.68)
PROBE_STEP = 0.0008  # m per control step while pressing the sample
PRESS_STEP = 0.001  # m per control step while pressing a button
READ_STEPS = 1  # control steps held on the sample before reading it
WAIT_BEHIND = 0.1  # m behind the button row where the left hand waits while the right probes
# How far along the row (m, either way from its middle) the left hand's wait is drawn, per episode: from
# wherever it waits, the read alone tells the demonstrations' left hand where to go. Until 5985599 it waited
# behind the middle button every time; a learned left hand that set off before the read (traced at d3e0bef,
# the logbook) was then in a place no demonstration had read from.
WAIT_ALONG = BUTTON_SPACING
TOUCH_ABOVE = 0.012  # palm site this far above a top face: just touching it


class ProbeButtonExpert(ScriptedExpert):
    blind_grid: ClassVar[dict[str, tuple[float, ...]]] = {"button": (0.0, 1.0, 2.0)}

    def script(self) -> Iterator[np.ndarray]:
        task: ProbeButton = self.env.task
        d = self.env.data
        sample = task.sample_top(d).copy()
        middle = task.button_top(d, 1).copy()
        right_above = np.array([sample[0] - 0.01, sample[1], sample[2] + 0.06])
        along = self.scene_rng(("sample_x", "sample_y", "row_x", "row_y")).uniform(-WAIT_ALONG, WAIT_ALONG)
        wait = np.array([middle[0] - WAIT_BEHIND, middle[1] + along, middle[2] + 0.06])
        lift = {}
        for side, goal in (("left", wait), ("right", right_above)):
            start = self.pose[side][0]
            lift[side] = (np.array([start[0], start[1], goal[2]]), PALM_DOWN)
        yield from self.move(10, **lift, left_hand=HAND_FLAT, right_hand=HAND_FLAT)
        yield from self.move(20, left=(wait, PALM_DOWN), right=(right_above, PALM_DOWN))

        touch = right_above.copy()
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
        # Off at full speed: the frame after the read already shows which button, so a policy that
        # re-plans every few steps carries on towards it instead of waiting at the row.
        yield from self.move(18, left=(above, PALM_DOWN), profile=ease_out)
        press = above.copy()
        press[2] = top[2] + TOUCH_ABOVE
        yield from self.move(10, left=(press, PALM_DOWN))
        for _ in range(30):
            if task.button_depth(d, button) >= BUTTON_DOWN + 0.001:
                break
            press[2] -= PRESS_STEP
            yield from self.move(1, left=(press, PALM_DOWN))
        yield from self.hold(30)

    def _choose(self) -> int:
        """The button to press: by the pads' force on the sample, or the blind parameter's fixed one."""
        if self.blind is not None:
            return int(self.blind["button"])
        force = hand_force(self.obs, "right")
        return int(np.searchsorted(CLASS_FORCE, force))
