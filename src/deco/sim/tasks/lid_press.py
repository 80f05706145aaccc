"""`lid_press`: press a spring-loaded lid down past its stop just hard enough for the hidden latch, then let go.

Strongly tactile, like the lid phases of the paper's waste-disposal task. How far to press is hidden in
each episode and only the pads reveal when it is enough:

- the lid travels down against its spring (the same in every episode) to a stop, and the stop is sprung:
  pressed on past it, the lid goes on down while the stop pushes back with a stiffness that changes from
  episode to episode over a 32-fold range (log-uniform, STOP_STIFFNESS). The latch engages when the
  hand presses the lid at or past its stop with a total force inside LATCH_FORCE for a few control steps,
  the same force in every episode: the pads read it directly, in the current frame, while how deep
  the lid must go for it depends on the hidden stiffness;
- pressed past the band (for a couple of control steps), latched or not, the latch's pawl jams: the
  episode fails ("jammed"), so "always press hard" fails;
- every lid looks the same, and a latched lid looks exactly like a pressed one: the latch makes no
  visible change while the hand is on the lid. The cameras see how deep the lid is, which says nothing
  of the force without the stiffness; the joint encoders say where the arm is, not how hard it pushes
  (the position servo deflects by a few milliradians under these loads, and a policy observes the
  measured positions, not the commands they lag behind). The blind expert (deco.sim.experts.blind)
  reads neither the pads nor that deflection.

The sprung stop makes the band forgiving in time: at the expert's pressing speed the force crosses it in
four or more control steps on the stiffest stop and in tens on the softest, time for a policy that
executes a few actions of each chunk to feel the force and stop. (An earlier version put the band at a
fraction of a spring that changed per episode, on a hard stop: the pads could tell the spring only from the
slope of force against travel on the way down, which a policy that sees one frame cannot hold, and the
force crossed the band in one or two control steps.)

Released without the latch, the lid springs back up (visible) and may be pressed again. Randomised: the
box's position, the stop's stiffness. Stages: the lid is down on its stop, the latch has engaged, the hand
has let go of the latched lid (success).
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
    robot_bodies,
    subtree_bodies,
    touching,
)

HOUSING_HALF = (0.07, 0.07, 0.015)
LID_HALF = (0.065, 0.065, 0.006)
LID_TRAVEL = 0.015  # from the top rest position down to the stop
PAST_STOP = 0.03  # m the sprung stop gives at most (a hard bottom), the lid still above the housing
BOX_X, BOX_Y = (0.25, 0.36), (-0.21, -0.03)
SPRING_STIFFNESS = 150.0  # N/m of the lid's spring: 1.5 N at rest, 3.75 N on the stop
SPRING_PRELOAD = 0.01  # m of spring compression at the rest position
STOP_STIFFNESS = (200.0, 6400.0)  # N/m of the sprung stop, log-uniform per episode (32x)
LATCH_FORCE = (8.0, 10.0)  # N of total press on the lid, at or past its stop, that engages the latch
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
        # The lid rides on a plunger above the housing, high enough that pressed to the hard bottom it
        # stays clear of it (the hand touches the lid alone).
        gap = LID_TRAVEL + PAST_STOP + 0.005
        lid_z = 2 * hz + gap + LID_HALF[2]
        return f"""
    <body name="lid_box" pos="0.3 -0.12 0">
      <geom name="housing" type="box" pos="0 0 {hz}" size="{fmt_vec(HOUSING_HALF)}" rgba="0.25 0.5 0.3 1"
            {WORLD_COLLISION}/>
      <geom name="plunger" type="box" pos="0 0 {2 * hz + gap / 2:.6g}" size="0.025 0.025 {gap / 2:.6g}"
            rgba="0.3 0.3 0.32 1" contype="0" conaffinity="0"/>
      <body name="lid" pos="0 0 {lid_z:.6g}">
        <joint name="lid" type="slide" axis="0 0 1" range="{-LID_TRAVEL - PAST_STOP:.6g} 0"
               stiffness="{SPRING_STIFFNESS:g}"
               springref="{SPRING_PRELOAD}" damping="3" armature="0.01" solreflimit="0.004 1"/>
        <geom name="lid" type="box" size="{fmt_vec(LID_HALF)}" rgba="0.8 0.75 0.3 1" mass="0.1"
              friction="1.0 0.01 0.001" {WORLD_COLLISION}/>
      </body>
    </body>"""

    def extra_xml(self) -> str:
        # The housing is welded to the world, so MuJoCo's parent-child filter does not apply: without the
        # exclusion the lid would rest on the housing. The lid's travel is its joint: the rest is the
        # range's upper end, the hard bottom its lower end. The sprung stop is a tendon spring with a dead
        # band: no force above the stop, the episode's stiffness (set in `reset`) below it.
        return f"""
  <contact><exclude body1="lid_box" body2="lid"/></contact>
  <tendon>
    <fixed name="lid_stop" stiffness="{STOP_STIFFNESS[0]:g}" springlength="{-LID_TRAVEL:g} 1"><joint joint="lid" coef="1"/></fixed>
  </tendon>"""

    def bind(self, model: mujoco.MjModel) -> None:
        self.box = body_id(model, "lid_box")
        self.lid = body_id(model, "lid")
        self.joint = joint_id(model, "lid")
        self.qadr = model.jnt_qposadr[self.joint]
        self.range = model.jnt_range[self.joint].copy()
        self.stop = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, "lid_stop")
        self.hand = subtree_bodies(model, body_id(model, "right_hand"))
        self.robot = robot_bodies(model)
        self.palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "right_palm")

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        model.jnt_range[self.joint] = self.range
        place_clear(model, data, rng, self.box, BOX_X, BOX_Y, self.robot)
        self.stop_stiffness = float(np.exp(rng.uniform(*np.log(STOP_STIFFNESS))))
        model.tendon_stiffness[self.stop] = self.stop_stiffness
        self.latched = False
        self.jammed = False
        self.peak_force = 0.0
        self.deepest = 0.0
        self._in_band = 0
        self._over = 0

    def drawn(self, model: mujoco.MjModel) -> dict[str, float]:
        x, y = model.body_pos[self.box][:2]
        return {"box_x": float(x), "box_y": float(y), "stop_stiffness": self.stop_stiffness}

    def depth_past_stop(self, data: mujoco.MjData) -> float:
        return max(0.0, float(-data.qpos[self.qadr]) - LID_TRAVEL)

    def stop_force(self, data: mujoco.MjData) -> float:
        """Force (N) the sprung stop and the hard bottom take now (0 above the stop)."""
        bottom = lower_limit_force(data, self.joint, self.qadr, -LID_TRAVEL - PAST_STOP)
        return self.stop_stiffness * self.depth_past_stop(data) + bottom

    def lid_force(self, data: mujoco.MjData) -> float:
        """Total force (N) the lid pushes back with now: its spring's and its stop's (what the pads read)."""
        spring = SPRING_STIFFNESS * (SPRING_PRELOAD - float(data.qpos[self.qadr]))
        return spring + self.stop_force(data)

    def press_force(self, data: mujoco.MjData) -> float:
        """The lid's force when it is at or past its stop, 0 above it: what the latch responds to."""
        return self.lid_force(data) if self.lid_down(data) else 0.0

    def lid_down(self, data: mujoco.MjData) -> bool:
        return bool(data.qpos[self.qadr] < -LID_TRAVEL + AT_STOP)

    def measures(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, float]:
        # A policy that feels the band presses deeper on a softer stop; one that cannot, as deep on any.
        return {"deepest_past_stop": self.deepest, "peak_press_force": self.peak_force}

    def after_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if self.jammed:
            return
        self.deepest = max(self.deepest, self.depth_past_stop(data))
        force = self.press_force(data)
        self.peak_force = max(self.peak_force, force)
        lo, hi = LATCH_FORCE
        self._over = self._over + 1 if force > hi else 0
        if self._over >= JAM_STEPS:
            self.jammed = True
            return
        self._in_band = self._in_band + 1 if lo <= force <= hi else 0
        if not self.latched and self._in_band >= LATCH_STEPS:
            self.latched = True
            # The latch holds the lid down at its stop: the joint's upper limit drops to just above it.
            model.jnt_range[self.joint] = [self.range[0], -LID_TRAVEL + 0.001]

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
