"""`probe_button`: feel how stiff a sample is with the right hand, then press the button of its stiffness.

Strongly tactile, as a decision: the touch carries one discrete fact that nothing else does, and the rest
of the task is the coarse reaching and pressing that the other tasks' policies already do well. It is
the test of whether a policy acts on what it feels when acting on it takes no finer control than
acting on what it sees.

- The sample is a post with a sprung cap, 9 cm square. Its stiffness is one of three classes (SAMPLE_STIFFNESS:
  soft, medium, hard), drawn per episode with equal odds; every sample looks the same.
- The right hand presses the cap a fixed depth (a position the cameras and joints can aim at; the
  expert presses PROBE_DEPTH). The arm's position servo takes it there whatever the stiffness, so the
  cap moves the same in every class and the cameras see no difference. The pads read the spring's
  force: 0.22, 1.33 or 4.4 N at the expert's read. The classes lie 3-6x apart, so a press 2 mm short of
  the expert's still reads its class (a learned right hand's press wavered between 1.5 and 4 mm, the
  logbook). The forces are small because the load bends the arm under its position servo, most at the
  wrist: 21 N on a hard sample moved the wrist 25 mrad, 7 times its spread over the draws, and a
  vision-only policy trained there headed for the hard button on half the hard samples; at 4.4 N it
  moves 2.7 times its spread (tests/test_sim_probe_button.py).
- Three buttons (4.4 cm caps) stand around the sample, one per class (green soft, yellow medium, red
  hard; fixed places, BUTTON_OFFSETS): each a move from the sample in a direction of its own. The same
  right hand that felt the sample must press the button of its class; the left hand takes no part. A
  wrong button pressed half way down fails the episode at once ("wrong_button").

Why the hand that feels is the hand that presses (since the seventh design; until then the left hand
waited behind a row of buttons while the right one probed): a learned left hand, waiting in free
air with nothing to tell it the class, drifted off along the row before the right hand had touched
the sample, and its own joints then decided the button (the logbook's `probe_button` sections). A hand
that is pressing the sample cannot set off for a button before the read, and the frame of the read is
the one from which the decision starts.

Every cap's spring is preloaded (PRELOAD, more than the cap's weight) so no cap sags by its stiffness
at rest. A policy without touch can only guess: the touch-blind expert (the same script with a fixed
button, chosen by the sweep) succeeds in about a third of the episodes.

The targets are large and stay within a centimetre of their places (SAMPLE_X, BUTTONS_X...): the learned
policies here place a palm 2-5 cm off where the expert does (`pick_place`'s traces; a first design of this
task, with 7 cm caps and buttons 9 cm apart drawn over 8-10 cm, got its vision base 5 of 100 with half the
samples never pressed). What this task tests is the decision, not the reach.

Randomised: the sample's position, the buttons' position (each within +-1 cm), the class. Stages:
the sample has been pressed (its cap down PROBED), the right button has been pressed down (success).
"""

from __future__ import annotations

import mujoco
import numpy as np

from deco.sim.robot import WORLD_COLLISION, fmt_vec
from deco.sim.tasks.base import Task, TaskStatus, body_id, joint_id, place_clear, robot_bodies

CLASSES = ("soft", "medium", "hard")
SAMPLE_STIFFNESS = (25.0, 250.0, 1000.0)  # N/m of the cap's spring per class (hard 1200 until 7th design)
CAP_MASS = 0.01  # kg of every cap (the sample's and the buttons')
PRELOAD = 0.2  # N every cap's spring pushes up with at rest (twice the cap's weight, CAP_MASS)
SAMPLE_POST_HALF = (0.035, 0.035, 0.02)
SAMPLE_CAP_HALF = (0.045, 0.045, 0.006)
SAMPLE_TRAVEL = 0.012  # m the sample's cap can go down at most (a hard bottom)
PROBE_DEPTH = 0.004  # m the expert presses the sample's cap
PROBED = 0.002  # m down that counts the sample as pressed
SAMPLE_X, SAMPLE_Y = (0.25, 0.27), (-0.11, -0.09)

