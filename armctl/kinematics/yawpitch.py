"""The closed-form structure of a serial chain: a yaw joint about the vertical, then two or three
parallel horizontal pitch joints, anything after them held (``serial.ChainArm``'s closed form).

``structure_of`` finds it in a ``Chain`` (within ``PARALLEL_TOL``) and works out, once, the
numbers the solve needs: where the yaw axis is, the arm plane's forward direction at yaw 0, each
pitch joint's sense in that plane, the fixed link vectors between the pitch axes, and the tip
relative to the last pitch axis as a function of the held joint (``tip_coef``: the tip moves on
a circle as the wrist rolls). ``virtual_chain`` turns them, for one roll, into the planar chain
the existing planar solvers take.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from armctl.kinematics._common import FloatArray
from armctl.kinematics.chain import Chain

PARALLEL_TOL = 1e-4  # rad: axes this close to the structure still take the closed form (polished)
EXACT_TOL = 1e-12  # rad: closer than this, no polish is needed


@dataclass(frozen=True)
class YawPitch:
    """The closed-form structure's numbers (metres, radians), at yaw 0 and pitch 0."""

    k: int  # pitch joints (joints 1..k)
    s0: float  # +1: a positive yaw turns anticlockwise seen from above
    axis_xy: tuple[float, float]  # where the yaw axis meets z = 0
    phi_u0: float  # the arm plane's forward direction (atan2) at yaw 0
    signs: tuple[float, ...]  # per pitch joint: +1 if positive lifts forward towards up
    root_uv: tuple[float, float]  # the first pitch axis in the plane (forward, height)
    links: tuple[tuple[float, float], ...]  # k - 1 fixed link vectors (u, v) between axes
    # the tip relative to the last pitch axis as (1, cos r, sin r) coefficients: rows u, v, lateral
    tip_coef: FloatArray
    held: int  # joints after the pitch joints (held at their current values)
    tool_angle: float  # the tool direction's angle in the plane at zero (rad)
    exact: bool  # within EXACT_TOL of the structure (no polish)
    # ``tip_coef`` as Python floats, row by row: ``virtual_chain`` runs once per solve whose
    # roll changed, and indexing numpy there cost more than the arithmetic
    tip_rows: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        if not self.tip_rows:
            rows = tuple(tuple(float(v) for v in r) for r in np.asarray(self.tip_coef).tolist())
            object.__setattr__(self, "tip_rows", rows)


