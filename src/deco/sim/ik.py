"""Arm inverse kinematics: damped least squares on the palm site's Jacobian (`mujoco.mj_jacSite`).

The solver works on its own `MjData`, so planning never disturbs the simulation. It solves position and
orientation together, with a null-space pull towards a rest posture that keeps the elbow where a person's
would be, and respects the joint limits.
"""

from __future__ import annotations

import mujoco
import numpy as np

from deco.constants import ARM_JOINTS
from deco.sim.robot import palm_site_name


def rotation_error(rot: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Axis-angle vector (world frame) that rotates `rot` onto `target` (both 3x3)."""
    q, qt, dq = np.zeros(4), np.zeros(4), np.zeros(3)
    mujoco.mju_mat2Quat(q, rot.ravel())
    mujoco.mju_mat2Quat(qt, target.ravel())
    mujoco.mju_subQuat(dq, qt, q)  # in the frame of `rot`
    return rot @ dq


class ArmIK:
    """IK for one arm's palm site; `solve` maps a target pose to 7 joint positions."""

    def __init__(self, model: mujoco.MjModel, side: str, damping: float = 0.05) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, palm_site_name(side))
        joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_{j}") for j in ARM_JOINTS]
        self.qadr = np.array([model.jnt_qposadr[j] for j in joints])
        self.dadr = np.array([model.jnt_dofadr[j] for j in joints])
        self.lo = model.jnt_range[joints, 0].copy()
        self.hi = model.jnt_range[joints, 1].copy()
        self.damping = damping
        self._jp = np.zeros((3, model.nv))
        self._jr = np.zeros((3, model.nv))

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Palm site position [3] and rotation [3, 3] at arm joints `q`."""
        self.data.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site].copy(), self.data.site_xmat[self.site].reshape(3, 3).copy()

    def solve(
        self,
        q0: np.ndarray,
        pos: np.ndarray,
        rot: np.ndarray | None = None,
        *,
        rest: np.ndarray | None = None,
        iters: int = 20,
        tol: float = 1e-4,
        rot_weight: float = 0.3,
    ) -> tuple[np.ndarray, float]:
        """Joint positions reaching `pos` (and `rot` if given) from `q0`; returns (q, position error m)."""
        q = np.clip(np.asarray(q0, dtype=np.float64).copy(), self.lo, self.hi)
        err = np.inf
        for _ in range(iters):
            p, r = self.forward(q)
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_jacSite(self.model, self.data, self._jp, self._jr, self.site)
            e_pos = pos - p
            err = float(np.linalg.norm(e_pos))
            if rot is None:
                jac, e = self._jp[:, self.dadr], e_pos
            else:
                e_rot = rotation_error(r, rot) * rot_weight
                jac = np.vstack([self._jp[:, self.dadr], rot_weight * self._jr[:, self.dadr]])
                e = np.concatenate([e_pos, e_rot])
                if err < tol and np.linalg.norm(e_rot) < tol * 10:
                    break
            if rot is None and err < tol:
                break
            jjt = jac @ jac.T + (self.damping**2) * np.eye(len(e))
            dq = jac.T @ np.linalg.solve(jjt, e)
            if rest is not None:  # null-space pull towards the rest posture
                pinv = jac.T @ np.linalg.inv(jjt)
                dq += (np.eye(len(q)) - pinv @ jac) @ (0.02 * (rest - q))
            scale = max(1.0, np.abs(dq).max() / 0.3)  # keep each iteration's step small
            q = np.clip(q + dq / scale, self.lo, self.hi)
        return q, err
