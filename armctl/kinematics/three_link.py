"""Three segments: exact with a given tool pitch, and the tutorial's blend (pitch free: ``free3``).

Both reduce to the two-segment closed form for the wrist point ``w = p - l3 * (cos psi, sin psi)``,
where ``psi`` is the absolute angle of the last segment (the tool pitch). Everything here is
vectorised over rows; a single solve is a batch of one, so single and batch answers are the same
computation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from armctl.kinematics._common import COS_TOL, REACH_RTOL, TWO_PI, FloatArray, wrap_scalar, wrap_vec
from armctl.kinematics.free3 import NO_REF_DOWN_PENALTY
from armctl.kinematics.two_link import REACH_TOL, ROOT_TOL2, candidates2_vec, inner_snap2

BoolArray = NDArray[np.bool_]


def eval_pitch(
    lengths: FloatArray,
    lim: FloatArray,
    px: FloatArray,
    py: FloatArray,
    psi: FloatArray,
    ref: FloatArray,
) -> tuple[FloatArray, BoolArray, FloatArray]:
    """Both postures at each pitch: (Q (B, M, 2, 3), ok (B, M, 2), cost (B, M, 2); inf if not ok).

    ``px, py``: (B, 1); ``psi``: (B, M); ``ref``: (B, 3). Branch 0 is elbow up, 1 elbow down.
    """
    l1, l2, l3 = float(lengths[0]), float(lengths[1]), float(lengths[2])
    wx = px - l3 * np.cos(psi)
    wy = py - l3 * np.sin(psi)
    th, b, q2, reach = candidates2_vec(l1, l2, wx, wy)
    q1 = np.stack((th + b, th - b), axis=-1)
    q2s = np.stack((-q2, q2), axis=-1)
    q3 = psi[..., None] - q1 - q2s
    # Wrist at the root (only if l1 == l2, folded): the shoulder is free, and the direction atan2
    # gives is rounding noise. Choose it so the last joint lands inside its range, nearest the
    # reference: q1 + q3 is fixed there (psi - q2), so move q1 into what both ranges allow.
    at_root = (wx * wx + wy * wy) <= ROOT_TOL2 * (l1 + l2) ** 2
    if at_root.any():
        q1, q3 = _free_shoulder(q1, q3, at_root[..., None] & np.ones_like(q1, dtype=bool), ref, lim)
    ok = np.repeat(reach[..., None], 2, axis=-1)
    out = []
    cost = np.zeros(q1.shape)
    for j, qj in enumerate((q1, q2s, q3)):
        rj = ref[:, j, None, None]
        wj, okj = wrap_vec(qj, rj, float(lim[j, 0]), float(lim[j, 1]))
        ok &= okj
        d = wj - rj
        cost += d * d
        out.append(wj)
    cost[~ok] = np.inf
    return np.stack(out, axis=-1), ok, cost


def _free_shoulder(
    q1: FloatArray, q3: FloatArray, free: BoolArray, ref: FloatArray, lim: FloatArray
) -> tuple[FloatArray, FloatArray]:
    total = q1 + q3  # fixed by the pitch where the shoulder is free
    r0 = np.broadcast_to(ref[:, 0, None, None], q1.shape)
    lo0, hi0 = float(lim[0, 0]), float(lim[0, 1])
    lo2, hi2 = float(lim[2, 0]), float(lim[2, 1])
    # q3 = total - q1 must lie in [lo2, hi2] (mod 2 pi): q1 in [total - hi2, total - lo2];
    # take the whole-turn shift of that window nearest the reference, intersect with q1's range
    mid = total - 0.5 * (lo2 + hi2)
    mid = mid + TWO_PI * np.round((r0 - mid) / TWO_PI)
    half = 0.5 * min(hi2 - lo2, TWO_PI)
    a = np.maximum(mid - half, lo0)
    b = np.minimum(mid + half, hi0)
    pick = np.where(a <= b, np.clip(r0, a, b), r0)
    q1 = np.where(free, pick, q1)
    q3 = np.where(free, total - pick, q3)
    return q1, q3


def _mask_elbow(cost: FloatArray, elbow: str, have_ref: bool) -> None:
    if elbow == "up":
        cost[..., 1] = np.inf
    elif elbow == "down":
        cost[..., 0] = np.inf
    elif not have_ref:
        cost[..., 1] += NO_REF_DOWN_PENALTY


def solve_pitch(
    lengths: FloatArray,
    lim: FloatArray,
    points: FloatArray,
    psi: FloatArray,
    ref: FloatArray,
    have_ref: bool,
    elbow: str,
) -> tuple[FloatArray, BoolArray]:
    """Exact solve with the last segment's absolute angle given: (Q (B, 3) NaN where not ok, ok)."""
    q, _, cost = eval_pitch(lengths, lim, points[:, 0:1], points[:, 1:2], psi[:, None], ref)
    _mask_elbow(cost, elbow, have_ref)
    c = cost[:, 0, :]
    k = np.argmin(c, axis=1)
    rows = np.arange(points.shape[0])
    best = q[rows, 0, k]
    good = np.isfinite(c[rows, k])
    best[~good] = np.nan
    return best, good


