"""DecoSimEnv: observation keys and shapes, seeding, action checks, truncation, the task registry."""

from __future__ import annotations

import numpy as np
import pytest

import deco.sim  # noqa: F401
from deco.constants import CAMERAS, OBS_STATE, STATE_DIM, TACTILE_SENSORS, TASK_INDEX, image_key, tactile_key
from deco.sim.env import DecoSimEnv
from deco.sim.robot import home_action
from deco.sim.tasks import TASKS, get_task


@pytest.fixture(scope="module")
def env():
    e = DecoSimEnv("pick_place", image_size=(48, 64), render=True)
    yield e
    e.close()


def test_observation_matches_the_dataset_keys(env):
    obs, info = env.reset(seed=0)
    for cam in CAMERAS:
        im = obs[image_key(cam)]
        assert im.shape == (48, 64, 3) and im.dtype == np.uint8
        assert im.std() > 5  # a real picture, not a blank buffer
    assert not np.array_equal(obs[image_key("left")], obs[image_key("right")])  # two viewpoints
    assert obs[OBS_STATE].shape == (STATE_DIM,) and obs[OBS_STATE].dtype == np.float32
    np.testing.assert_allclose(obs[OBS_STATE], home_action(), atol=0.02)
    for s in TACTILE_SENSORS:
        assert obs[tactile_key(s)].shape == (1062,) and obs[tactile_key(s)].dtype == np.float32
    assert obs[TASK_INDEX] == 0
    assert info["success"] is False and info["stage"] == 0
    assert info["stages"] == ("plate_moved", "block_lifted", "block_on_plate")


def test_same_seed_same_episode_and_seeds_differ(env):
    def run(seed):
        obs, _ = env.reset(seed=seed)
        start = env.data.xpos[env.task.block].copy()
        a = home_action()
        a[JOINT_INDEX] -= 0.3
        for _ in range(5):
            obs, *_ = env.step(a)
        return start, obs[OBS_STATE], obs[image_key("left")]

    s0, q0, im0 = run(7)
    s1, q1, im1 = run(7)
    s2, _, _ = run(8)
    np.testing.assert_array_equal(s0, s1)
    np.testing.assert_array_equal(q0, q1)
    np.testing.assert_array_equal(im0, im1)
    assert np.linalg.norm(s0[:2] - s2[:2]) > 1e-3


JOINT_INDEX = 16  # right elbow


def test_bad_actions_are_refused(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="28 joint targets"):
        env.step(np.zeros(27))
    bad = home_action()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="left_elbow"):
        env.step(bad)


def test_step_before_reset_and_truncation():
    e = DecoSimEnv("lid_press", render=False, max_steps=3)
    with pytest.raises(RuntimeError, match="reset"):
        e.step(home_action())
    e.reset(seed=0)
    for _ in range(3):
        obs, reward, terminated, truncated, info = e.step(home_action())
    assert truncated and not terminated and reward == 0.0
    assert info["failure"] == "timeout" and info["step"] == 3
    assert obs[TASK_INDEX] == 1 and image_key("left") not in obs
    with pytest.raises(RuntimeError, match="reset"):
        e.step(home_action())


def test_joint_targets_move_no_faster_than_the_servos_allow():
    """A jump of the elbow target is spread over steps at MAX_JOINT_SPEED; targets within it, and the hands,
    are applied exactly; without a limit the jump is applied at once."""
    from deco.constants import FPS
    from deco.sim.robot import MAX_JOINT_SPEED

    e = DecoSimEnv("plug_insert", render=False)
    e.reset(seed=0)
    home = home_action()
    a = home.copy()
    a[JOINT_INDEX] -= 0.5  # 0.5 rad in one step: 15 rad/s
    a[25] = 1.0  # a hand joint (right thumb rotation) jumps unhindered
    step = MAX_JOINT_SPEED / FPS
    for k in range(1, 4):
        _, _, _, _, info = e.step(a)
        ctrl = e.data.ctrl[e._actuators]
        assert ctrl[JOINT_INDEX] == pytest.approx(home[JOINT_INDEX] - k * step)
        assert ctrl[25] == 1.0
        assert info["rate_limited"] == 1 and info["rate_limited_steps"] == k
    small = e.data.ctrl[e._actuators].copy()
    small[JOINT_INDEX] -= 0.5 * step  # within the limit: applied bit for bit
    _, _, _, _, info = e.step(small)
    np.testing.assert_array_equal(e.data.ctrl[e._actuators], small)
    assert info["rate_limited"] == 0 and info["rate_limited_steps"] == 3
    e.reset(seed=0)
    assert e.step(home)[4]["rate_limited_steps"] == 0  # the count starts again with each episode

    free = DecoSimEnv("plug_insert", render=False, max_joint_speed=None)
    free.reset(seed=0)
    free.step(a)
    assert free.data.ctrl[free._actuators][JOINT_INDEX] == a[JOINT_INDEX]
    with pytest.raises(ValueError, match="max_speed"):
        DecoSimEnv("plug_insert", render=False, max_joint_speed=0.0)


