"""`lid_press`: press a spring-loaded lid down until its hidden latch engages, then let go.

Strongly tactile, like the lid phases of the paper's waste-disposal task. The lid travels down to a hard
stop; the latch inside the box engages only when the hand holds the lid on the stop, for a tenth of a
second, harder than a threshold that changes from episode to episode. At the stop the lid looks the same whatever the force, so the
cameras cannot tell whether the press was enough; the pads can. Released too early, the lid springs back
up and the press must be repeated.

Randomised: the box's position, the lid spring's stiffness and the latch threshold. Stages: the lid is
down on its stop, the latch has engaged, the hand has let go of the latched lid (success).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from deco.sim.expert import HAND_FLAT, PALM_DOWN, ScriptedExpert, hand_force
from deco.sim.robot import WORLD_COLLISION, fmt_vec
from deco.sim.tasks.base import Task, TaskStatus, body_id, joint_id, subtree_bodies, touching

if TYPE_CHECKING:
    from deco.sim.env import DecoSimEnv

HOUSING_HALF = (0.07, 0.07, 0.03)
LID_HALF = (0.065, 0.065, 0.006)
LID_TRAVEL = 0.015  # from the top rest position down to the stop
BOX_X, BOX_Y = (0.25, 0.36), (-0.21, -0.03)
SPRING_STIFFNESS = (250.0, 400.0)  # N/m, randomised per episode
SPRING_PRELOAD = 0.02  # m of spring compression at the rest position
LATCH_FORCE = (4.0, 8.0)  # N on the stop (beyond the spring) that engages the latch, per episode
LATCH_STEPS = 3  # control steps the force must be held: a slam's brief peak does not engage the latch
RELEASE_CLEARANCE = 0.03  # the palm must be this far above the lid, not touching it, to count as let go


class LidPress(Task):
    name = "lid_press"
    task_index = 1
    max_steps = 200
    stages = ("lid_down", "latched", "released")
    description = "press the lid until the latch clicks, then let go"

    def bodies_xml(self) -> str:
        hz = HOUSING_HALF[2]
        lid_z = 2 * hz + LID_HALF[2] + LID_TRAVEL
        return f"""
    <body name="lid_box" pos="0.3 -0.12 0">
      <geom name="housing" type="box" pos="0 0 {hz}" size="{fmt_vec(HOUSING_HALF)}" rgba="0.25 0.5 0.3 1"
            {WORLD_COLLISION}/>
      <body name="lid" pos="0 0 {lid_z:.6g}">
        <joint name="lid" type="slide" axis="0 0 1" range="{-LID_TRAVEL} 0" stiffness="300"
               springref="{SPRING_PRELOAD}" damping="3" armature="0.01"/>
        <geom name="lid" type="box" size="{fmt_vec(LID_HALF)}" rgba="0.8 0.75 0.3 1" mass="0.1"
              friction="1.0 0.01 0.001" {WORLD_COLLISION}/>
      </body>
    </body>"""

    def extra_xml(self) -> str:
        # The housing is welded to the world, so MuJoCo's parent-child filter does not apply: without
        # this the lid would rest on the housing and the stop (the joint limit) would feel nothing.
        return '<contact><exclude body1="lid_box" body2="lid"/></contact>'

    def bind(self, model: mujoco.MjModel) -> None:
        self.box = body_id(model, "lid_box")
        self.lid = body_id(model, "lid")
        self.joint = joint_id(model, "lid")
        self.qadr = model.jnt_qposadr[self.joint]
        self.range = model.jnt_range[self.joint].copy()
        self.hand = subtree_bodies(model, body_id(model, "right_hand"))
        self.palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "right_palm")

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        model.body_pos[self.box] = [rng.uniform(*BOX_X), rng.uniform(*BOX_Y), 0.0]
        model.jnt_stiffness[self.joint] = rng.uniform(*SPRING_STIFFNESS)
        model.jnt_range[self.joint] = self.range
        self.latch_force = float(rng.uniform(*LATCH_FORCE))
        self.latched = False
        self.peak_force = 0.0
        self._pressed_steps = 0

    def stop_force(self, data: mujoco.MjData) -> float:
        """Force (N) the lid's stop takes now: how hard the lid is pressed beyond its spring."""
        n = data.nefc
        mask = (data.efc_type[:n] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT) & (
            data.efc_id[:n] == self.joint
        )
        return float(data.efc_force[:n][mask].sum())

    def after_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if self.latched:
            return
        force = self.stop_force(data)
        self.peak_force = max(self.peak_force, force)
        pressed = data.qpos[self.qadr] < -LID_TRAVEL + 0.002 and force >= self.latch_force
        self._pressed_steps = self._pressed_steps + 1 if pressed else 0
        if self._pressed_steps >= LATCH_STEPS:
            self.latched = True
            # The latch holds the lid at its stop: raise the joint's lower limit to just under it.
            model.jnt_range[self.joint] = [-LID_TRAVEL, -LID_TRAVEL + 0.001]

    def lid_top(self, data: mujoco.MjData) -> float:
        return float(data.xpos[self.lid][2] + LID_HALF[2])

    def evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskStatus:
        down = data.qpos[self.qadr] < -LID_TRAVEL + 0.002
        clear = data.site_xpos[self.palm][2] > self.lid_top(data) + RELEASE_CLEARANCE and not touching(
            model, data, {self.lid}, self.hand
        )
        success = self.latched and clear
        stage = 3 if success else 2 if self.latched else 1 if down else 0
        return TaskStatus(success=success, stage=stage)

    def make_expert(self, env: DecoSimEnv) -> ScriptedExpert:
        return LidPressExpert(env)


class LidPressExpert(ScriptedExpert):
    """Palm down over the lid, then press in small steps until the pads feel `target_force`; let go.

    The decision to stop pressing is taken on touch alone. If the lid springs back after the release
    (the latch did not engage), the expert presses again, harder.
    """

    target_force = 24.0  # N on the pads: above the spring at the stop plus the largest latch threshold
    press_step = 0.0015  # m per control step once in contact

    def script(self) -> Iterator[np.ndarray]:
        task: LidPress = self.env.task
        d = self.env.data
        centre = d.xpos[task.lid].copy()
        centre[0] -= 0.01  # the palm's centre a little behind the lid's: the fingers stay on the lid
        above = centre.copy()
        above[2] = task.lid_top(d) + 0.06
        start = self.pose["right"][0]
        yield from self.move(
            10, right=(np.array([start[0], start[1], above[2]]), PALM_DOWN), right_hand=HAND_FLAT
        )
        yield from self.move(20, right=(above, PALM_DOWN))
        target = self.target_force
        for _attempt in range(3):
            touch = above.copy()
            touch[2] = task.lid_top(d) + 0.012
            yield from self.move(15, right=(touch, PALM_DOWN))
            pos = touch.copy()
            held = 0
            for _ in range(60):  # press until the pads have felt the target force for a few steps
                if hand_force(self.obs, "right") >= target:
                    held += 1
                    if held >= 4:
                        break
                else:
                    pos[2] -= self.press_step
                yield from self.move(1, right=(pos, PALM_DOWN))
            yield from self.move(15, right=(above, PALM_DOWN))
            yield from self.hold(4)
            if d.qpos[task.qadr] < -0.5 * 0.015:  # the lid stayed down: latched
                break
            target *= 1.25
        yield from self.hold(60)
