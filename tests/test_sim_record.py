"""Demonstrations: recorded by the experts, read back by the dataset readers with the expected shapes."""

from __future__ import annotations

import numpy as np
import pytest

import deco.sim  # noqa: F401
from deco.cli import main
from deco.constants import ACTION, OBS_STATE, TASK_INDEX, tactile_key
from deco.data import open_dataset
from deco.data.viz import task_label
from deco.sim.record import record_demos

SIZE = (48, 64)


def _check_source(src, episodes: int, task_index: int) -> np.ndarray:
    """Shapes and content of what a reader returns for recorded demos; returns episode 0's tactile."""
    assert src.num_episodes == episodes
    assert src.cameras == ("left", "right") and src.tactile_sensors == ("left", "right")
    arrays = src.episode_arrays(0)
    n = src.episode_lengths[0]
    assert 60 < n <= 200
    assert arrays[OBS_STATE].shape == (n, 28) and arrays[ACTION].shape == (n, 28)
    assert np.all(arrays[TASK_INDEX] == task_index) and src.episode_tasks == [task_index] * episodes
    for im in src.read_images(0, n // 2).values():
        assert im.shape == (*SIZE, 3) and im.dtype == np.uint8
    tac = arrays[tactile_key("right")]
    assert tac.shape == (n, 1062) and np.all(tac == np.round(tac)) and tac.max() <= 4095
    assert tac.sum(axis=1).max() > 0  # the press was felt
    return tac


def test_record_deco50_round_trip(tmp_path):
    out = tmp_path / "demos"
    summary = record_demos("lid_press", 2, out, fmt="deco50", seed=0, image_size=SIZE)
    assert summary["episodes"] == 2 and summary["failed_seeds"] == []
    assert sorted(p.name for p in out.iterdir()) == ["episode_000000", "episode_000001", "tasks.json"]
    src = open_dataset(out)
    _check_source(src, 2, task_index=1)
    # The task is named, not numbered, where `deco viz` and `deco eval` show it.
    assert src.task_names == ["pick_place", "lid_press"]  # up to the highest index recorded
    assert task_label(src, 1) == "lid_press (task 1)"
    arrays = src.episode_arrays(1)
    # Actions lead the state: the commanded palm goes down before the measured one follows.
    assert np.abs(arrays[ACTION] - arrays[OBS_STATE]).max() > 1e-3
    with pytest.raises(FileExistsError):
        record_demos("lid_press", 1, out, seed=0, image_size=SIZE)


def test_record_lerobot_through_the_cli(tmp_path):
    out = tmp_path / "lerobot"
    code = main(["sim", "record", "--task", "lid_press", "--episodes", "1", "--out", str(out),
                 "--format", "lerobot", "--image-size", *map(str, SIZE)])  # fmt: skip
    assert code == 0
    assert (out / "meta" / "info.json").is_file()
    _check_source(open_dataset(out), 1, task_index=1)


def test_task_names_that_disagree_are_an_error(tmp_path):
    from deco.data.deco50 import Deco50Source, write_episode, write_task_names
    from deco.data.errors import DatasetError

    n = 3
    arrays = dict(
        images={c: np.zeros((n, 8, 8, 3), np.uint8) for c in ("left", "right")},
        state=np.zeros((n, 28)),
        action=np.zeros((n, 28)),
        tactile={s: np.zeros((n, 1062)) for s in ("left", "right")},
    )
    for group in ("a", "b"):
        write_episode(tmp_path / group / "episode_000000", task_index=0, **arrays)
    write_task_names(tmp_path / "a", ["press"])
    assert Deco50Source(tmp_path).task_names == ["press"]
    write_task_names(tmp_path / "b", ["insert"])
    with pytest.raises(DatasetError, match="task 0 is 'press'"):
        Deco50Source(tmp_path)
    (tmp_path / "b" / "tasks.json").write_text("[1, 2]")
    with pytest.raises(DatasetError, match="unreadable task names"):
        Deco50Source(tmp_path)


def test_noise_injection_perturbs_the_executed_arms_and_records_the_experts_actions():
    from deco.sim.env import DecoSimEnv
    from deco.sim.experts import make_expert
    from deco.sim.record import ARM_JOINTS, run_expert_episode

    env = DecoSimEnv("lid_press", image_size=SIZE, render=True)
    executed = []
    step = env.step
    env.step = lambda a: (executed.append(np.array(a)), step(a))[1]
    expert = make_expert(env)
    clean = run_expert_episode(env, expert, seed=3)
    assert np.array_equal(np.stack(executed), clean.arrays()["action"])  # no noise: what was recorded ran
    executed.clear()
    noisy = run_expert_episode(env, expert, seed=3, action_noise=0.004, noise_hold=4)
    action = noisy.arrays()["action"]
    noise = np.stack(executed) - action
    others = np.setdiff1d(np.arange(28), ARM_JOINTS)
    assert np.all(noise[:, others] == 0)  # hands and head as the expert commands them
    assert 0.003 < noise[:, ARM_JOINTS].std() < 0.005
    blocks = noise[: len(noise) // 4 * 4].reshape(-1, 4, 28)
    assert np.allclose(blocks, blocks[:, :1], atol=1e-6) and not np.allclose(
        blocks[0], blocks[1]
    )  # a draw per 4 steps
    # the robot went elsewhere, and the frames hold what the expert commanded from there
    assert np.abs(noisy.arrays()["state"][40] - clean.arrays()["state"][40])[ARM_JOINTS].max() > 1e-3
    executed.clear()
    again = run_expert_episode(env, expert, seed=3, action_noise=0.004, noise_hold=4)
    assert np.array_equal(again.arrays()["action"], action)  # seeded by the episode
    with pytest.raises(ValueError, match="action_noise"):
        run_expert_episode(env, expert, seed=3, action_noise=-1.0)
    with pytest.raises(ValueError, match="noise_hold"):
        record_demos("lid_press", 1, "unused", action_noise=0.1, noise_hold=0)
    env.close()


def test_the_expert_takes_over_from_a_policy_at_the_first_touch_and_only_its_frames_are_kept(tmp_path):
    from deco.sim.env import DecoSimEnv
    from deco.sim.experts import make_expert
    from deco.sim.record import record_takeovers, run_expert_episode, run_takeover_episode, touched

    env = DecoSimEnv("plug_insert", image_size=SIZE, render=True)
    # The "policy": a touch-blind push far past every seat, which breaks the pins on its own.
    deep = make_expert(env, blind={"push_depth": 0.038, "push_step": 0.0004})
    alone = run_expert_episode(env, deep, seed=5)
    assert not alone.success
    first = next(i for i, obs in enumerate(alone.tactile_obs()) if touched(obs))
    ep = run_takeover_episode(env, deep, make_expert(env), seed=5)
    assert ep.success and ep.takeover == first  # the same path up to the pads' first reading
    assert len(ep) > 0 and touched(ep.tactile_obs()[0]) and len(alone) > len(ep)
    # From there the expert's own push: what it commands first continues from the measured posture.
    frames = ep.arrays()
    assert np.abs(frames["action"][0][:26] - frames["state"][0][:26]).max() < 0.05
    # Later: from a push too shallow for this seat, after the hand began to let go and lifted, the expert
    # comes back down, pushes on by touch and seats it.
    shallow = make_expert(env, blind={"push_depth": 0.006, "push_step": 0.0004})
    alone = run_expert_episode(env, shallow, seed=3)
    first = next(i for i, obs in enumerate(alone.tactile_obs()) if touched(obs))
    assert not alone.success
    late = run_takeover_episode(env, shallow, make_expert(env), seed=3, delay=40)
    assert late.success and late.takeover == first + 40 and not touched(late.tactile_obs()[0])
    with pytest.raises(ValueError, match="delay"):
        run_takeover_episode(env, shallow, make_expert(env), seed=3, delay=-1)
    env.close()
    # lid_press's expert takes over from a press too deep for its latch, and latches it
    env = DecoSimEnv("lid_press", image_size=SIZE, render=True)
    deep = make_expert(env, blind={"press_depth": 0.02, "retry_scale": 1.0})
    assert not run_expert_episode(env, deep, seed=0).success
    assert run_takeover_episode(env, deep, make_expert(env), seed=0).success
    env.close()
    pick = DecoSimEnv("pick_place", image_size=SIZE, render=False)
    with pytest.raises(NotImplementedError, match="cannot take over"):
        make_expert(pick).take_over()
    pick.close()
    with pytest.raises(ValueError, match="cannot take over"):
        record_takeovers(lambda env: None, "pick_place", 1, tmp_path / "x")
    args = ["sim", "takeover", "--task", "pick_place", "--checkpoint", "unused", "--episodes", "1"]
    assert main([*args, "--out", str(tmp_path / "x")]) == 2  # one line, no traceback