def test_the_experts_never_meet_the_joint_speed_limit():
    """Every scripted expert moves its arms slower than the servos' limit, so the limit leaves demos as they
    were; a full episode of each task, checked on every step."""
    from deco.sim.experts import make_expert

    for task in TASKS:
        e = DecoSimEnv(task, render=False)
        obs, _ = e.reset(seed=3)
        expert = make_expert(e)
        expert.reset()
        done = False
        while not done:
            obs, _, terminated, truncated, info = e.step(expert.select_action(obs))
            done = terminated or truncated
        assert info["success"], task
        assert info["rate_limited_steps"] == 0, task


def test_first_touch_and_peak_pad_force_follow_the_pads():
    """The env reports the step, hand, palm speed and force of the pads' first reading, and each hand's peak
    force, as the observations' taxels give them; the plug_insert expert arrives under 1 mm per step."""
    from deco.sim.experts import make_expert
    from deco.sim.tactile import pad_force

    e = DecoSimEnv("plug_insert", render=False)
    obs, info = e.reset(seed=3)
    assert info["first_touch"] is None and info["peak_pad_force"] == {"left": 0.0, "right": 0.0}
    expert = make_expert(e)
    expert.reset()
    palm = e.model.site("right_palm").id
    first, peaks, done = None, {"left": 0.0, "right": 0.0}, False
    while not done:
        before = e.data.site_xpos[palm].copy()
        obs, _, terminated, truncated, info = e.step(expert.select_action(obs))
        done = terminated or truncated
        for side in peaks:
            peaks[side] = max(peaks[side], pad_force(obs[tactile_key(side)]))
        if first is None and pad_force(obs[tactile_key("right")]) > 0:
            first = (info["step"], 1000 * float(np.linalg.norm(e.data.site_xpos[palm] - before)))
            assert info["first_touch"]["step"] == first[0]
        elif first is None:
            assert info["first_touch"] is None
    assert info["success"]
    touch = info["first_touch"]
    assert touch["hand"] == "right" and touch["step"] == first[0] and touch["force"] > 0
    assert touch["speed"] == pytest.approx(first[1]) and 0.1 < touch["speed"] < 1.0
    assert info["peak_pad_force"] == pytest.approx(peaks) and 2.0 < peaks["right"] < 5.0
    _, info = e.reset(seed=4)
    assert info["first_touch"] is None and info["peak_pad_force"] == {"left": 0.0, "right": 0.0}


def test_registry_holds_real_tasks_and_suggests_names():
    assert set(TASKS) == {"pick_place", "lid_press", "plug_insert", "probe_button"}
    assert sorted(t.task_index for t in TASKS.values()) == [0, 1, 2, 3]
    for name in TASKS:
        task = get_task(name)
        assert task.max_steps <= 400 and len(task.stages) >= 2
    with pytest.raises(KeyError, match="did you mean 'lid_press'"):
        get_task("lid_pres")


@pytest.mark.parametrize("task", sorted(TASKS))
def test_cameras_see_the_scene_not_the_empty_background(task):
    """The head looks down far enough that every pixel of both views shows a geom (table, floor, arms,
    objects): no band of empty background, and the task's objects are in view."""
    import mujoco

    with DecoSimEnv(task, image_size=(48, 64), render=True) as e:
        e.reset(seed=0)
        r = mujoco.Renderer(e.model, 48, 64)
        r.enable_segmentation_rendering()
        try:
            for cam in CAMERAS:
                r.update_scene(e.data, camera=cam)
                geom = r.render()[..., 0]
                assert (geom < 0).mean() < 0.01, f"{cam}: {(geom < 0).mean():.0%} empty background"
                table = e.model.geom("table").id
                assert (geom == table).mean() > 0.4
        finally:
            r.close()
