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

`record_takeovers` records from a learned policy's own states instead (an expert intervention, as in
HG-DAgger: Kelly et al., 2019): the policy drives until the pads first read a force, then the expert takes
over from that state (`ScriptedExpert.take_over`) and finishes the episode. Only the expert's frames are
kept: what the policy met on arriving (its speed, what its pads read), labelled with what the expert does
from there. The policy comes in as any object with `reset()` and `select_action(obs)`, so this module
imports nothing of the learned side.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Protocol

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
from deco.observation import declared_keys, select_keys
from deco.sim.tactile import pad_force

if TYPE_CHECKING:
    from deco.sim.env import DecoSimEnv
    from deco.sim.experts import ScriptedExpert

log = logging.getLogger(__name__)
Format = Literal["deco50", "lerobot"]
ARM_JOINTS = np.r_[LEFT_ARM_SLICE, RIGHT_ARM_SLICE]  # the 14 arm joints of the 28-D action


class Driver(Protocol):
    """What drives the robot before an expert takes over: deco's PolicyRuntime, or a scripted expert."""

    def reset(self) -> None: ...

    def select_action(self, obs: dict) -> Any: ...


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
    takeover: int | None = None  # the control step an expert took over from a policy (record_takeovers)

    def __len__(self) -> int:
        return len(self.state)

    def add(self, obs: dict, action: np.ndarray) -> None:
        """Keep one frame: the observation the expert saw and the action it chose."""
        for cam in CAMERAS:
            self.images[cam].append(obs[image_key(cam)])
        self.state.append(obs[OBS_STATE])
        self.action.append(action)
        for s in TACTILE_SENSORS:
            self.tactile[s].append(obs[tactile_key(s)])

    def tactile_obs(self) -> list[dict[str, np.ndarray]]:
        """Each frame's taxels keyed as in the observation (`tactile_key`)."""
        return [{tactile_key(s): self.tactile[s][i] for s in TACTILE_SENSORS} for i in range(len(self))]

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
        ep.add(obs, action)
        obs, _, terminated, truncated, info = env.step(action + noise)
        if terminated or truncated:
            break
    ep.success, ep.stage = bool(info["success"]), int(info["stage"])
    return ep


def touched(obs: dict) -> bool:
    """Whether any hand's pads read a force in this observation."""
    return any(pad_force(obs[tactile_key(s)]) > 0 for s in TACTILE_SENSORS)


def run_takeover_episode(
    env: DecoSimEnv, policy: Driver, expert: ScriptedExpert, seed: int, delay: int = 0
) -> Episode:
    """`policy` drives from `env.reset(seed)` until `delay` control steps after the pads first read a force;
    from that step on the expert drives (`take_over`), and only its frames are kept (`Episode.takeover` is
    the step; None and no frames when the episode ended before it). A policy with a `features` mapping
    (deco's PolicyRuntime) is shown only the observation keys it names, as in the closed-loop evaluation."""
    if delay < 0:
        raise ValueError(f"delay must be a non-negative number of control steps, got {delay}")
    if not expert.can_take_over():
        raise NotImplementedError(f"{type(expert).__name__} has no resume script: it cannot take over")
    keep = declared_keys(policy)
    obs, info = env.reset(seed=seed)
    policy.reset()
    expert.reset()
    ep = Episode(seed=seed)
    step, first_touch = 0, None
    while True:
        if first_touch is None and touched(obs):
            first_touch = step
        if ep.takeover is None and first_touch is not None and step >= first_touch + delay:
            ep.takeover = step
            expert.take_over()
        if ep.takeover is None:
            action = np.asarray(policy.select_action(select_keys(obs, keep)), dtype=np.float32)
        else:
            action = np.asarray(expert.select_action(obs), dtype=np.float32)
            ep.add(obs, action)
        obs, _, terminated, truncated, info = env.step(action)
        step += 1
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
    check_noise(action_noise, noise_hold)

    def run(env: DecoSimEnv, expert: ScriptedExpert, s: int) -> Episode:
        return run_expert_episode(env, expert, s, action_noise=action_noise, noise_hold=noise_hold)

    summary = _record(task, episodes, out, fmt, seed, run, image_size, max_attempts, overwrite)
    return {**summary, "action_noise": action_noise, "noise_hold": noise_hold}


def record_takeovers(
    policy_factory: Callable[[DecoSimEnv], Driver],
    task: str,
    episodes: int,
    out: str | Path,
    fmt: Format = "deco50",
    seed: int = 0,
    *,
    image_size: tuple[int, int] = (240, 320),
    max_attempts: int | None = None,
    overwrite: bool = False,
    max_delay: int = 0,
) -> dict:
    """Record `episodes` successful expert takeovers of `task` into `out` (`run_takeover_episode`: the
    policy `policy_factory(env)` builds drives until the pads first read a force, or a number of control
    steps after that drawn uniformly from 0 to `max_delay` per episode (seeded by the episode's seed), and
    the expert finishes; only its frames are written). An episode that ended before the takeover, or in
    which the expert fails from the state it took over, is not written. Layouts as `record_demos`."""
    if max_delay < 0:
        raise ValueError(f"max_delay must be a non-negative number of control steps, got {max_delay}")
    from deco.sim.experts import EXPERTS

    if task in EXPERTS and not EXPERTS[task].can_take_over():
        raise ValueError(
            f"the {task} expert has no resume script, so it cannot take over from a policy; experts that "
            f"can: {sorted(n for n, e in EXPERTS.items() if e.can_take_over())}"
        )
    policy: Driver | None = None

    def run(env: DecoSimEnv, expert: ScriptedExpert, s: int) -> Episode:
        nonlocal policy
        if policy is None:  # built once, for the one environment `_record` makes
            policy = policy_factory(env)
        delay = int(np.random.default_rng([s, 0x7A4E]).integers(0, max_delay + 1))
        return run_takeover_episode(env, policy, expert, s, delay=delay)

    summary = _record(task, episodes, out, fmt, seed, run, image_size, max_attempts, overwrite)
    return {**summary, "max_delay": max_delay}


def _record(
    task: str,
    episodes: int,
    out: str | Path,
    fmt: Format,
    seed: int,
    run: Callable[[DecoSimEnv, ScriptedExpert, int], Episode],
    image_size: tuple[int, int],
    max_attempts: int | None,
    overwrite: bool,
) -> dict:
    """Run `run(env, expert, seed)` on seeds from `seed` on and write the successful episodes to `out`."""
    from deco.sim.env import DecoSimEnv

    if fmt not in ("deco50", "lerobot"):
        raise ValueError(f"unknown demo format {fmt!r}; choose 'deco50' or 'lerobot'")
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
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
    kept, failed, lengths, takeovers = 0, [], [], []
    from tqdm.auto import tqdm

    bar = tqdm(total=episodes, desc=f"record {task}", unit="demo", disable=None)  # off when not a terminal
    try:
        for attempt in range(max_attempts):
            if kept == episodes:
                break
            ep = run(env, expert, seed + attempt)
            if not ep.success or len(ep) == 0:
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
            if ep.takeover is not None:
                takeovers.append(ep.takeover)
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
    summary = {
        "task": task,
        "format": fmt,
        "out": str(out),
        "episodes": kept,
        "frames": int(sum(lengths)),
        "failed_seeds": failed,
        "mean_length": float(np.mean(lengths)),
    }
    if takeovers:
        summary["takeover_steps"] = takeovers
    return summary
