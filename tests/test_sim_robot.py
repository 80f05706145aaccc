"""The DECO-Sim robot model: joint order, actuators, pads, mirror symmetry, position control."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import deco.sim  # noqa: F401
from deco.constants import INSPIRE_HAND, JOINT_NAMES, LEFT_ARM_SLICE, RIGHT_ARM_SLICE
from deco.sim.ik import ArmIK
from deco.sim.robot import (
    PHYSICS_STEPS_PER_CONTROL,
    TIMESTEP,
    home_action,
    joint_ranges,
    pad_specs,
    scene_xml,
)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(scene_xml())


def test_actuators_drive_the_28_joints_in_dataset_order(model):
    names = [model.actuator(i).name for i in range(model.nu)]
    assert names == list(JOINT_NAMES)
    for i, name in enumerate(JOINT_NAMES):
        assert model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT
        assert model.joint(model.actuator_trnid[i, 0]).name == name
    np.testing.assert_allclose(model.actuator_ctrlrange, joint_ranges())
    assert pytest.approx(1 / 30) == TIMESTEP * PHYSICS_STEPS_PER_CONTROL


def test_every_hand_has_the_17_inspire_pads_as_boxes(model):
    for side in ("left", "right"):
        specs = pad_specs(side)
        assert [s.pad for s in specs] == [p.name for p in INSPIRE_HAND.pads]
        assert sum(s.rows * s.cols for s in specs) == 1062
        for s in specs:
            g = model.geom(s.geom)
            assert g.type[0] == mujoco.mjtGeom.mjGEOM_BOX
            assert model.body(g.bodyid[0]).name.startswith(f"{side}_hand"), s.geom


def test_left_and_right_arms_mirror_each_other(model):
    home = home_action()
    left, right = ArmIK(model, "left"), ArmIK(model, "right")
    q = np.array([-0.3, 0.2, 0.4, -1.2, 0.3, -0.2, 0.25])
    pl, rl = left.forward(q)
    pr, rr = right.forward(q)
    mirror = np.diag([1.0, -1.0, 1.0])
    np.testing.assert_allclose(pl, mirror @ pr, atol=1e-9)
    # A mirrored frame: reflect the rotation and flip the handedness of its y axis.
    np.testing.assert_allclose(rl, mirror @ rr @ mirror, atol=1e-9)
    np.testing.assert_allclose(home[LEFT_ARM_SLICE], home[RIGHT_ARM_SLICE])


def test_ik_reaches_a_palm_down_pose(model):
    ik = ArmIK(model, "right")
    target = np.array([0.3, -0.15, 0.1])
    rot = np.diag([1.0, -1.0, -1.0])
    q, err = ik.solve(home_action()[RIGHT_ARM_SLICE], target, rot, iters=100)
    p, r = ik.forward(q)
    assert err < 1e-3 and np.linalg.norm(p - target) < 1e-3
    assert np.abs(r - rot).max() < 1e-2


def test_position_actuators_track_targets_and_fingers_are_coupled(model):
    data = mujoco.MjData(model)
    qadr = [model.jnt_qposadr[model.joint(n).id] for n in JOINT_NAMES]
    target = home_action()
    target[JOINT_NAMES.index("right_elbow")] = -2.0  # flex: the hand rises clear of the table
    target[JOINT_NAMES.index("right_hand_index")] = 1.0
    target[JOINT_NAMES.index("head_yaw")] = 0.3
    data.qpos[qadr] = home_action()
    data.ctrl[:] = target
    for _ in range(60 * PHYSICS_STEPS_PER_CONTROL):  # two seconds
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.qpos[qadr], target, atol=0.03)
    prox = data.qpos[model.jnt_qposadr[model.joint("right_hand_index").id]]
    dist = data.qpos[model.jnt_qposadr[model.joint("right_hand_index_distal").id]]
    assert dist == pytest.approx(1.1 * prox, abs=0.02)
