"""`plug_insert`: push a plug down into its socket until it seats, without forcing it past its seat.

Strongly tactile, in the spirit of the paper's assembly tasks: the final seating happens inside an opaque
socket and is felt, not seen. The plug stands in the socket's mouth, always sticking out by the same
height; how deep its seat lies is hidden and changes from episode to episode (SEAT_DEPTH), and so does
the friction it slides with. The seat is a sprung contact (SEAT_STIFFNESS): pushed onto it, the plug goes
on moving down at the same speed, so neither the cameras nor the arm's joints see the moment, but the
pads feel the force rise steadily above the sliding friction; that is the moment to stop. Pushed on past
it until the seat takes more than BREAK_FORCE for a couple of control steps, the plug's pins break and the
episode fails ("broken"); so do they at once when a blow drives the plug IMPACT_FORCE's depth past its seat
within one control step (a slam that springs back before the next step is no gentler on the pins), or
whenever it moves down on its seat faster than SLAM_SPEED (a hammer blow, however shallow); stopped short,
the plug is not seated.

The bore's friction is dry friction, the same at every sliding speed: MuJoCo's `frictionloss` with its
constraint made as stiff as the timestep allows (FRICTION_SOLREF), so the pads read the friction drawn per
episode (FRICTION, 0.5-1.0 N) while the plug slides, at the expert's 0.4 mm per control step as at a
policy's 1.6, and more than SEAT_LEVEL (2 N) only once the seat pushes back (`benchmarks/pad_levels.py`).
One frame of touch tells sliding from seated at any speed, which is what a policy that reads one frame
needs. (Until this design the constraint kept MuJoCo's default softness: below its limit the bore resisted
in proportion to the speed, about 0.9 N at 0.4 mm per step and 2.4-3.3 N at 1.6, so a policy faster than
its demonstrations felt "seated" while the plug still slid, and only the expert, which compared with the
sliding force it had read, could tell.)

The spring makes the seat forgiving in time, not in depth: at the expert's push speed the force takes
about ten control steps from the seat to the break, so a policy that reacts to touch within a few
steps (one action chunk's executed part) can stop in time; a push of fixed depth fits only the episodes
whose seat lies within the few millimetres before it.

Randomised: the socket's position, the seat's depth, the sliding friction. Stages: the plug has been
pushed in (by a few millimetres), the plug is seated, the hand has let go of the seated plug (success).
"""

from __future__ import annotations

import mujoco
import numpy as np

from deco.sim.robot import WORLD_COLLISION, fmt_vec
from deco.sim.tasks.base import (
    Task,
    TaskStatus,
    body_id,
    contact_force,
    joint_id,
    place_clear,
    robot_bodies,
    subtree_bodies,
    touching,
)

