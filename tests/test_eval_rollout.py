"""The closed-loop harness, driven by the scripted expert (a policy with the real Policy's interface)."""

from __future__ import annotations

import functools
import json
from collections import defaultdict

import av
import numpy as np
import pytest

import deco.eval.rollout as rollout
import deco.sim  # noqa: F401
from deco.cli import main
from deco.eval.commands import untrained_task_warning
from deco.eval.report import write_report
from deco.eval.rollout import checkpoint_policy, expert_factory, run_episodes
from deco.sim.robot import home_action
from test_runtime import make_checkpoint


class HoldStill:
    """Never moves: every episode must end in a timeout."""

    def reset(self) -> None:
        self.calls = 0

    def select_action(self, obs: dict) -> np.ndarray:
        assert set(obs) >= {"observation.state", "observation.tactile.left", "task_index"}
        return home_action()


class Broken:
    def reset(self) -> None:
        pass

    def select_action(self, obs: dict) -> np.ndarray:
        return np.zeros(5)  # wrong action size: the environment refuses it


class VisionOnly(HoldStill):
    """Declares its input features like deco's Policy: the harness must not show it the taxels."""

    features = {"observation.state": None, "observation.images.left": None, "task_index": None}

    def select_action(self, obs: dict) -> np.ndarray:
        assert set(obs) == set(self.features), sorted(obs)
        return home_action()


def vision_only(env) -> VisionOnly:
    return VisionOnly()


def hold_still(env) -> HoldStill:
    return HoldStill()


def broken(env) -> Broken:
    return Broken()


def test_expert_episodes_succeed_with_videos(tmp_path):
    results = run_episodes(expert_factory, "lid_press", 2, seed=3, video_dir=tmp_path, n_videos=1,
                           image_size=(48, 64))  # fmt: skip
    assert [r.episode for r in results] == [0, 1] and [r.seed for r in results] == [3, 4]
    assert all(r.success and r.failure is None and r.stage == 3 for r in results)
    assert all(r.to_json()["stages_reached"] == [True, True, True] for r in results)
    assert results[0].video is not None and results[1].video is None
    with av.open(results[0].video) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(frames) == results[0].steps + 1  # the reset frame and one per step
    assert frames[0].shape[0] >= 48 and frames[0].shape[1] > 2 * 64  # both views and the heat maps
    paths = write_report(results, tmp_path, task="lid_press")
    info = json.loads(paths["eval_info"].read_text())
    assert info["summary"]["successes"] == 2 and len(info["episodes"]) == 2
    # Each episode's drawn parameters and measures travel into the report, for benchmarks/touch_tracking.py.
    first = info["episodes"][0]
    assert set(first["drawn"]) == {"box_x", "box_y", "stop_stiffness"}
    assert (
        set(first["measures"]) == {"deepest_past_stop", "peak_press_force"}
        and first["measures"]["deepest_past_stop"] > 0
    )


def test_failures_are_classified():
    timeouts = run_episodes(hold_still, "pick_place", 1, seed=0, render=False, max_steps=5)
    assert timeouts[0].failure == "timeout" and not timeouts[0].success and timeouts[0].steps == 5
    vision = run_episodes(vision_only, "pick_place", 1, seed=0, image_size=(48, 64), max_steps=3)
    assert vision[0].failure == "timeout" and vision[0].error is None
    errors = run_episodes(broken, "pick_place", 1, seed=0, render=False)
    assert errors[0].failure == "error" and "28 joint targets" in errors[0].error


def test_workers_give_the_same_results_as_one_process():
    one = run_episodes(expert_factory, "lid_press", 2, seed=0, render=False)
    two = run_episodes(expert_factory, "lid_press", 2, seed=0, workers=2, render=False)
    assert [(r.seed, r.success, r.stage, r.steps) for r in one] == [
        (r.seed, r.success, r.stage, r.steps) for r in two
    ]


def test_batched_episodes_are_the_episodes_one_at_a_time(tmp_path, monkeypatch):
    """Episodes side by side (waves of 2, then 1) execute the actions they execute one at a time."""
    executed = defaultdict(list)
    act = rollout._Rollout.act

    def spy(self, action):
        executed[(batch, self.episode)].append(np.asarray(action))
        act(self, action)

    monkeypatch.setattr(rollout._Rollout, "act", spy)
    factory = functools.partial(
        checkpoint_policy, str(make_checkpoint(tmp_path / "ckpt")), None, n_action_steps=2
    )
    job = dict(seed=5, image_size=(48, 64), max_steps=7, n_videos=1)
    results = {}
    for batch in (1, 2):
        results[batch] = run_episodes(
            factory, "pick_place", 3, video_dir=tmp_path / f"v{batch}", batch_size=batch, **job
        )
    one, two = (
        [(r.episode, r.seed, r.success, r.stage, r.failure, r.steps) for r in results[b]] for b in (1, 2)
    )
    assert one == two == [(k, 5 + k, False, 0, "timeout", 7) for k in range(3)]
    for k in range(3):
        np.testing.assert_allclose(np.stack(executed[2, k]), np.stack(executed[1, k]), rtol=1e-5, atol=1e-5)
    assert not np.allclose(executed[1, 0], executed[1, 1])  # the episodes are not one another's copies
    assert [r.video is not None for r in results[2]] == [True, False, False]


