"""Tasks and experts: the experts succeed on seeded episodes; success needs what the task says it needs."""

from __future__ import annotations

import numpy as np
import pytest

import deco.sim  # noqa: F401
from deco.constants import RIGHT_ARM_SLICE, RIGHT_HAND_SLICE, tactile_key
from deco.sim.env import DecoSimEnv
from deco.sim.expert import HAND_FLAT, PALM_DOWN, ScriptedExpert


def _rollout(env, policy, seed):
    obs, info = env.reset(seed=seed)
    policy.reset()
    while True:
        obs, _, terminated, truncated, info = env.step(policy.select_action(obs))
        if terminated or truncated:
            return info


@pytest.mark.parametrize("task", ["pick_place", "lid_press"])
def test_expert_succeeds_on_seeded_episodes(task):
    env = DecoSimEnv(task, render=False)
    expert = env.task.make_expert(env)
    infos = [_rollout(env, expert, seed) for seed in (11, 12, 13)]
    assert all(i["success"] for i in infos), infos
    assert all(i["stage"] == len(env.stages) for i in infos)
    assert all(i["step"] <= 200 for i in infos)  # short episodes: a few seconds at 30 Hz


def test_pick_place_randomises_the_scene():
    env = DecoSimEnv("pick_place", render=False)
    starts = []
    for seed in range(3):
        env.reset(seed=seed)
        starts.append(np.concatenate([env.data.xpos[env.task.block], env.data.xpos[env.task.plate]]))
    assert np.ptp(np.stack(starts), axis=0)[[0, 1, 3, 4]].min() > 1e-3


class GentlePresser(ScriptedExpert):
    """Presses the lid onto its stop with a force below the latch threshold, then lets go."""

    def script(self):
        task = self.env.task
        d = self.env.data
        above = d.xpos[task.lid].copy()
        above[0] -= 0.01
        above[2] = task.lid_top(d) + 0.06
        start = self.pose["right"][0]
        yield from self.move(
            10, right=(np.array([start[0], start[1], above[2]]), PALM_DOWN), right_hand=HAND_FLAT
        )
        yield from self.move(20, right=(above, PALM_DOWN))
        pos = above.copy()
        while d.qpos[task.qadr] > -0.0145 or self.obs is None:  # down to the stop, no further
            pos[2] -= 0.002
            yield from self.move(1, right=(pos, PALM_DOWN))
        yield from self.hold(3)
        self.felt = float(np.asarray(self.obs[tactile_key("right")]).sum())
        yield from self.move(15, right=(above, PALM_DOWN))
        yield from self.hold(30)


def test_lid_latches_only_when_pressed_hard_enough():
    env = DecoSimEnv("lid_press", render=False, max_steps=120)
    gentle = GentlePresser(env)
    info = _rollout(env, gentle, seed=5)
    assert not info["success"] and info["stage"] == 1  # the lid went down ...
    assert not env.task.latched and env.data.qpos[env.task.qadr] > -0.002  # ... and sprang back up
    assert gentle.felt > 0  # the pads felt the press
    expert = env.task.make_expert(env)
    assert _rollout(env, expert, seed=5)["success"]  # same episode, the tactile expert presses to 24 N
    assert env.task.latched and env.task.peak_force >= env.task.latch_force


def test_expert_action_layout():
    env = DecoSimEnv("lid_press", render=False)
    expert = env.task.make_expert(env)
    obs, _ = env.reset(seed=0)
    expert.reset()
    a = expert.select_action(obs)
    assert a.shape == (28,) and a.dtype == np.float32
    for _ in range(40):
        a = expert.select_action(obs)
        obs, *_ = env.step(a)
    np.testing.assert_allclose(a[RIGHT_HAND_SLICE], HAND_FLAT, atol=1e-6)
    assert np.abs(a[RIGHT_ARM_SLICE] - obs["observation.state"][RIGHT_ARM_SLICE]).max() < 0.2