def structure_of(ch: Chain) -> YawPitch | None:
    """The closed-form numbers of ``ch``, or None if it is not a yaw-then-pitch arm."""
    if ch.n < 3 or any(ch.joints[i].kind != "revolute" for i in ch.moving[:1]):
        return None
    q0 = np.zeros(ch.n)
    pts, dirs = ch.axes_at(q0)
    z = np.array([0.0, 0.0, 1.0])
    dev = float(np.linalg.norm(np.cross(dirs[0], z)))
    if dev > PARALLEL_TOL:
        return None
    s0 = 1.0 if dirs[0] @ z > 0 else -1.0
    w1 = dirs[1]
    if ch.joints[ch.moving[1]].kind != "revolute" or abs(float(w1 @ z)) > PARALLEL_TOL:
        return None
    devs = [dev, abs(float(w1 @ z))]
    k = 0
    for i in range(1, ch.n):
        j = ch.joints[ch.moving[i]]
        par = float(np.linalg.norm(np.cross(dirs[i], w1)))
        if j.kind != "revolute" or par > PARALLEL_TOL:
            break
        devs.append(par)
        k += 1
    if k not in (2, 3):
        return None
    held = ch.n - 1 - k
    if held > 1:
        return None  # two held joints: the tip is no longer (1, cos, sin)-linear; numeric
    axis_xy = (float(pts[0, 0]), float(pts[0, 1]))
    origin = np.array([axis_xy[0], axis_xy[1], 0.0])
    tip0 = ch.tip_positions(q0)[0]
    eu = np.cross(z, w1)
    eu[2] = 0.0
    eu /= np.linalg.norm(eu)
    if (tip0 - origin) @ eu < 0:
        eu = -eu
    el = np.cross(z, eu)
    signs = tuple(1.0 if float(np.cross(dirs[i], eu) @ z) > 0 else -1.0 for i in range(1, 1 + k))

    def uvl(p: FloatArray) -> tuple[float, float, float]:
        r = p - origin
        return float(r @ eu), float(r @ z), float(r @ el)

    axes_uv = [uvl(pts[i])[:2] for i in range(1, 1 + k)]
    links = tuple((b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(axes_uv))
    last = axes_uv[-1]
    # the tip for held joint r = 0, pi/2, pi: p(r) = c0 + c1 cos r + c2 sin r
    coef = np.zeros((3, 3))
    if held:
        samples = []
        for r in (0.0, math.pi / 2, math.pi):
            q = q0.copy()
            q[-1] = r
            samples.append(uvl(ch.tip_positions(q)[0]))
        p0, p1, p2 = (np.array(s) for s in samples)
        c0 = (p0 + p2) / 2.0
        coef[:, 0] = c0
        coef[:, 1] = p0 - c0
        coef[:, 2] = p1 - c0
        # the roll moves the tip in a circle (held joint revolute) or on a line (prismatic)
        if ch.joints[ch.moving[-1]].kind == "prismatic":
            return None
    else:
        coef[:, 0] = uvl(tip0)
    coef[0, 0] -= last[0]
    coef[1, 0] -= last[1]
    if held:
        wr = dirs[-1]
        tu, tv = float(wr @ eu), float(wr @ z)
        tipu, tipv = coef[0, 0], coef[1, 0]
        if tu * tipu + tv * tipv < 0:
            tu, tv = -tu, -tv
        if math.hypot(tu, tv) < 0.5:
            return None  # the roll axis is not in the arm's plane
        tool = math.atan2(tv, tu)
    else:
        tool = math.atan2(coef[1, 0], coef[0, 0])
    phi_u0 = math.atan2(float(eu[1]), float(eu[0]))
    return YawPitch(k, s0, axis_xy, phi_u0, signs, axes_uv[0], links, coef, held, tool,
                    max(devs) < EXACT_TOL)


def tip_link(rows: tuple[tuple[float, float, float], ...], cr: Any, sr: Any
             ) -> tuple[Any, Any, Any]:
    """The last virtual link (u, v) and the tip's lateral offset at the wrist roll whose cosine
    and sine are ``cr``, ``sr`` (``YawPitch.tip_rows`` applied): floats for one roll, numpy
    arrays for a batch's rolls, the same arithmetic in the same order, so the same floats."""
    (u0, u1, u2), (v0, v1, v2), (d0, d1, d2) = rows
    return u0 + u1 * cr + u2 * sr, v0 + v1 * cr + v2 * sr, d0 + d1 * cr + d2 * sr


def virtual_chain(st: YawPitch, roll: float
             ) -> tuple[tuple[float, ...], list[float], list[float], float]:
    """The planar chain the pitch joints make at wrist roll ``roll``: (lengths, each link's
    angle at zero, each joint's angle offset (planar = offset + sign * URDF), the tip's lateral
    offset ``d``)."""
    tu, tv, d = tip_link(st.tip_rows, math.cos(roll), math.sin(roll))
    vecs = (*st.links, (tu, tv))
    lengths = tuple(math.hypot(a, b) for a, b in vecs)
    beta = [math.atan2(b, a) for a, b in vecs]
    offs = [beta[0]] + [beta[i] - beta[i - 1] for i in range(1, st.k)]
    return lengths, beta, offs, d


def band(lengths: tuple[float, ...]) -> tuple[float, float]:
    outer = sum(lengths)
    longest = max(lengths)
    return max(0.0, 2 * longest - outer), outer



__all__ = ["EXACT_TOL", "PARALLEL_TOL", "YawPitch", "band", "structure_of", "tip_link",
           "virtual_chain"]
