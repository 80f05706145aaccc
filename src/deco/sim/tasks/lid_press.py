"""`lid_press`: press a spring-loaded lid onto its stop just hard enough for the hidden latch, then let go.

Strongly tactile, like the lid phases of the paper's waste-disposal task. How hard to press is hidden in
each episode and only the pads reveal it:

- the lid's spring stiffness changes from episode to episode over an eightfold range (log-uniform), and
  the latch is matched to its spring: it engages only when the lid is held on its stop with a force
  beyond the spring within a band, LATCH_BAND times the spring's force at the stop, for a few steps;
- pressed past the band (for a couple of control steps), latched or not, the latch's pawl jams: the
  episode fails ("jammed"), so "always press hard" fails;
- every lid looks the same, and a latched lid looks exactly like a pressed one: the latch makes no
  visible change while the hand is on the lid. The pads feel the spring on the way down (a stiff lid
  pushes back harder), so a touch policy knows how hard to press before it reaches the stop. A camera
  does not, and the joint encoders say where the arm is, not how hard it pushes: the position servo
  deflects by a few milliradians under these loads (0.003-0.008 rad at 5-35 N), and a policy observes
  the measured positions, not the commands they lag behind. The blind expert (deco.sim.experts.blind)
  reads neither the pads nor that deflection.

Released without the latch, the lid springs back up (visible) and may be pressed again. Randomised: the
box's position, the spring's stiffness. Stages: the lid is down on its stop, the latch has engaged, the
hand has let go of the latched lid (success).
"""

from __future__ import annotations

import mujoco
import numpy as np

from deco.sim.robot import WORLD_COLLISION, fmt_vec
from deco.sim.tasks.base import (
    Task,
    TaskStatus,
    body_id,
    joint_id,
    lower_limit_force,
    place_clear,
    subtree_bodies,
    touching,
)

HOUSING_HALF = (0.07, 0.07, 0.03)
LID_HALF = (0.065, 0.065, 0.006)
LID_TRAVEL = 0.015  # from the top rest position down to the stop
BOX_X, BOX_Y = (0.25, 0.36), (-0.21, -0.03)
SPRING_STIFFNESS = (120.0, 960.0)  # N/m, log-uniform per episode: 3 N to 24 N on the stop
SPRING_PRELOAD = 0.01  # m of spring compression at the rest position
LATCH_BAND = (0.35, 0.6)  # force on the stop that engages the latch, in units of the spring's force there
LATCH_STEPS = 3  # control steps the force must stay in the band: a slam's brief peak does not engage it
JAM_STEPS = 2  # control steps above the band that jam the latch
RELEASE_CLEARANCE = 0.03  # the palm must be this far above the lid, not touching it, to count as let go
AT_STOP = 0.002  # the lid counts as down within this distance of its stop


class LidPress(Task):
    name = "lid_press"
    task_index = 1
    max_steps = 200
    stages = ("lid_down", "latched", "released")
    description = "press the lid just hard enough for its latch to click, then let go"
    touch = "strong"

    def bodies_xml(self) -> str:
        hz = HOUSING_HALF[2]
        lid_z = 2 * hz + LID_HALF[2] + LID_TRAVEL
        return f"""
    <body name="lid_box" pos="0.3 -0.12 0">
      <geom name="housing" type="box" pos="0 0 {hz}" size="{fmt_vec(HOUSING_HALF)}" rgba="0.25 0.5 0.3 1"
            {WORLD_COLLISION}/>
      <body name="lid" pos="0 0 {lid_z:.6g}">
        <joint name="lid" type="slide" axis="0 0 1" range="{-LID_TRAVEL} 0" stiffness="300"
               springref="{SPRING_PRELOAD}" damping="3" armature="0.01" solreflimit="0.004 1"/>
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
        self.robot = subtree_bodies(model, body_id(model, "right_hand")) | subtree_bodies(
            model, body_id(model, "left_hand")
        )
        self.palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "right_palm")

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        model.jnt_range[self.joint] = self.range
        place_clear(model, data, rng, self.box, BOX_X, BOX_Y, self.robot)
        stiffness = float(np.exp(rng.uniform(*np.log(SPRING_STIFFNESS))))
        model.jnt_stiffness[self.joint] = stiffness
        self.spring_force = stiffness * (SPRING_PRELOAD + LID_TRAVEL)  # N on the stop from the spring alone
        self.band = (LATCH_BAND[0] * self.spring_force, LATCH_BAND[1] * self.spring_force)
        self.latched = False
        self.jammed = False
        self.peak_force = 0.0
        self._in_band = 0
        self._over = 0

    def stop_force(self, data: mujoco.MjData) -> float:
        """Force (N) the lid's stop takes now: how hard the lid is pressed beyond its spring."""
        return lower_limit_force(data, self.joint, self.qadr, -LID_TRAVEL)

    def lid_down(self, data: mujoco.MjData) -> bool:
        return bool(data.qpos[self.qadr] < -LID_TRAVEL + AT_STOP)

    def after_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if self.jammed:
            return
        force = self.stop_force(data)
        self.peak_force = max(self.peak_force, force)
        lo, hi = self.band
        self._over = self._over + 1 if force > hi else 0
        if self._over >= JAM_STEPS:
            self.jammed = True
            return
        self._in_band = self._in_band + 1 if lo <= force <= hi else 0
        if not self.latched and self._in_band >= LATCH_STEPS:
            self.latched = True
            # The latch holds the lid at its stop: raise the joint's lower limit to just under it.
            model.jnt_range[self.joint] = [-LID_TRAVEL, -LID_TRAVEL + 0.001]

    def lid_top(self, data: mujoco.MjData) -> float:
        return float(data.xpos[self.lid][2] + LID_HALF[2])

    def evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskStatus:
        down = self.lid_down(data)
        clear = data.site_xpos[self.palm][2] > self.lid_top(data) + RELEASE_CLEARANCE and not touching(
            model, data, {self.lid}, self.hand
        )
        success = self.latched and clear and not self.jammed
        stage = 3 if success else 2 if self.latched else 1 if down else 0
        return TaskStatus(
            success=success,
            stage=stage,
            failure="jammed" if self.jammed else None,
            conditions=(down, self.latched, success),
        )
