"""Demonstrations from the scripted experts, written in the DECO-50 layout or as a LeRobot v3 dataset.

Each frame pairs the observation the expert saw with the action it chose, as in DECO-50 (`left_obs` and
`left_action` of a row belong to the same instant). Only successful episodes are kept; seeds run on from
`seed` until `episodes` successes are collected (or the attempt budget is spent, which is an error).

With `action_noise` the robot executes the expert's action with Gaussian noise on the arm joints while the
frame keeps the expert's own action (noise injection, as DART: Laskey et al., 2017). The experts plan from
their commanded poses, not from the measured ones, so the next actions steer back to the plan: the
demonstrations then visit the states just off the expert's path, with the touch they bring (a palm that
comes down too far presses harder), labelled with what the expert does there. `noise_hold` keeps each draw
for that many control steps, as a policy that executes several actions of a chunk errs for all of them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from deco.constants import (
    ACTION_DIM,
    CAMERAS,
    FPS,
    LEFT_ARM_SLICE,
    OBS_STATE,
    RIGHT_ARM_SLICE,
    TACTILE_SENSORS,
    image_key,
    tactile_key,
)

if TYPE_CHECKING:
    from deco.sim.env import DecoSimEnv
    from deco.sim.experts import ScriptedExpert

log = logging.getLogger(__name__)
Format = Literal["deco50", "lerobot"]
ARM_JOINTS = np.r_[LEFT_ARM_SLICE, RIGHT_ARM_SLICE]  # the 14 arm joints of the 28-D action


@dataclass
class Episode:
    """One expert episode held in memory: the arrays `write_episode` takes, and how it ended."""

    images: dict[str, list[np.ndarray]] = field(default_factory=lambda: {c: [] for c in CAMERAS})
    state: list[np.ndarray] = field(default_factory=list)
    action: list[np.ndarray] = field(default_factory=list)
    tactile: dict[str, list[np.ndarray]] = field(default_factory=lambda: {s: [] for s in TACTILE_SENSORS})
    success: bool = False
    stage: int = 0
    seed: int = 0

    def __len__(self) -> int:
        return len(self.state)

    def arrays(self) -> dict:
        return {
            "images": {c: np.stack(v) for c, v in self.images.items()},
            "state": np.stack(self.state).astype(np.float32),
            "action": np.stack(self.action).astype(np.float32),
            "tactile": {s: np.stack(v).astype(np.float32) for s, v in self.tactile.items()},
        }


def check_noise(action_noise: float, noise_hold: int) -> None:
    """Refuse a noise that is not a standard deviation, or a hold shorter than one control step."""
    if not (np.isfinite(action_noise) and action_noise >= 0):
        raise ValueError(f"action_noise must be a non-negative standard deviation (rad), got {action_noise}")
    if noise_hold < 1:
        raise ValueError(f"noise_hold must be at least 1 control step, got {noise_hold}")


def run_expert_episode(
    env: DecoSimEnv, expert: ScriptedExpert, seed: int, *, action_noise: float = 0.0, noise_hold: int = 1
) -> Episode:
    """Roll the expert out once from `env.reset(seed)`, keeping every observation and the expert's action;
    with `action_noise` the executed action is perturbed on the arm joints (the module docstring), from a
    generator seeded by `seed`, so an episode is the same every time."""
    check_noise(action_noise, noise_hold)
    obs, info = env.reset(seed=seed)
    expert.reset()
    ep = Episode(seed=seed)
    rng = np.random.default_rng([seed, 0xDA27])  # apart from the task's own draws from `seed`
    noise = np.zeros(ACTION_DIM, dtype=np.float32)
    while True:
        action = np.asarray(expert.select_action(obs), dtype=np.float32)
        if action_noise > 0 and len(ep) % noise_hold == 0:
            noise[ARM_JOINTS] = rng.normal(0.0, action_noise, len(ARM_JOINTS))
        for cam in CAMERAS:
            ep.images[cam].append(obs[image_key(cam)])
        ep.state.append(obs[OBS_STATE])
        ep.action.append(action)
        for s in TACTILE_SENSORS:
            ep.tactile[s].append(obs[tactile_key(s)])
        obs, _, terminated, truncated, info = env.step(action + noise)
        if terminated or truncated:
            break
    ep.success, ep.stage = bool(info["success"]), int(info["stage"])
    return ep


def record_demos(
    task: str,
    episodes: int,
    out: str | Path,
    fmt: Format = "deco50",
    seed: int = 0,
    *,
    image_size: tuple[int, int] = (240, 320),
    max_attempts: int | None = None,
    overwrite: bool = False,
    action_noise: float = 0.0,
    noise_hold: int = 1,
) -> dict:
    """Record `episodes` successful expert demonstrations of `task` into `out`; returns a summary dict.

    fmt "deco50": episode folders `out/episode_{k:06d}` (JPEG views, tactile .npy, data.pkl);
    fmt "lerobot": a LeRobot v3 dataset at `out` with the tactile features.
    `action_noise` (rad) and `noise_hold` (control steps) perturb what the robot executes, not what is
    recorded (the module docstring).
    """
    from deco.sim.env import DecoSimEnv

    if fmt not in ("deco50", "lerobot"):
        raise ValueError(f"unknown demo format {fmt!r}; choose 'deco50' or 'lerobot'")
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    check_noise(action_noise, noise_hold)
    out = Path(out)
    if fmt == "deco50" and out.exists() and any(out.glob("episode_*")) and not overwrite:
        raise FileExistsError(f"{out} already holds episodes (pass overwrite=True to replace them)")
    max_attempts = max_attempts or 2 * episodes + 10
    env = DecoSimEnv(task, image_size=image_size, render=True)
    from deco.sim.experts import make_expert

    expert = make_expert(env)
    writer = None
    from deco.sim.tasks import TASKS

    # Every registered task in index order, so task_index means the same as in the simulator.
    registered = sorted(TASKS.values(), key=lambda t: t.task_index)
    if fmt == "lerobot":
        from deco.data.lerobot import LeRobotWriter

        writer = LeRobotWriter(
            out, fps=FPS, tasks=[t.description or t.name for t in registered], overwrite=overwrite
        )
    kept, failed, lengths = 0, [], []
    from tqdm.auto import tqdm

    bar = tqdm(total=episodes, desc=f"record {task}", unit="demo", disable=None)  # off when not a terminal
    try:
        for attempt in range(max_attempts):
            if kept == episodes:
                break
            ep = run_expert_episode(
                env, expert, seed + attempt, action_noise=action_noise, noise_hold=noise_hold
            )
            if not ep.success:
                failed.append(ep.seed)
                log.info("seed %d: expert failed at stage %d, not recorded", ep.seed, ep.stage)
                continue
            arrays = ep.arrays()
            if writer is None:
                from deco.data.deco50 import write_episode

                write_episode(
                    out / f"episode_{kept:06d}", task_index=env.task.task_index, overwrite=overwrite, **arrays
                )
            else:
                writer.add_episode(task=env.task.task_index, **arrays)
            kept += 1
            bar.update(1)
            lengths.append(len(ep))
        if kept < episodes:
            raise RuntimeError(
                f"the {task} expert succeeded on only {kept} of {max_attempts} seeds from {seed}; "
                f"{episodes} demonstrations were asked for (failed seeds: {failed})"
            )
        if writer is not None:
            writer.finish()
        else:
            from deco.data.deco50 import write_task_names

            write_task_names(out, [t.name for t in registered])
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    finally:
        bar.close()
        env.close()
    return {
        "task": task,
        "format": fmt,
        "out": str(out),
        "episodes": kept,
        "frames": int(sum(lengths)),
        "failed_seeds": failed,
        "mean_length": float(np.mean(lengths)),
        "action_noise": action_noise,
        "noise_hold": noise_hold,
    }