def test_a_refused_observation_fails_its_own_episode_and_not_its_batch(tmp_path, monkeypatch):
    """Side by side, the episode whose state the policy refuses (far outside the training range) fails with
    the error, at the step it would fail alone; the others run to their ends as they do alone."""
    observation = rollout._Rollout.observation

    def broken_state(self):
        obs = observation(self)
        if self.episode == 1 and self.env.steps >= 2:
            obs["observation.state"] = np.full_like(obs["observation.state"], 1e12)
        return obs

    monkeypatch.setattr(rollout._Rollout, "observation", broken_state)
    factory = functools.partial(
        checkpoint_policy, str(make_checkpoint(tmp_path / "ckpt")), None, n_action_steps=2
    )
    job = dict(seed=5, render=True, image_size=(48, 64), max_steps=6)
    ends = {
        b: [(r.failure, r.steps) for r in run_episodes(factory, "pick_place", 3, batch_size=b, **job)]
        for b in (1, 3)
    }
    assert ends[1] == ends[3] == [("timeout", 6), ("error", 2), ("timeout", 6)]


def test_batched_episodes_need_policy_sessions(tmp_path):
    with pytest.raises(ValueError, match="needs a policy with sessions"):
        run_episodes(expert_factory, "lid_press", 2, render=False, batch_size=2)
    with pytest.raises(ValueError, match="batch_size must be at least 1"):
        run_episodes(expert_factory, "lid_press", 2, render=False, batch_size=0)
    ckpt = make_checkpoint(tmp_path / "ckpt")
    with pytest.raises(SystemExit, match="compile a graph for every batch size"):
        main(
            [
                "eval",
                "--checkpoint",
                str(ckpt),
                "--task",
                "lid_press",
                "--batch",
                "2",
                "--backend",
                "torch-compile",
            ]
        )


def test_bad_arguments():
    with pytest.raises(KeyError, match="unknown DECO-Sim task"):
        run_episodes(expert_factory, "no_such_task", 1)
    with pytest.raises(ValueError, match="render"):
        run_episodes(expert_factory, "lid_press", 1, render=False, video_dir="x")


def test_sim_expert_command_prints_and_writes_the_report(tmp_path, capsys):
    assert main(["sim", "expert", "--task", "lid_press", "--episodes", "2", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "2/2" in out and "Wilson" in out
    assert (tmp_path / "eval_info.json").is_file() and (tmp_path / "summary.md").is_file()


def test_eval_command_refuses_a_missing_checkpoint(tmp_path):
    with pytest.raises(SystemExit, match="not a directory"):
        main(["eval", "--checkpoint", str(tmp_path / "nope"), "--task", "lid_press", "--episodes", "1"])


def test_warns_when_the_task_index_was_never_trained(tmp_path, capsys):
    stats = {"task_names": ["pick_place", "lid_press"], "task_indices": [0]}
    (tmp_path / "normalization.json").write_text(json.dumps(stats))
    warning = untrained_task_warning(tmp_path, None, "lid_press")
    assert warning is not None and "task index 1" in warning and "0 (pick_place)" in warning
    assert untrained_task_warning(tmp_path, None, "pick_place") is None
    (tmp_path / "normalization.json").write_text(
        json.dumps({"task_names": ["x"]})
    )  # written before the record
    assert untrained_task_warning(tmp_path, None, "lid_press") is None


def test_each_episode_samples_noise_of_its_own(tmp_path, monkeypatch):
    """A seeded policy's episodes draw different noise, the same again on the same seeds (one at a time or
    side by side, so two policies evaluated on those seeds draw alike); `episode_noise=False` restarts one
    stream every episode, and every episode then draws the same."""
    from deco.runtime import PolicyRuntime

    drawn: list[np.ndarray] = []
    draw = PolicyRuntime.draw_noise

    def spy(self, generator=None):
        noise = draw(self, generator)
        drawn.append(noise.numpy().copy())
        return noise

    monkeypatch.setattr(PolicyRuntime, "draw_noise", spy)
    factory = functools.partial(
        checkpoint_policy, str(make_checkpoint(tmp_path / "ckpt")), None, n_action_steps=2
    )
    job = dict(seed=5, image_size=(48, 64), max_steps=2, n_videos=0)
    runs = {}
    for name, kwargs in {
        "own": {},
        "again": {},
        "side by side": {"batch_size": 3},
        "same": {"episode_noise": False},
    }.items():
        drawn.clear()
        run_episodes(factory, "pick_place", 3, **job, **kwargs)
        runs[name] = np.stack(drawn)
    assert runs["own"].shape[0] == 3  # one chunk per episode
    assert not np.allclose(runs["own"][0], runs["own"][1]) and not np.allclose(runs["own"][1], runs["own"][2])
    np.testing.assert_array_equal(runs["own"], runs["again"])
    np.testing.assert_array_equal(runs["own"], runs["side by side"])
    np.testing.assert_array_equal(runs["same"][0], runs["same"][1])
    np.testing.assert_array_equal(runs["same"][0], runs["same"][2])