def solve_pitch_scalar(
    lens: tuple[float, float, float],
    lo: Sequence[float],
    hi: Sequence[float],
    x: float,
    y: float,
    psi: float,
    ref: Sequence[float] | None,
    elbow: str,
) -> tuple[float, float, float] | None:
    """``solve_pitch`` for one target in Python floats: the angles, or None where the batch
    solve has no answer for the row, or where the wrist sits on the root (the free shoulder's
    rule is left to ``solve_pitch``: the caller then asks it).

    Why: the planner solves a line's samples with the pitch given one at a time (a stop's
    bisection, a single target's check), and ``solve_pitch`` on one row paid numpy's overhead
    on some 60 small arrays (~0.5 ms a row). The same arithmetic, step for step: the band test
    of ``PlanarChain``, ``candidates2_vec``'s cosine and its snaps, both postures wrapped
    (``wrap_scalar`` is ``wrap_vec``'s rule), the cost summed in the same order, the elbow
    choice of ``_mask_elbow``; so the answers agree to the last bits of libm's against numpy's
    trigonometry (``tests/kinematics/test_pitch_scalar.py``)."""
    l1, l2, l3 = lens
    total = l1 + l2 + l3
    tol = REACH_RTOL * total  # PlanarChain.reach_tol
    r = math.sqrt(x * x + y * y)
    inner = max(0.0, 2.0 * max(lens) - total)
    if not (r <= total + tol and r >= inner - tol) or not math.isfinite(psi):
        return None
    wx = x - l3 * math.cos(psi)
    wy = y - l3 * math.sin(psi)
    r2 = wx * wx + wy * wy
    if r2 <= ROOT_TOL2 * (l1 + l2) ** 2:
        return None  # the wrist on the root: the shoulder is free (``_free_shoulder``)
    c = (r2 - (l1 * l1 + l2 * l2)) * (1.0 / (2.0 * l1 * l2))
    rtol = REACH_TOL * (l1 + l2)
    rw = math.sqrt(r2)
    if not ((c >= -1.0 - COS_TOL or rw >= abs(l1 - l2) - rtol)
            and (c <= 1.0 + COS_TOL or rw <= l1 + l2 + rtol)):
        return None
    c = min(max(c, -1.0), 1.0)
    if c >= 1.0 - COS_TOL:
        c = 1.0
    elif c <= -1.0 + COS_TOL and r2 <= inner_snap2(l1, l2):
        c = -1.0
    q2 = math.acos(c)
    s = math.sqrt(1.0 - c * c)
    th = math.atan2(wy, wx)
    b = math.atan2(l2 * s, l1 + l2 * c)
    r1, rr2, r3 = (0.0, 0.0, 0.0) if ref is None else (ref[0], ref[1], ref[2])
    best: tuple[float, float, float] | None = None
    best_cost = math.inf
    for branch, a1, a2 in ((0, th + b, -q2), (1, th - b, q2)):
        if (elbow == "up" and branch == 1) or (elbow == "down" and branch == 0):
            continue
        a3 = psi - a1 - a2
        w1 = wrap_scalar(a1, r1, lo[0], hi[0])
        w2 = wrap_scalar(a2, rr2, lo[1], hi[1])
        w3 = wrap_scalar(a3, r3, lo[2], hi[2])
        if w1 is None or w2 is None or w3 is None:
            continue
        d1, d2, d3 = w1 - r1, w2 - rr2, w3 - r3
        cost = 0.0 + d1 * d1 + d2 * d2 + d3 * d3
        if branch == 1 and ref is None and elbow == "nearest":
            cost += NO_REF_DOWN_PENALTY
        if cost < best_cost:
            best_cost, best = cost, (w1, w2, w3)
    return best