BUTTON_POST_HALF = (0.02, 0.02, 0.025)
BUTTON_CAP_HALF = (0.022, 0.022, 0.005)
# Where each class's button stands from the sample's place (m, x and y): the soft one on the sample's
# outer side, the medium one ahead of it, the hard one on its inner side, each a straight move from the
# sample in a direction of its own.
BUTTON_OFFSETS = ((0.0, -0.13), (0.0, 0.17), (-0.12, 0.07))
BUTTON_TRAVEL = 0.01  # m to the button's hard bottom
BUTTON_STIFFNESS = 150.0  # N/m of every button's spring
BUTTON_DOWN = 0.007  # m down that presses a button
WRONG_DOWN = 0.005  # m down that presses a wrong button
BUTTON_COLOURS = ("0.2 0.7 0.3 1", "0.85 0.75 0.2 1", "0.8 0.2 0.2 1")
# The buttons' frame, drawn apart from the sample's place: its origin is where the sample's would be.
BUTTONS_X, BUTTONS_Y = (0.25, 0.27), (-0.11, -0.09)


class ProbeButton(Task):
    name = "probe_button"
    task_index = 3
    max_steps = 240  # twice the expert's 124 (180 until d3e0bef, where hesitant learned presses timed out)
    stages = ("probed", "pressed")
    description = "press the sample with the right hand, then the button of its stiffness with the same hand"
    touch = "strong"

    def bodies_xml(self) -> str:
        sample = self._post_xml(
            "sample", SAMPLE_POST_HALF, SAMPLE_CAP_HALF, SAMPLE_TRAVEL, SAMPLE_STIFFNESS[0], "0.55 0.55 0.6 1"
        )
        buttons = "".join(
            self._post_xml(
                f"button{i}",
                BUTTON_POST_HALF,
                BUTTON_CAP_HALF,
                BUTTON_TRAVEL,
                BUTTON_STIFFNESS,
                BUTTON_COLOURS[i],
                pos=f"{dx:g} {dy:g} 0",
            )
            for i, (dx, dy) in enumerate(BUTTON_OFFSETS)
        )
        return f"""{sample}
    <body name="buttons" pos="0.26 -0.1 0">{buttons}
    </body>"""

    @staticmethod
    def _post_xml(name, post, cap, travel, stiffness, rgba, pos="0.26 -0.1 0") -> str:
        """A fixed post with a cap on a sprung slide joint; the joint's 0 is the cap's top rest."""
        gap = 0.004  # between the post's top and the cap's underside at rest: more than the travel's end
        cap_z = 2 * post[2] + travel + gap + cap[2]
        return f"""
    <body name="{name}" pos="{pos}">
      <geom name="{name}_post" type="box" pos="0 0 {post[2]:g}" size="{fmt_vec(post)}" rgba="0.3 0.3 0.32 1"
            {WORLD_COLLISION}/>
      <body name="{name}_cap" pos="0 0 {cap_z:.6g}">
        <joint name="{name}" type="slide" axis="0 0 1" range="{-travel:g} 0" stiffness="{stiffness:g}"
               springref="{PRELOAD / stiffness:.6g}" damping="2" armature="0.01" solreflimit="0.004 1"/>
        <geom name="{name}_cap" type="box" size="{fmt_vec(cap)}" rgba="{rgba}" mass="{CAP_MASS}"
              friction="1.0 0.01 0.001" {WORLD_COLLISION}/>
      </body>
    </body>"""

    def extra_xml(self) -> str:
        # Posts are welded to the world, so MuJoCo's parent-child filter does not apply to their caps.
        pairs = [("sample", "sample_cap")] + [(f"button{i}", f"button{i}_cap") for i in range(len(CLASSES))]
        excludes = "".join(f'<exclude body1="{a}" body2="{b}"/>' for a, b in pairs)
        return f"\n  <contact>{excludes}</contact>"

    def bind(self, model: mujoco.MjModel) -> None:
        self.sample = body_id(model, "sample")
        self.sample_cap = body_id(model, "sample_cap")
        self.buttons = body_id(model, "buttons")
        self.sample_joint = joint_id(model, "sample")
        self.sample_qadr = int(model.jnt_qposadr[self.sample_joint])
        self.caps = [body_id(model, f"button{i}_cap") for i in range(len(CLASSES))]
        self.button_qadr = [
            int(model.jnt_qposadr[joint_id(model, f"button{i}")]) for i in range(len(CLASSES))
        ]
        self.robot = robot_bodies(model)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        place_clear(model, data, rng, self.sample, SAMPLE_X, SAMPLE_Y, self.robot)
        place_clear(model, data, rng, self.buttons, BUTTONS_X, BUTTONS_Y, self.robot)
        self.stiffness_class = int(rng.integers(len(CLASSES)))
        k = SAMPLE_STIFFNESS[self.stiffness_class]
        model.jnt_stiffness[self.sample_joint] = k
        model.qpos_spring[self.sample_qadr] = PRELOAD / k
        self.probed = False
        self.wrong = False
        self.deepest_probe = 0.0
        self.peak_force = 0.0
        self._down_steps = 0
        self.first_button = -1

    def drawn(self, model: mujoco.MjModel) -> dict[str, float]:
        sx, sy = model.body_pos[self.sample][:2]
        bx, by = model.body_pos[self.buttons][:2]
        return {
            "sample_x": float(sx),
            "sample_y": float(sy),
            "buttons_x": float(bx),
            "buttons_y": float(by),
            "stiffness_class": float(self.stiffness_class),
        }

    def measures(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, float]:
        # first_button: the class of the first button pressed WRONG_DOWN deep (-1: none yet), right or wrong:
        # set beside the drawn class, which button a policy went for.
        return {
            "deepest_probe": self.deepest_probe,
            "peak_probe_force": self.peak_force,
            "first_button": float(self.first_button),
        }

    def probe_depth(self, data: mujoco.MjData) -> float:
        return max(0.0, -float(data.qpos[self.sample_qadr]))

    def probe_force(self, data: mujoco.MjData) -> float:
        """The sample's spring force now (N): what the pads read while the hand holds its cap down."""
        k = SAMPLE_STIFFNESS[self.stiffness_class]
        return PRELOAD + k * self.probe_depth(data)

    def button_depth(self, data: mujoco.MjData, i: int) -> float:
        return max(0.0, -float(data.qpos[self.button_qadr[i]]))

    def button_top(self, data: mujoco.MjData, i: int) -> np.ndarray:
        """The centre of button `i`'s top face now (world)."""
        return data.xpos[self.caps[i]] + np.array([0.0, 0.0, BUTTON_CAP_HALF[2]])

    def sample_top(self, data: mujoco.MjData) -> np.ndarray:
        return data.xpos[self.sample_cap] + np.array([0.0, 0.0, SAMPLE_CAP_HALF[2]])

    def after_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        depth = self.probe_depth(data)
        self.deepest_probe = max(self.deepest_probe, depth)
        if depth >= PROBED:
            self.probed = True
            self.peak_force = max(self.peak_force, self.probe_force(data))
        for i in range(len(CLASSES)):
            down = self.button_depth(data, i) >= WRONG_DOWN
            if down and self.first_button < 0:
                self.first_button = i
            if down and i != self.stiffness_class:
                self.wrong = True
        right = self.button_depth(data, self.stiffness_class) >= BUTTON_DOWN
        self._down_steps = self._down_steps + 1 if right else 0

    def evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskStatus:
        pressed = self._down_steps >= 2 and not self.wrong
        return TaskStatus(
            success=pressed,
            stage=2 if pressed else 1 if self.probed else 0,
            failure="wrong_button" if self.wrong else None,
            conditions=(self.probed, pressed),
        )
