"""Closed-loop evaluation in DECO-Sim: roll a policy out for N seeded episodes, optionally in parallel.

A policy is anything with `reset()` and `select_action(obs) -> array [28]` taking the environment's
observation dict (`deco.runtime.PolicyRuntime` and the scripted experts both qualify). A policy with a
`features` mapping (deco's PolicyRuntime) gets only the observation keys it names, so a vision-only
checkpoint runs in the tactile simulator. It is built per
worker process by `policy_factory(env)`, which must be picklable when `workers > 1` (a module-level
function or a `functools.partial` of one). Episode k runs `env.reset(seed + k)`, whatever the worker count,
so results do not depend on how episodes are spread over processes.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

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
    seconds: float  # wall time of the episode, policy included
    video: str | None = None
    error: str | None = None
    # Per stage, whether that stage's own condition held at some step (the simulator's "stages_reached");
    # None when the simulator did not report it, and the cumulative `stage` is all there is.
    stages_reached: tuple[bool, ...] | None = None
    # Steps at which the simulator slowed a joint target that moved faster than its servos allow.
    rate_limited_steps: int = 0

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
) -> list[EpisodeResult]:
    """Run `episodes` episodes of `task`; returns one result per episode, in episode order.

    Videos of the first `n_videos` episodes (camera views with the tactile pads as heat maps beside
    them) go to `video_dir` when it is given, which needs `render=True`.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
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
) -> list[EpisodeResult]:
    from deco.sim.env import DecoSimEnv

    with DecoSimEnv(task, image_size=image_size, render=render, max_steps=max_steps) as env:
        from tqdm.auto import tqdm

        policy = policy_factory(env)
        out = []
        for k in tqdm(indices, desc=f"eval {task}", unit="episode", disable=None):  # off when not a terminal
            want_video = video_dir is not None and k < n_videos
            out.append(_run_episode(env, policy, k, seed + k, Path(video_dir) if want_video else None))
        return out


def _run_episode(
    env: Any, policy: PolicyLike, episode: int, seed: int, video_dir: Path | None
) -> EpisodeResult:
    from deco.eval.video import compose_frame

    t0 = time.perf_counter()
    obs, info = env.reset(seed=seed)
    policy.reset()
    # A policy that declares its input features (deco's Policy does) is shown only those: the simulator
    # always produces touch, and a vision-only policy rightly refuses keys it was not trained on.
    features = getattr(policy, "features", None)
    keep = set(features) if isinstance(features, Mapping) else None
    title = f"{env.task.name}   episode {episode}, seed {seed}"
    frames = [compose_frame(obs, info, title=title)] if video_dir is not None else None
    error = None
    while True:
        try:
            seen = obs if keep is None else {k: v for k, v in obs.items() if k in keep}
            action = np.asarray(policy.select_action(seen), dtype=np.float64)
            obs, _, terminated, truncated, info = env.step(action)
        except Exception as e:  # a failing policy is a failed episode, reported, not a crashed evaluation
            log.exception("episode %d (seed %d): policy or environment failed", episode, seed)
            error = f"{type(e).__name__}: {e}"
            break
        if frames is not None:
            frames.append(compose_frame(obs, info, title=title))
        if terminated or truncated:
            break
    video = None
    if frames is not None:
        from deco.sim.video import write_video

        status = "success" if info["success"] and error is None else "fail"
        video = str(write_video(video_dir / f"episode_{episode:03d}_seed{seed}_{status}.mp4", frames))
    success = bool(info["success"]) and error is None
    failure = "error" if error is not None else None if success else (info.get("failure") or "timeout")
    reached = info.get("stages_reached")
    if reached is not None and len(reached) != len(info["stages"]):
        raise ValueError(
            f"the simulator's stages_reached has {len(reached)} entries for the {len(info['stages'])} stages "
            f"{list(info['stages'])}"
        )
    return EpisodeResult(
        episode=episode,
        seed=seed,
        success=success,
        stage=int(info["stage"]),
        stages=tuple(info["stages"]),
        failure=failure,
        steps=int(env.steps),
        seconds=time.perf_counter() - t0,
        video=video,
        error=error,
        stages_reached=None if reached is None else tuple(bool(x) for x in reached),
        rate_limited_steps=int(info.get("rate_limited_steps", 0)),
    )