def _two_nearest(
    l1: float,
    l2: float | FloatArray,
    x: FloatArray,
    y: FloatArray,
    r1: FloatArray,
    r2: FloatArray,
    elbow: str,
) -> tuple[FloatArray, FloatArray]:
    """Tutorial-style two-link step: cosine clamped (never fails), posture nearest (r1, r2).

    ``l2`` may be per row (step 2's rigid link of segments 2+3).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        c = (x * x + y * y - (l1 * l1 + l2 * l2)) / (2.0 * l1 * l2)
    c = np.clip(np.nan_to_num(c, nan=1.0), -1.0, 1.0)
    q2 = np.arccos(c)
    s = np.sqrt(1.0 - c * c)
    th = np.arctan2(y, x)
    b = np.arctan2(l2 * s, l1 + l2 * c)
    if elbow == "up":
        return th + b, -q2
    if elbow == "down":
        return th - b, q2

    def ang(v: FloatArray) -> FloatArray:
        out: FloatArray = v - TWO_PI * np.round(v / TWO_PI)
        return out

    cu = ang(th + b - r1) ** 2 + ang(-q2 - r2) ** 2
    cd = ang(th - b - r1) ** 2 + ang(q2 - r2) ** 2
    up = cu <= cd
    return np.where(up, th + b, th - b), np.where(up, -q2, q2)


def solve_blend(
    lengths: FloatArray,
    points: FloatArray,
    ref: FloatArray,
    elbow: str,
    weight: float = 0.5,
) -> FloatArray:
    """The tutorial's three-segment method, limits not applied here: (B, 3) angles.

    1. Keep the last segment's current *absolute* angle, solve the first two for the wrist: posture
       A.
    2. Keep the last segment's current *relative* angle (segments 2+3 become one rigid link), solve
       the first joint and that rigid link for the tip: posture B.
    3. Blend the two pitches (``weight`` of the way from A to B) and solve the first two for that
       wrist. Each two-link step clamps its cosine like the tutorial's ``constrain(cosC, -1, 1)``,
       so where the blended wrist is out of the two-link band the tip falls short by the wrist's
       distance to the band.
    """
    l1, l2, l3 = float(lengths[0]), float(lengths[1]), float(lengths[2])
    x, y = points[:, 0], points[:, 1]
    psi_a = ref.sum(axis=1)
    q3r = ref[:, 2]
    # step 1
    a1, a2 = _two_nearest(
        l1, l2, x - l3 * np.cos(psi_a), y - l3 * np.sin(psi_a), ref[:, 0], ref[:, 1], elbow
    )
    # step 2: virtual link of segments 2 and 3 at the current relative angle q3r
    vx, vy = l2 + l3 * np.cos(q3r), l3 * np.sin(q3r)
    l23 = np.hypot(vx, vy)
    gam = np.arctan2(vy, vx)
    b1, b2v = _two_nearest(l1, l23, x, y, a1, a2 + gam, "nearest")
    psi_b = b1 + (b2v - gam) + q3r
    # step 3
    dpsi = psi_b - psi_a
    dpsi = dpsi - TWO_PI * np.round(dpsi / TWO_PI)
    psi = psi_a + weight * dpsi
    f1, f2 = _two_nearest(
        l1, l2, x - l3 * np.cos(psi), y - l3 * np.sin(psi), ref[:, 0], ref[:, 1], elbow
    )
    return np.stack((f1, f2, psi - f1 - f2), axis=1)


__all__ = ["eval_pitch", "solve_blend", "solve_pitch", "solve_pitch_scalar"]
