"""Closed-loop evaluation in DECO-Sim: roll a policy out for N seeded episodes, optionally in parallel.

A policy is anything with `reset()` and `select_action(obs) -> array [28]` taking the environment's
observation dict (`deco.runtime.PolicyRuntime` and the scripted experts both qualify). A policy with a
`features` mapping (deco's PolicyRuntime) gets only the observation keys it names, so a vision-only
checkpoint runs in the tactile simulator. It is built per
worker process by `policy_factory(env)`, which must be picklable when `workers > 1` (a module-level
function or a `functools.partial` of one). Episode k runs `env.reset(seed + k)`, whatever the worker count,
so results do not depend on how episodes are spread over processes. With `episode_noise` (the default) a
policy whose `reset` takes an `episode_seed` (PolicyRuntime) samples episode k with noise of its own, drawn
from its seed and k's: episodes draw independently, and two policies evaluated on the same seeds draw alike.
"""

from __future__ import annotations

import inspect
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from deco.observation import declared_keys, select_keys

log = logging.getLogger(__name__)


class PolicyLike(Protocol):
    def reset(self) -> None: ...

    def select_action(self, obs: dict) -> Any: ...


PolicyFactory = Callable[[Any], PolicyLike]


@dataclass(frozen=True)
class EpisodeResult:
    episode: int
    seed: int
    success: bool
    stage: int  # stages completed (0 .. len(stages))
    stages: tuple[str, ...]
    failure: str | None  # None on success, else "timeout", "drop" or "error"
    steps: int
    seconds: float  # wall time of the episode, policy included (batched: from its wave's start to its end)
    video: str | None = None
    error: str | None = None
    # Per stage, whether that stage's own condition held at some step (the simulator's "stages_reached");
    # None when the simulator did not report it, and the cumulative `stage` is all there is.
    stages_reached: tuple[bool, ...] | None = None
    # Steps at which the simulator slowed a joint target that moved faster than its servos allow.
    rate_limited_steps: int = 0
    # The simulator's first touch ({"hand", "step", "speed" mm per control step, "force" N}; None: no touch or
    # not reported) and the largest force each hand's pads read ({} when not reported).
    first_touch: dict[str, Any] | None = None
    peak_pad_force: dict[str, float] = field(default_factory=dict)
    # What the episode's reset drew (the task's hidden and visible parameters) and what the episode did to
    # its hidden mechanics (the deepest push, the largest force...): {} when the simulator did not report it.
    drawn: dict[str, float] = field(default_factory=dict)
    measures: dict[str, float] = field(default_factory=dict)

    def reached(self, i: int) -> bool:
        """Whether stage i (0-based) was reached: from its own condition when known, else cumulatively."""
        if self.stages_reached is not None:
            return bool(self.stages_reached[i])
        return self.stage > i

    def to_json(self) -> dict:
        d = asdict(self)
        d["stages"] = list(self.stages)
        d["stages_reached"] = [self.reached(i) for i in range(len(self.stages))]
        return d


def expert_factory(env: Any) -> PolicyLike:
    """The task's scripted expert as a policy (picklable: use it with any number of workers)."""
    from deco.sim.experts import make_expert

    return make_expert(env)


def checkpoint_policy(
    checkpoint: str,
    adapter: str | None,
    env: object,
    *,
    threads: int | None = None,
    backend: str = "torch",
    n_action_steps: int | None = None,
    num_steps: int | None = None,
    seed: int | None = 0,
    clamp_state: bool = False,
    noise_scale: float = 1.0,
    temporal_ensemble_coeff: float | None = None,
    hide_touch: bool = False,
) -> PolicyLike:
    """A checkpoint's PolicyRuntime as a policy (picklable as a `functools.partial` of the arguments before
    `env`): `threads` torch threads in this process (None leaves them), the rest as
    `PolicyRuntime.from_checkpoint`'s."""
    import torch

    from deco.runtime import PolicyRuntime

    if threads is not None:
        torch.set_num_threads(threads)
    return PolicyRuntime.from_checkpoint(
        checkpoint,
        adapter=adapter,
        device="cpu",
        backend=backend,
        n_action_steps=n_action_steps,
        num_steps=num_steps,
        seed=seed,
        clamp_state=clamp_state,
        noise_scale=noise_scale,
        temporal_ensemble_coeff=temporal_ensemble_coeff,
        hide_touch=hide_touch,
    )


