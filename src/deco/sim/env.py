"""`DecoSimEnv`: gymnasium-style reset/step over a DECO-Sim task, observations keyed like the datasets.

    obs = {"observation.images.left": uint8 [H, W, 3], "observation.images.right": uint8 [H, W, 3],
           "observation.state": float32 [28], "observation.tactile.left": float32 [1062],
           "observation.tactile.right": float32 [1062], "task_index": int}
    info = {"success": bool, "stage": int, "stages": tuple[str, ...], "failure": str | None, "step": int,
            "stages_reached": list[bool], "rate_limited": int, "rate_limited_steps": int,
            "first_touch": dict | None, "peak_pad_force": {"left": float, "right": float},
            "drawn": dict[str, float], "measures": dict[str, float]}

`stage` counts completed stages cumulatively (the furthest stage held so far); `stages_reached[i]` says
whether stage i's own condition held at any step, whatever happened to the stages before it.

Actions are 28-D joint-position targets in `deco.constants.JOINT_NAMES` order, clipped to the joint
ranges, held for one 30 Hz control step (several physics substeps). Like a real arm controller, the
servos limit how fast a target moves: an arm or head target more than `max_joint_speed / 30` rad from the
previous one is moved that far towards it (`info["rate_limited"]` counts the joints so limited this step,
`info["rate_limited_steps"]` the steps of the episode that had any), so a policy cannot slam a part home
with a jump no robot could follow. Rendering is offscreen; on Linux
`deco.sim` selects `MUJOCO_GL=egl` unless the variable is already set. Shadows, reflections and
multisampling are off so that both cameras render in a few milliseconds on a CPU.

How the hands meet things, for judging a policy beside its expert: `info["first_touch"]` is None until the
pads of either hand first read anything, then {"hand", "step", "speed" (mm per control step: how far that
hand's palm moved over the step that brought the touch), "force" (N the pads read then)};
`info["peak_pad_force"]` is the largest force (N) each hand's pads have read this episode. The force is
the pads' reading (`deco.sim.tactile.pad_force`), as an expert reads it. `info["drawn"]` is what the
episode's reset drew (`Task.drawn`: positions, the hidden depth or stiffness...) and `info["measures"]` what
the episode has done to those hidden mechanics so far (`Task.measures`: the deepest push, the largest
force on the seat...): together they say whether a policy acted on what only its pads could tell it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from deco.constants import (
    ACTION_DIM,
    CAMERAS,
    JOINT_NAMES,
    OBS_STATE,
    TACTILE_SENSORS,
    TASK_INDEX,
    image_key,
    tactile_key,
)
from deco.sim.robot import (
    MAX_JOINT_SPEED,
    PHYSICS_STEPS_PER_CONTROL,
    home_action,
    joint_ranges,
    joint_step_limits,
    palm_site_name,
)
from deco.sim.tactile import TactileHands, pad_force
from deco.sim.tasks import Task, get_task

DEFAULT_IMAGE_SIZE = (240, 320)  # (H, W); letterboxed to the model's square input later
_SETTLE_STEPS = 30  # physics steps after a reset so that objects rest on the table


def _load_triton_before_gl() -> None:
    """Load triton's native library (it bundles its own LLVM) before the first GL context exists.

    Software EGL (Mesa llvmpipe) loads the system LLVM; if triton's LLVM is loaded after it, as happens
    when a torch policy is built after the environment (torch._dynamo imports triton), the process
    crashes with a segmentation fault. Loaded in the other order, both work.
    """
    import contextlib
    import importlib.util

    if importlib.util.find_spec("triton") is None:
        return
    with contextlib.suppress(Exception):  # a broken triton install only matters to code that uses it
        import triton  # noqa: F401


class DecoSimEnv:
    """One simulated episode at a time; `reset(seed)` then `step(action)` until terminated or truncated."""

    def __init__(
        self,
        task: str | Task,
        *,
        image_size: tuple[int, int] = DEFAULT_IMAGE_SIZE,
        render: bool = True,
        seed: int | None = None,
        max_steps: int | None = None,
        max_joint_speed: float | None = MAX_JOINT_SPEED,
    ) -> None:
        self.task = get_task(task) if isinstance(task, str) else task
        self.model = mujoco.MjModel.from_xml_string(self.task.scene_xml())
        self.data = mujoco.MjData(self.model)
        self.task.bind(self.model)
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.max_steps = int(max_steps or self.task.max_steps)
        self.stages = tuple(self.task.stages)
        self._joint_qadr = np.array([self.model.jnt_qposadr[self.model.joint(n).id] for n in JOINT_NAMES])
        self._joint_dadr = np.array([self.model.jnt_dofadr[self.model.joint(n).id] for n in JOINT_NAMES])
        self._actuators = np.array([self.model.actuator(n).id for n in JOINT_NAMES])
        self._ranges = joint_ranges()
        self._step_limits = joint_step_limits(max_joint_speed)  # rad per control step; inf: unlimited
        self.tactile = TactileHands(self.model, TACTILE_SENSORS)
        self._palms = [self.model.site(palm_site_name(side)).id for side in TACTILE_SENSORS]
        self.first_touch: dict | None = None
        self.peak_pad_force = dict.fromkeys(TACTILE_SENSORS, 0.0)
        self._renderer: mujoco.Renderer | None = None
        if render:
            _load_triton_before_gl()
            h, w = self.image_size
            self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, h)
            self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, w)
            self._renderer = mujoco.Renderer(self.model, h, w)
            for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
                self._renderer.scene.flags[flag] = 0
        self._rng = np.random.default_rng(seed)
        self.steps = 0
        self.stage = 0
        self.rate_limited_steps = 0
        self._rate_limited = 0
        self._reached = [False] * len(self.stages)
        self._needs_reset = True

    # ---- gymnasium-style API ----------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> tuple[dict, dict]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        home = home_action()
        d.qpos[self._joint_qadr] = home
        d.ctrl[self._actuators] = home
        self._couple_fingers()
        self.task.reset(m, d, self._rng)
        mujoco.mj_forward(m, d)
        for _ in range(_SETTLE_STEPS):
            mujoco.mj_step(m, d)
        self.steps = 0
        self.stage = 0
        self.rate_limited_steps = 0
        self._rate_limited = 0
        self._reached = [False] * len(self.stages)
        self._needs_reset = False
        self.first_touch = None
        self.peak_pad_force = dict.fromkeys(TACTILE_SENSORS, 0.0)
        status = self.task.evaluate(m, d)
        self._note_stages(status)
        obs = self._observe()
        self._note_touch(obs, self._palm_positions())
        return obs, self._info(status, truncated=False)

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        if self._needs_reset:
            raise RuntimeError("call reset() before step(), and again after an episode ends")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (ACTION_DIM,):
            raise ValueError(
                f"action must have {ACTION_DIM} joint targets (JOINT_NAMES order), got shape {a.shape}"
            )
        if not np.isfinite(a).all():
            bad = [JOINT_NAMES[i] for i in np.flatnonzero(~np.isfinite(a))]
            raise ValueError(f"action has NaN or inf at {bad} (step {self.steps})")
        m, d = self.model, self.data
        target = np.clip(a, self._ranges[:, 0], self._ranges[:, 1])
        previous = d.ctrl[self._actuators]
        jump = target - previous
        over = np.abs(jump) > self._step_limits
        # Only the joints over the limit change, so that targets within it are applied bit for bit.
        target[over] = previous[over] + np.sign(jump[over]) * self._step_limits[over]
        self._rate_limited = int(over.sum())
        self.rate_limited_steps += bool(self._rate_limited)
        d.ctrl[self._actuators] = target
        palms = self._palm_positions()
        for _ in range(PHYSICS_STEPS_PER_CONTROL):
            mujoco.mj_step(m, d)
            self.task.after_substep(m, d)
        self.task.after_step(m, d)
        self.steps += 1
        status = self.task.evaluate(m, d)
        self.stage = max(self.stage, status.stage)
        self._note_stages(status)
        terminated = status.success or status.failure is not None
        truncated = not terminated and self.steps >= self.max_steps
        self._needs_reset = terminated or truncated
        obs = self._observe()
        self._note_touch(obs, palms)
        return obs, float(status.success), terminated, truncated, self._info(status, truncated)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> DecoSimEnv:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- observations -----------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """Joint positions [28] in JOINT_NAMES order."""
        return self.data.qpos[self._joint_qadr].astype(np.float32)

    def render(self, camera: str) -> np.ndarray:
        if self._renderer is None:
            raise RuntimeError("this environment was built with render=False")
        self._renderer.update_scene(self.data, camera=camera)
        return self._renderer.render().copy()

    def _observe(self) -> dict:
        obs: dict = {}
        if self._renderer is not None:
            for cam in CAMERAS:
                obs[image_key(cam)] = self.render(cam)
        obs[OBS_STATE] = self.state
        taxels = self.tactile.read(self.model, self.data)
        for i, sensor in enumerate(TACTILE_SENSORS):
            obs[tactile_key(sensor)] = taxels[i]
        obs[TASK_INDEX] = int(self.task.task_index)
        return obs

    def _palm_positions(self) -> np.ndarray:
        return self.data.site_xpos[self._palms].copy()

    def _note_touch(self, obs: dict, palms_before: np.ndarray) -> None:
        """Update the first touch and the peak pad forces from this observation's taxels."""
        moved = np.linalg.norm(self._palm_positions() - palms_before, axis=1)
        for i, side in enumerate(TACTILE_SENSORS):
            force = pad_force(obs[tactile_key(side)])
            self.peak_pad_force[side] = max(self.peak_pad_force[side], force)
            if force > 0.0 and self.first_touch is None:
                self.first_touch = {
                    "hand": side,
                    "step": self.steps,
                    "speed": float(moved[i]) * 1000.0,
                    "force": force,
                }

    def _note_stages(self, status) -> None:
        conditions = status.conditions or tuple(status.stage > i for i in range(len(self.stages)))
        if len(conditions) != len(self.stages):
            raise ValueError(
                f"task {self.task.name!r} reported {len(conditions)} stage conditions for stages {self.stages}"
            )
        self._reached = [r or bool(c) for r, c in zip(self._reached, conditions)]

    def _info(self, status, truncated: bool) -> dict:
        failure = status.failure or ("timeout" if truncated and not status.success else None)
        return {
            "success": bool(status.success),
            "stage": int(max(self.stage, status.stage)),
            "stages": self.stages,
            "failure": failure,
            "step": self.steps,
            "stages_reached": list(self._reached),
            "rate_limited": self._rate_limited,
            "rate_limited_steps": self.rate_limited_steps,
            "first_touch": None if self.first_touch is None else dict(self.first_touch),
            "peak_pad_force": dict(self.peak_pad_force),
            "drawn": self.task.drawn(self.model),
            "measures": self.task.measures(self.model, self.data),
        }

    def _couple_fingers(self) -> None:
        """Put the coupled finger joints where their equality constraints want them."""
        m, d = self.model, self.data
        for e in range(m.neq):
            if m.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT:
                continue
            j1, j2 = m.eq_obj1id[e], m.eq_obj2id[e]
            d.qpos[m.jnt_qposadr[j1]] = m.eq_data[e, 0] + m.eq_data[e, 1] * d.qpos[m.jnt_qposadr[j2]]
