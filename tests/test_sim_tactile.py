"""Taxels from contacts: zero without contact, rising on the pads in contact, integers in [0, 4095]."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import deco.sim  # noqa: F401
from deco.constants import INSPIRE_HAND, tactile_key
from deco.sim.env import DecoSimEnv
from deco.sim.experts import make_expert
from deco.sim.robot import pad_geom_name
from deco.sim.tactile import GAIN, _convex_hull, _distance_to_hull


def _pads_touching(env: DecoSimEnv, side: str) -> set[str]:
    m, d = env.model, env.data
    names = {m.geom(pad_geom_name(side, p.name)).id: p.name for p in INSPIRE_HAND.pads}
    out = set()
    for i in range(d.ncon):
        for g in d.contact[i].geom:
            if int(g) in names:
                out.add(names[int(g)])
    return out


def _pad_sums(taxels: np.ndarray) -> dict[str, float]:
    return {p.name: float(taxels[INSPIRE_HAND.pad_slice(p.name)].sum()) for p in INSPIRE_HAND.pads}


@pytest.fixture(scope="module")
def grasp():
    """The pick_place expert's right hand closed on the block, and the readings before it touched."""
    env = DecoSimEnv("pick_place", render=False)
    expert = make_expert(env)
    obs, _ = env.reset(seed=3)
    expert.reset()
    before = obs[tactile_key("right")].copy()
    for _ in range(64):  # approach, descend, swing the thumb, close: the block is held
        obs, *_ = env.step(expert.select_action(obs))
    yield env, obs, before
    env.close()


def test_scripted_grasp_raises_contacting_pads_and_leaves_the_rest_at_zero(grasp):
    env, obs, before = grasp
    assert before.sum() == 0  # the hand touched nothing at the start
    taxels = obs[tactile_key("right")]
    assert taxels.shape == (INSPIRE_HAND.num_taxels,) and taxels.dtype == np.float32
    assert np.all(taxels == np.round(taxels)) and taxels.min() >= 0 and taxels.max() <= 4095
    sums = _pad_sums(taxels)
    touching = _pads_touching(env, "right")
    pressed = {name for name, s in sums.items() if s > 0}
    assert len(pressed) >= 2, sums  # at least fingers and thumb on opposite faces
    assert pressed <= touching, (pressed, touching)  # a pad reads only where a contact is
    for name in set(sums) - touching:
        assert sums[name] == 0, name
    assert any(p.startswith("thumb") for p in pressed) and any(not p.startswith("thumb") for p in pressed)
    # The left hand holds the plate's handle: its readings are independent of the right hand's.
    assert obs[tactile_key("left")].sum() > 0


def test_pressing_harder_reads_higher():
    """The pads follow the force the hand puts on the lid: its spring plus what its stop takes."""
    env = DecoSimEnv("lid_press", render=False)
    expert = make_expert(env)
    obs, _ = env.reset(seed=4)
    expert.reset()
    task, pads, true = env.task, [], []
    for _ in range(140):
        obs, _, terminated, truncated, _ = env.step(expert.select_action(obs))
        felt = float(obs[tactile_key("right")].sum()) / GAIN
        if felt > 0:
            pads.append(felt)
            true.append(task.lid_force(env.data))
        if terminated or truncated:
            break
    env.close()
    pads, true = np.array(pads), np.array(true)
    assert len(pads) > 20 and np.corrcoef(pads, true)[0, 1] > 0.9
    assert 0.5 < pads.max() / true.max() < 1.3


def test_hull_distance():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], dtype=float)
    hull = _convex_hull(square)
    assert len(hull) == 4
    q = np.array([[0.5, 0.5], [2.0, 0.5], [0.5, -1.0], [2.0, 2.0]])
    np.testing.assert_allclose(_distance_to_hull(q, square), [0.0, 1.0, 1.0, np.sqrt(2)], atol=1e-9)
    seg = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.0]])  # collinear points: a segment
    np.testing.assert_allclose(_distance_to_hull(np.array([[0.5, 1.0], [-1.0, 0.0]]), seg), [1.0, 1.0])
    np.testing.assert_allclose(_distance_to_hull(np.array([[3.0, 4.0]]), np.zeros((1, 2))), [5.0])


def test_missing_pad_geom_is_an_error():
    from deco.sim.tactile import TactileHands

    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom size='1 1 0.1' type='plane'/></worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match="left_pad_little_tip"):
        TactileHands(model)
