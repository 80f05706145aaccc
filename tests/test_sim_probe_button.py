"""`probe_button`: the class is felt and not seen; the right button succeeds and a wrong one fails."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from deco.sim.env import DecoSimEnv
from deco.sim.experts import make_expert
from deco.sim.experts.base import hand_force
from deco.sim.experts.probe_button import CLASS_FORCE, ProbeButtonExpert
from deco.sim.robot import home_action
from deco.sim.tasks.probe_button import CLASSES
from test_sim_tasks import _rollout

# Seeds 0, 2 and 5 draw the classes soft, medium and hard (checked below).
ONE_PER_CLASS = {0: 0, 2: 1, 5: 2}


def _on_read(monkeypatch, record) -> None:
    """Call record(expert) each time the probe_button expert reads the pads and chooses its button."""
    choose = ProbeButtonExpert._choose

    def spy(self):
        record(self)
        return choose(self)

    monkeypatch.setattr(ProbeButtonExpert, "_choose", spy)


def test_the_pads_tell_the_class_where_the_cameras_and_joints_do_not(monkeypatch):
    """At the moment the expert decides, the pads' force differs between the classes by more than twice,
    while the sample's cap (what the cameras see) lies within 1 mm and the measured palm within 1 mm (0.5
    at a13652e's successor; a camera pixel spans several millimetres)."""
    env = DecoSimEnv("probe_button", render=False)
    palm = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_SITE, "right_palm")
    seen: dict[int, tuple[float, float, float]] = {}

    def record(expert):
        task, d = expert.env.task, expert.env.data
        seen[task.stiffness_class] = (
            hand_force(expert.obs, "right"),
            task.probe_depth(d),
            d.site_xpos[palm][2],
        )

    _on_read(monkeypatch, record)
    for seed, cls in ONE_PER_CLASS.items():
        info = _rollout(env, make_expert(env), seed)
        assert env.task.stiffness_class == cls and info["success"], (seed, info)
    force, depth, palm_z = (np.array([seen[c][i] for c in range(len(CLASSES))]) for i in range(3))
    assert np.all(force[1:] > 2 * force[:-1]), force
    assert force[0] < CLASS_FORCE[0] < force[1] < CLASS_FORCE[1] < force[2]
    assert np.ptp(depth) < 1e-3 and np.ptp(palm_z) < 1e-3, (depth, palm_z)


def test_the_joints_barely_tell_the_class(monkeypatch):
    """The load bends the right arm a little under its position servo, most at the wrist. At the read, the
    class means of every measured joint lie within 3.3 of its spread within a class (over the draws of the
    targets' places): 2.9 at this design (10 mrad at the wrist, whose spread is 3.5 mrad); 3.7 at 200 /
    800 / 2400 N/m with a 1 N preload, 7 at 100 / 1000 / 5000, where a vision-only policy chose the hard
    button for half the hard samples (the logbook's `probe_button` sections)."""
    env = DecoSimEnv("probe_button", render=False)
    states: dict[int, list[np.ndarray]] = {}

    def record(expert):
        states.setdefault(expert.env.task.stiffness_class, []).append(
            np.asarray(expert.obs["observation.state"])
        )

    _on_read(monkeypatch, record)
    for seed in range(30):
        expert = make_expert(env)
        obs, _ = env.reset(seed=seed)
        expert.reset()
        n = sum(map(len, states.values()))
        while sum(map(len, states.values())) == n:
            obs, *_ = env.step(expert.select_action(obs))
    means = np.stack([np.mean(states[c], axis=0) for c in range(len(CLASSES))])
    spread = np.mean([np.std(states[c], axis=0) for c in range(len(CLASSES))], axis=0)
    # the flat hands' joints and the head's move by microradians (1e-6 between the classes): nothing a
    # network sees after normalising by the demonstrations' spread (1e-4) or an encoder resolves
    moving = spread > 1e-3
    z = np.ptp(means, axis=0)[moving] / spread[moving]
    assert z.max() < 3.3, z.round(2)


def test_a_fixed_button_succeeds_on_its_own_class_and_fails_at_once_on_the_others():
    env = DecoSimEnv("probe_button", render=False)
    for seed, cls in ONE_PER_CLASS.items():
        for button in range(len(CLASSES)):
            info = _rollout(env, make_expert(env, blind={"button": float(button)}), seed)
            assert env.task.measures(env.model, env.data)["first_button"] == button
            if button == cls:
                assert info["success"], (seed, button, info)
            else:
                assert not info["success"] and info["failure"] == "wrong_button", (seed, button, info)
                assert info["stages_reached"] == [True, False]


@pytest.mark.parametrize("seed", [0, 1])
def test_the_class_changes_nothing_but_the_spring(seed):
    """Drawn alike, the scenes of two classes stand and render alike at rest: the class is in the cap's
    spring only, whose preload is the same in every class (without it the soft cap sags 2 mm more)."""

    def at_rest(stiffer: float) -> tuple[float, list[np.ndarray]]:
        with DecoSimEnv("probe_button", render=True, image_size=(48, 64)) as env:
            env.reset(seed=seed)
            task = env.task
            env.model.jnt_stiffness[task.sample_joint] *= stiffer
            env.model.qpos_spring[task.sample_qadr] /= stiffer
            for _ in range(3):
                obs, *_ = env.step(home_action())
            views = [obs[k] for k in ("observation.images.left", "observation.images.right")]
            return task.probe_depth(env.data), views

    (soft_depth, soft), (hard_depth, hard) = at_rest(1.0), at_rest(12.0)
    assert soft_depth == pytest.approx(hard_depth, abs=1e-5)
    for a, b in zip(soft, hard):
        assert np.array_equal(a, b)


def test_the_probing_hand_leaves_for_its_button_at_once(monkeypatch):
    """A policy re-plans every few control steps: a wait after the read, or a slow start, looks the same
    in every class, and the policies stalled there (results/learning-probe). Four steps after the read
    the right palm has covered 2 cm towards its button, and the three classes' palms lie apart from each
    other by more than that: the first chunk after the read already carries the decision."""
    env = DecoSimEnv("probe_button", render=False)
    palm = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_SITE, "right_palm")
    read: dict[str, object] = {}
    moved: dict[int, np.ndarray] = {}

    def record(expert):
        read["step"], read["palm"] = expert.env.steps, expert.env.data.site_xpos[palm].copy()

    _on_read(monkeypatch, record)
    for seed, cls in ONE_PER_CLASS.items():
        expert = make_expert(env)
        obs, _ = env.reset(seed=seed)
        expert.reset()
        while "step" not in read or env.steps < read["step"] + 4:
            obs, *_ = env.step(expert.select_action(obs))
        moved[cls] = (env.data.site_xpos[palm] - read["palm"])[:2]
        assert np.linalg.norm(moved[cls]) > 0.02, seed
        read.clear()
    for a in range(len(CLASSES)):
        for b in range(a):
            assert np.linalg.norm(moved[a] - moved[b]) > 0.02, moved