def run_episodes(
    policy_factory: PolicyFactory,
    task: str,
    episodes: int,
    seed: int = 0,
    workers: int = 1,
    video_dir: str | Path | None = None,
    n_videos: int = 2,
    *,
    render: bool = True,
    image_size: tuple[int, int] = (240, 320),
    max_steps: int | None = None,
    batch_size: int = 1,
    episode_noise: bool = True,
) -> list[EpisodeResult]:
    """Run `episodes` episodes of `task`; returns one result per episode, in episode order.

    `episode_noise` gives each episode its own sampler noise (see the module's docstring); False restarts
    the policy's one seeded stream every episode, as evaluations did until the logbook's section 30.

    Videos of the first `n_videos` episodes (camera views with the tactile pads as heat maps beside
    them) go to `video_dir` when it is given, which needs `render=True`.

    `batch_size` > 1 runs that many episodes of a worker side by side, each in its own environment and
    policy session (`PolicyRuntime.session()`), and samples the chunks that are due in one forward
    (`deco.runtime.select_actions`): the same episodes, seeds and noise as one at a time, to float rounding,
    at a fraction of the policy's time. It needs a PolicyRuntime (a scripted expert runs one at a time). An
    observation the policy refuses fails its own episode only; an error in the batched forward itself
    (a non-finite chunk) fails every episode that sampled in it.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    if batch_size < 1:
        raise ValueError(f"batch_size must be at least 1, got {batch_size}")
    if video_dir is not None and not render:
        raise ValueError("videos need rendering: pass render=True or no video_dir")
    from deco.sim.tasks import get_task

    get_task(task)  # fail here, in the parent, on an unknown task name
    indices = list(range(episodes))
    job = dict(
        task=task,
        seed=seed,
        video_dir=None if video_dir is None else str(video_dir),
        n_videos=n_videos,
        render=render,
        image_size=tuple(image_size),
        max_steps=max_steps,
        batch_size=batch_size,
        episode_noise=episode_noise,
    )
    workers = min(workers, episodes)
    if workers == 1:
        return _run_worker(policy_factory, indices, **job)
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    # Round-robin split, so that the video episodes and slow late seeds are spread over workers.
    parts = [indices[w::workers] for w in range(workers)]
    # spawn: MuJoCo's GL contexts and torch's thread pools do not survive a fork.
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(_run_worker, policy_factory, part, **job) for part in parts]
        results = [r for f in futures for r in f.result()]
    return sorted(results, key=lambda r: r.episode)


def _run_worker(
    policy_factory: PolicyFactory,
    indices: Sequence[int],
    *,
    task: str,
    seed: int,
    video_dir: str | None,
    n_videos: int,
    render: bool,
    image_size: tuple[int, int],
    max_steps: int | None,
    batch_size: int,
    episode_noise: bool,
) -> list[EpisodeResult]:
    from contextlib import ExitStack

    from tqdm.auto import tqdm

    from deco.sim.env import DecoSimEnv

    width = min(batch_size, len(indices))
    videos = Path(video_dir) if video_dir is not None else None
    with ExitStack() as stack:
        envs = [
            stack.enter_context(DecoSimEnv(task, image_size=image_size, render=render, max_steps=max_steps))
            for _ in range(width)
        ]
        policy = policy_factory(envs[0])
        if width > 1 and not callable(getattr(policy, "session", None)):
            raise ValueError(
                f"batch_size {batch_size} needs a policy with sessions (deco.runtime.PolicyRuntime); "
                f"{type(policy).__name__} runs one episode at a time: use batch_size=1"
            )
        sessions = [policy] + [policy.session() for _ in envs[1:]]  # type: ignore[attr-defined]
        out: list[EpisodeResult] = []
        # tqdm's bar is off when not a terminal
        bar = tqdm(total=len(indices), desc=f"eval {task}", unit="episode", disable=None)
        # Waves of `width` episodes that start together, so their chunks fall due on the same steps.
        for start in range(0, len(indices), width):
            wave = [
                _Rollout(env, session, k, seed + k, videos if k < n_videos else None, episode_noise)
                for env, session, k in zip(envs, sessions, indices[start : start + width])
            ]
            while active := [r for r in wave if not r.done]:
                if width == 1:
                    active[0].step_alone()
                else:
                    _step_together(active)
                bar.update(sum(r.done for r in active))
            out += [r.result() for r in wave]
        bar.close()
        return out


def start_episode(policy: PolicyLike, episode_seed: int | None) -> None:
    """`policy.reset()`, handing `episode_seed` to a policy whose reset takes one (PolicyRuntime: the
    episode's sampler noise is then its own); None resets without it."""
    if episode_seed is not None and "episode_seed" in inspect.signature(policy.reset).parameters:
        policy.reset(episode_seed=episode_seed)
    else:
        policy.reset()


class _Rollout:
    """One episode in progress: its environment, policy (session), latest observation, and video frames."""

    def __init__(
        self,
        env: Any,
        policy: PolicyLike,
        episode: int,
        seed: int,
        video_dir: Path | None,
        episode_noise: bool = True,
    ) -> None:
        from deco.eval.video import compose_frame

        self.compose_frame = compose_frame
        self.t0 = time.perf_counter()
        self.env, self.policy, self.episode, self.seed, self.video_dir = env, policy, episode, seed, video_dir
        self.obs, self.info = env.reset(seed=seed)
        start_episode(policy, seed if episode_noise else None)
        self.keep = declared_keys(policy)  # a policy that declares its input features is shown only those
        self.title = f"{env.task.name}   episode {episode}, seed {seed}"
        self.frames = None if video_dir is None else [compose_frame(self.obs, self.info, title=self.title)]
        self.error: str | None = None
        self.done = False

    def observation(self) -> dict:
        return select_keys(self.obs, self.keep)

    def act(self, action: Any) -> None:
        """Execute one action (the episode ends on termination, truncation or an error)."""
        try:
            action = np.asarray(action, dtype=np.float64)
            self.obs, _, terminated, truncated, self.info = self.env.step(action)
        except Exception as e:
            self.fail(e)
            return
        if self.frames is not None:
            self.frames.append(self.compose_frame(self.obs, self.info, title=self.title))
        self.done = bool(terminated or truncated)

    def step_alone(self) -> None:
        try:
            action = self.policy.select_action(self.observation())
        except Exception as e:  # a failing policy is a failed episode, reported, not a crashed evaluation
            self.fail(e)
            return
        self.act(action)

    def fail(self, e: Exception) -> None:
        log.error("episode %d (seed %d): policy or environment failed", self.episode, self.seed, exc_info=e)
        self.error = f"{type(e).__name__}: {e}"
        self.done = True

    def result(self) -> EpisodeResult:
        env, info, error = self.env, self.info, self.error
        video = None
        if self.frames is not None:  # this episode is filmed (video_dir given)
            from deco.sim.video import write_video

            status = "success" if info["success"] and error is None else "fail"
            name = f"episode_{self.episode:03d}_seed{self.seed}_{status}.mp4"
            video = str(write_video(self.video_dir / name, self.frames))
        success = bool(info["success"]) and error is None
        failure = "error" if error is not None else None if success else (info.get("failure") or "timeout")
        reached = info.get("stages_reached")
        if reached is not None and len(reached) != len(info["stages"]):
            raise ValueError(
                f"the simulator's stages_reached has {len(reached)} entries for the {len(info['stages'])} "
                f"stages {list(info['stages'])}"
            )
        return EpisodeResult(
            episode=self.episode,
            seed=self.seed,
            success=success,
            stage=int(info["stage"]),
            stages=tuple(info["stages"]),
            failure=failure,
            steps=int(env.steps),
            seconds=time.perf_counter() - self.t0,
            video=video,
            error=error,
            stages_reached=None if reached is None else tuple(bool(x) for x in reached),
            rate_limited_steps=int(info.get("rate_limited_steps", 0)),
            first_touch=info.get("first_touch"),
            peak_pad_force=dict(info.get("peak_pad_force") or {}),
            drawn={k: float(v) for k, v in (info.get("drawn") or {}).items()},
            measures={k: float(v) for k, v in (info.get("measures") or {}).items()},
        )


def _step_together(rollouts: list[_Rollout]) -> None:
    """One step of several episodes whose policies are sessions of one PolicyRuntime: the chunks that
    are due are sampled in one forward."""
    from deco.runtime import select_actions

    # An episode whose observation the policy refuses fails alone, at the step where it would fail run
    # one at a time (a session checks what it observes when its chunk is due), and the others go on.
    ready, observations = [], []
    for r in rollouts:
        obs = r.observation()
        try:
            if r.policy.needs_chunk():  # type: ignore[union-attr]
                r.policy.check_observation(obs)  # type: ignore[union-attr]
        except Exception as e:
            r.fail(e)
            continue
        ready.append(r)
        observations.append(obs)
    if not ready:
        return
    try:
        actions = select_actions([r.policy for r in ready], observations)  # type: ignore[misc]
    except Exception as e:  # every episode of the forward fails: which one's input broke it is not known
        for r in ready:
            r.fail(e)
        return
    for r, action in zip(ready, actions):
        r.act(action)
