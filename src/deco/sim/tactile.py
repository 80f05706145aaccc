"""Taxel readings from MuJoCo contacts: normal force only, scaled and clipped to integers 0-4095.

Why not MuJoCo's own `tactile` sensor: in MuJoCo 4.0 it reports penetration depth, and under MuJoCo's
soft contacts the steady-state depth is set by the solver's impedance, not by the load (a box of 50 g and
one of 400 g resting on a pad read the same depth). The Inspire pads are piezoresistive pressure sensors,
and the lid task needs a reading that grows with the pressing force, so we compute pressure directly:

1. every active contact touching a pad geom on its sensing face (contact normal within 60 degrees of the
   pad's +z) contributes its normal force (`mj_contactForce`);
2. the contacts of one (pad, other geom) pair form a contact patch, the convex hull of their points in the
   pad's plane (one point, a segment, or a polygon: MuJoCo reports face contacts as the patch's corners);
3. the pair's force is spread over the taxels by a Gaussian of the distance to that patch (zero inside),
   normalised so the taxels carry the whole force: a wide patch reads lower per taxel than a point;
4. raw = clip(round(gain * newtons per taxel), 0, 4095).

Pads that touch nothing read exactly zero. The taxel grid is `rows x cols` cells covering the pad geom's
+z face, row-major (row index along the pad's +y, column along +x), in `deco.constants.INSPIRE_HAND` order.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from deco.constants import INSPIRE_HAND
from deco.sim.robot import pad_specs

GAIN = 2500.0  # raw units per newton on one taxel
SPREAD = 1.0  # Gaussian width, in taxel pitches, of the spread around a contact patch
_COS_FACE = 0.5  # contact normals further than 60 degrees from the pad's +z are on another face


def pad_force(taxels: np.ndarray) -> float:
    """Total normal force (N) one hand's raw taxel readings stand for (saturated taxels read their cap)."""
    return float(np.asarray(taxels).sum()) / GAIN


@dataclass
class _Pad:
    geom: int
    offset: int  # first taxel in the hand's flat vector
    half: np.ndarray  # [2] half extents of the face (x, y)
    xy: np.ndarray  # [rows*cols, 2] taxel centres in the pad frame
    sigma: float


class TactileHands:
    """Computes both hands' taxel vectors from a model's contacts; build once per model."""

    def __init__(self, model: mujoco.MjModel, sides: tuple[str, ...] = ("left", "right")) -> None:
        self.sides = sides
        self.num_taxels = INSPIRE_HAND.num_taxels
        self._pads: dict[int, tuple[int, _Pad]] = {}  # geom id -> (hand index, pad)
        for h, side in enumerate(sides):
            for spec, offset in zip(pad_specs(side), INSPIRE_HAND.offsets):
                gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, spec.geom)
                if gid < 0:
                    raise ValueError(f"model has no pad geom {spec.geom!r} for {side} pad {spec.pad!r}")
                if model.geom_type[gid] != mujoco.mjtGeom.mjGEOM_BOX:
                    raise ValueError(
                        f"pad geom {spec.geom!r} must be a box, found type {model.geom_type[gid]}"
                    )
                hx, hy = model.geom_size[gid, :2]
                cx = -hx + (np.arange(spec.cols) + 0.5) * (2 * hx / spec.cols)
                cy = -hy + (np.arange(spec.rows) + 0.5) * (2 * hy / spec.rows)
                gx, gy = np.meshgrid(cx, cy)  # [rows, cols]: row index along y
                pitch = max(2 * hx / spec.cols, 2 * hy / spec.rows)
                pad = _Pad(
                    gid, offset, np.array([hx, hy]), np.stack([gx.ravel(), gy.ravel()], -1), SPREAD * pitch
                )
                self._pads[gid] = (h, pad)
        self._force = np.zeros(6)

    def read(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """[len(sides), 1062] float32 raw readings (integer values in [0, 4095])."""
        out = np.zeros((len(self.sides), self.num_taxels), dtype=np.float64)
        groups: dict[tuple[int, int], list[tuple[np.ndarray, float]]] = {}
        for i in range(data.ncon):
            con = data.contact[i]
            if con.efc_address < 0:
                continue
            g1, g2 = int(con.geom[0]), int(con.geom[1])
            hit1, hit2 = g1 in self._pads, g2 in self._pads
            if not (hit1 or hit2):
                continue
            mujoco.mj_contactForce(model, data, i, self._force)
            fn = float(self._force[0])
            if fn <= 0:
                continue
            normal = con.frame[:3]  # points from geom1 to geom2
            for gid, other, sign in ((g1, g2, 1.0), (g2, g1, -1.0)):
                if gid not in self._pads:
                    continue
                rot = data.geom_xmat[gid].reshape(3, 3)
                if sign * float(normal @ rot[:, 2]) < _COS_FACE:
                    continue
                local = rot.T @ (con.pos - data.geom_xpos[gid])
                groups.setdefault((gid, other), []).append((local[:2], fn))
        for (gid, _), items in groups.items():
            h, pad = self._pads[gid]
            pts = np.clip(np.stack([p for p, _ in items]), -pad.half, pad.half)
            force = sum(f for _, f in items)
            dist = _distance_to_hull(pad.xy, pts)
            w = np.exp(-0.5 * (dist / pad.sigma) ** 2)
            out[h, pad.offset : pad.offset + len(w)] += force * w / w.sum()
        return np.clip(np.rint(out * GAIN), 0, INSPIRE_HAND.max_raw).astype(np.float32)


def _distance_to_hull(q: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Distance from each query point [N, 2] to the convex hull of `pts` [K, 2] (zero inside)."""
    hull = _convex_hull(pts)
    if len(hull) == 1:
        return np.linalg.norm(q - hull[0], axis=1)
    a, b = hull, np.roll(hull, -1, axis=0)
    if len(hull) == 2:
        a, b = hull[:1], hull[1:]
    ab = b - a  # [E, 2]
    aq = q[:, None, :] - a[None]  # [N, E, 2]
    t = np.clip((aq * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0.0, 1.0)
    d = np.linalg.norm(aq - t[..., None] * ab, axis=-1).min(axis=1)
    if len(hull) >= 3:  # counter-clockwise hull: inside where every edge has the point on its left
        cross = ab[None, :, 0] * aq[..., 1] - ab[None, :, 1] * aq[..., 0]
        d = np.where((cross >= 0).all(axis=1), 0.0, d)
    return d


def _convex_hull(pts: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Counter-clockwise hull (Andrew's monotone chain); collapses near-duplicates and collinear points."""
    p = np.unique(np.round(pts / tol).astype(np.int64), axis=0) * tol
    if len(p) <= 2:
        return p
    p = p[np.lexsort((p[:, 1], p[:, 0]))]

    def half(points: np.ndarray) -> list[np.ndarray]:
        chain: list[np.ndarray] = []
        for pt in points:
            while len(chain) >= 2 and _cross(chain[-2], chain[-1], pt) <= tol * tol:
                chain.pop()
            chain.append(pt)
        return chain

    lower, upper = half(p), half(p[::-1])
    hull = np.array(lower[:-1] + upper[:-1])
    if len(hull) < 2:  # all points collinear and merged: keep the extremes as a segment
        return np.array([p[0], p[-1]])
    return hull


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))