SOCKET_HALF = (0.05, 0.05, 0.02)
PLUG_HALF = (0.018, 0.018, 0.02)  # the plug's shank, inside the socket
CAP_HALF = (0.04, 0.04, 0.006)  # the plug's cap, pressed by the palm
PROTRUSION = 0.035  # the cap's underside starts this far above the socket's top
SOCKET_X, SOCKET_Y = (0.25, 0.34), (-0.20, -0.05)
SEAT_DEPTH = (0.004, 0.026)  # m the plug travels before it seats, uniform per episode
SEAT_STIFFNESS = 2000.0  # N/m of the sprung seat: 1 N per 0.5 mm pushed past it
BOTTOM = 0.034  # m of travel where the cap would meet the socket's top (a hard stop)
FRICTION = (0.5, 1.0)  # N of sliding friction, uniform per episode
# The friction constraint's time constant (s) and damping ratio: twice the timestep, the stiffest MuJoCo
# accepts, so the bore resists with its full friction at any sliding speed (the default 0.02 s made it
# resist in proportion to the speed below that).
FRICTION_SOLREF = (0.0045, 1.0)
# N the pads read on the plug above which it is on its seat: above the most the bore resists sliding
# (FRICTION[1]), 0.5-0.75 mm past the seat, where the pins break 4 mm past it.
SEAT_LEVEL = 2.0
BREAK_FORCE = 8.0  # N on the seat that breaks the pins: 4 mm past the seat
BREAK_STEPS = 2
# N on the seat at the end of one control step that breaks the pins at once: 6 mm past the seat. Without it a
# blow that leaves the plug 6-11 mm past its seat and springs back before the next step broke nothing (found
# in a diffusion policy's evaluation at 493a149: 30 of its 75 successes were such blows, its palm meeting the
# cap at 22 mm per control step in the median).
IMPACT_FORCE = 12.0
# m/s at which the plug may move down while on its seat (its spring compressed): faster, the pins meet their
# contacts in a slam and break, however soon the plug springs back. About 6.7 mm per 30 Hz control step: the
# touch expert's push meets the seat at 0.014 m/s, at 0.05-0.06 pushed at 1.6 mm per step and at most 0.18 at
# 5 mm per step (and still stops in time); a 36 mm hammer blow strikes it at 0.31 in the median, up to 0.56
# (measured on seeds 200-219 with the limit lifted). Without it a blow whose depth the sprung seat
# stopped near the seat seated the plug without touch: the touch-blind expert's best (a 36 mm blow) and a
# diffusion policy both reached 55 of 100 (at 31c6580).
SLAM_SPEED = 0.2
SEAT_TOLERANCE = 0.001  # the plug counts as seated within this distance of its seat
PUSHED = 0.003  # the plug counts as pushed in past this travel
RELEASE_CLEARANCE = 0.03
# A touch-down: the hand presses the plug with more than this after a control step that ended with no
# contact between them at all (a resting palm's contact flickers at a few mN; the expert's pads read 0.9 N
# while the plug slides).
TOUCH_FORCE = 0.2


class PlugInsert(Task):
    name = "plug_insert"
    task_index = 2
    max_steps = 200
    stages = ("pushed", "seated", "released")
    description = "push the plug into its socket until it seats, then let go"
    touch = "strong"

    def bodies_xml(self) -> str:
        hz = SOCKET_HALF[2]
        plug_z = 2 * hz + PROTRUSION - PLUG_HALF[2]  # the shank's centre: its top meets the cap
        return f"""
    <body name="socket" pos="0.3 -0.12 0">
      <geom name="socket" type="box" pos="0 0 {hz}" size="{fmt_vec(SOCKET_HALF)}" rgba="0.2 0.22 0.28 1"
            {WORLD_COLLISION}/>
      <body name="plug" pos="0 0 {plug_z:.6g}" gravcomp="1">
        <joint name="plug" type="slide" axis="0 0 1" range="-{BOTTOM} 0" damping="4" armature="0.01"
               frictionloss="{FRICTION[0]}" solreffriction="{fmt_vec(FRICTION_SOLREF)}"/>
        <geom name="plug_shank" type="box" size="{fmt_vec(PLUG_HALF)}" rgba="0.85 0.5 0.1 1" mass="0.05"
              {WORLD_COLLISION}/>
        <geom name="plug_cap" type="box" pos="0 0 {PLUG_HALF[2] + CAP_HALF[2]:.6g}" size="{fmt_vec(CAP_HALF)}"
              rgba="0.85 0.5 0.1 1" mass="0.05" friction="1.0 0.01 0.001" {WORLD_COLLISION}/>
      </body>
    </body>"""

    def extra_xml(self) -> str:
        # The shank slides inside the socket: the joint (its range and friction) is the socket's bore. The
        # seat is a tendon spring with a dead band: no force above the seat, SEAT_STIFFNESS below it (the
        # band's lower end is set per episode in `reset`).
        return f"""
  <contact><exclude body1="socket" body2="plug"/></contact>
  <tendon>
    <fixed name="seat" stiffness="{SEAT_STIFFNESS}" springlength="-{SEAT_DEPTH[1]} 1"><joint joint="plug" coef="1"/></fixed>
  </tendon>"""

    def bind(self, model: mujoco.MjModel) -> None:
        self.socket = body_id(model, "socket")
        self.plug = body_id(model, "plug")
        self.joint = joint_id(model, "plug")
        self.qadr = model.jnt_qposadr[self.joint]
        self.seat = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, "seat")
        self.dadr = model.jnt_dofadr[self.joint]
        self.cap = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "plug_cap")
        self.hand = subtree_bodies(model, body_id(model, "right_hand"))
        self.robot = robot_bodies(model)
        self.palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "right_palm")

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        place_clear(model, data, rng, self.socket, SOCKET_X, SOCKET_Y, self.robot)
        self.seat_depth = float(rng.uniform(*SEAT_DEPTH))
        model.tendon_lengthspring[self.seat] = [-self.seat_depth, 1.0]
        model.dof_frictionloss[self.dadr] = rng.uniform(*FRICTION)
        self.seated = False
        self.broken = False
        self.peak_force = 0.0
        self.deepest = 0.0
        self.seat_speed = 0.0
        self._over = 0
        self.touchdowns = 0
        self.pressed_steps = 0
        self._pressing = False

    def drawn(self, model: mujoco.MjModel) -> dict[str, float]:
        x, y = model.body_pos[self.socket][:2]
        friction = float(model.dof_frictionloss[self.dadr])
        return {
            "socket_x": float(x),
            "socket_y": float(y),
            "seat_depth": self.seat_depth,
            "friction": friction,
        }

    def seat_force(self, data: mujoco.MjData) -> float:
        """Force (N) the seat takes now: its spring's, beyond friction and weight."""
        return SEAT_STIFFNESS * max(0.0, self.travel(data) - self.seat_depth)

    def travel(self, data: mujoco.MjData) -> float:
        return float(-data.qpos[self.qadr])

    def measures(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, float]:
        # A policy that feels the seat pushes as deep as the seat lies; one that cannot pushes as deep
        # wherever it lies. How often the hand came down on the plug and how long it stayed there say
        # whether its pads had a steady contact to read: the expert's push is one touch-down.
        return {
            "deepest_travel": self.deepest,
            "peak_seat_force": self.peak_force,
            "seat_speed": self.seat_speed,
            "touchdowns": float(self.touchdowns),
            "pressed_steps": float(self.pressed_steps),
        }

    def after_substep(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if self.travel(data) >= self.seat_depth:  # on the seat: how fast the plug drives into it
            self.seat_speed = max(self.seat_speed, float(-data.qvel[self.dadr]))

    def after_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if self.broken:
            return
        # At the end of the control step, when the pads are read: a hand that strikes the cap and bounces
        # off within one step is not counted.
        press = contact_force(model, data, {self.plug}, self.hand)
        if press > TOUCH_FORCE:
            self.touchdowns += not self._pressing
            self.pressed_steps += 1
            self._pressing = True
        elif press == 0.0:
            self._pressing = False
        self.deepest = max(self.deepest, self.travel(data))
        force = self.seat_force(data)
        self.peak_force = max(self.peak_force, force)
        self._over = self._over + 1 if force > BREAK_FORCE else 0
        if self._over >= BREAK_STEPS or force > IMPACT_FORCE or self.seat_speed > SLAM_SPEED:
            self.broken = True
            return
        if not self.seated and self.travel(data) > self.seat_depth - SEAT_TOLERANCE:
            self.seated = True

    def cap_top(self, data: mujoco.MjData) -> float:
        return float(data.geom_xpos[self.cap][2] + CAP_HALF[2])

    def evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskStatus:
        pushed = self.travel(data) > PUSHED
        clear = data.site_xpos[self.palm][2] > self.cap_top(data) + RELEASE_CLEARANCE and not touching(
            model, data, {self.plug}, self.hand
        )
        success = self.seated and clear and not self.broken
        stage = 3 if success else 2 if self.seated else 1 if pushed else 0
        return TaskStatus(
            success=success,
            stage=stage,
            failure="broken" if self.broken else None,
            conditions=(pushed, self.seated, success),
        )
