"""``ChainArm.ik_batch`` over all rows at once, for the closed-form structure (a yaw joint, three
parallel pitch joints, the wrist roll held): numpy over the targets instead of ``ik`` row by row.

Why: a batch (a planned line's samples, a workspace map, a benchmark) of the SO-101's targets
cost ~0.14 ms a row in the scalar solve's Python; here every step of ``ChainArm._closed`` runs
once for all rows: the virtual chain's last link at each row's roll (the tip is off the roll
axis, so its length and angle move with the roll), both yaws (facing the target, reaching back
over the top) with their costs, the planar 3-link problem for each (the pitch search of
``free3_vec`` with the last link and the last joint's limits per row, or the given-pitch solve),
the cheaper total, and the map back to the URDF's angles.

Rows this does not settle are handed back (``todo``) for the scalar solve, which then decides
exactly as it always did: a present posture a hair outside a limit, a target on the yaw axis,
the wrist on the shoulder axis, and a coarse pitch search that found nothing where the scalar one
would look densely, then numerically. Answers agree with ``ik``'s to the rounding of numpy's
trigonometry against libm's (``tests/kinematics/test_chain_batch.py``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from armctl.kinematics._common import COS_TOL, REACH_RTOL, FloatArray, wrap_vec
from armctl.kinematics.free3 import DENSE_SAMPLES, NO_REF_DOWN_PENALTY, SAMPLES
from armctl.kinematics.free3_vec import solve_free_vec, wrap_rows
from armctl.kinematics.two_link import REACH_TOL, ROOT_TOL2, inner_snap2
from armctl.kinematics.yawpitch import YawPitch, tip_link, virtual_chain

BoolArray = NDArray[np.bool_]
BACK_PENALTY = 1e9  # ``serial.BACK_PENALTY``: with no current posture, prefer facing the target
AXIS_TOL = 1e-12  # m, ``serial.AXIS_TOL``


class Fixed(NamedTuple):
    """The virtual chain's links between the pitch axes (they do not turn with the roll)."""

    l1: float
    l2: float
    beta: tuple[float, float]
    offs: tuple[float, float]
    plo: tuple[float, float]  # the first two pitch joints' limits in the planar convention
    phi: tuple[float, float]


def planar_limits(st: YawPitch, offs: list[float], lo: tuple[float, ...],
                  hi: tuple[float, ...]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The pitch joints' limits in the planar convention (planar = offset + sign * URDF)."""
    plo: list[float] = []
    phi: list[float] = []
    for i in range(st.k):
        s, o = st.signs[i], offs[i]
        a, b = o + s * lo[1 + i], o + s * hi[1 + i]
        plo.append(min(a, b))
        phi.append(max(a, b))
    return tuple(plo), tuple(phi)


def fixed_part(st: YawPitch, lo: tuple[float, ...], hi: tuple[float, ...]) -> Fixed:
    lengths0, beta0, offs0, _ = virtual_chain(st, 0.0)
    plo0, phi0 = planar_limits(st, offs0, lo, hi)
    return Fixed(lengths0[0], lengths0[1], (beta0[0], beta0[1]), (offs0[0], offs0[1]),
                 (plo0[0], plo0[1]), (phi0[0], phi0[1]))


def closed_batch(st: YawPitch, fx: Fixed, lo: tuple[float, ...], hi: tuple[float, ...],
                 pts: FloatArray, cur: FloatArray | None, pitch: FloatArray | None, elbow: str
                 ) -> tuple[FloatArray, BoolArray, BoolArray]:
    """(angles (N, n), ok (N,), todo (N,)): ``todo`` rows are left to the scalar solve (their
    angles NaN, ok False); the others are final (unsolvable ones NaN and False)."""
    nb = pts.shape[0]
    n = len(lo)
    lo_a, hi_a = np.array(lo), np.array(hi)
    out = np.full((nb, n), np.nan)
    ok = np.zeros(nb, dtype=bool)
    todo = np.zeros(nb, dtype=bool)
    have = cur is not None
    finite = np.isfinite(pts).all(axis=1)
    if pitch is not None:
        finite &= np.isfinite(pitch)
    if cur is None:
        ref = np.zeros((nb, n))
        roll0 = 0.0
        if st.held:
            w = wrap_vec(np.zeros(1), 0.0, lo[-1], hi[-1])
            roll0 = float(w[0][0]) if w[1][0] else min(max(0.0, lo[-1]), hi[-1])
        roll = np.full(nb, roll0)
    else:
        ref = cur
        # a present angle outside its limit widens them (``serial._with_start``): scalar
        todo |= ~((ref >= lo_a) & (ref <= hi_a)).all(axis=1)
        roll = ref[:, -1].copy() if st.held else np.zeros(nb)
    # the per-roll plan (``ChainArm._plan``), for every row
    tu, tv, d = tip_link(st.tip_rows, np.cos(roll), np.sin(roll))
    bl = np.arctan2(tv, tu)
    l1, l2 = fx.l1, fx.l2
    l3 = np.hypot(tu, tv)
    ol = bl - fx.beta[-1]
    sg3 = st.signs[2]
    a3, b3 = ol + sg3 * lo[3], ol + sg3 * hi[3]
    plo3, phi3 = np.minimum(a3, b3), np.maximum(a3, b3)
    total = l1 + l2 + l3
    outer = total
    inner = np.maximum(0.0, 2.0 * np.maximum(max(l1, l2), l3) - total)
    tol = 1e-12 * total
    delta = st.tool_angle - bl
    offs = (fx.offs[0], fx.offs[1], ol)
    p3 = np.stack([offs[i] + st.signs[i] * ref[:, 1 + i] for i in range(3)], axis=1)
    # the yaw candidates
    xa, ya = pts[:, 0] - st.axis_xy[0], pts[:, 1] - st.axis_xy[1]
    rho = np.hypot(xa, ya)
    v = pts[:, 2] - st.root_uv[1]
    with np.errstate(invalid="ignore"):
        inside = rho < np.abs(d) - 1e-9  # the tip cannot come this near the yaw axis: refused
        todo |= finite & (rho < AXIS_TOL) & (np.abs(d) < AXIS_TOL)
        live = finite & ~inside & ~todo
        phi_t = np.arctan2(ya, xa)
        with np.errstate(divide="ignore"):
            a_s = np.arcsin(np.clip(d / rho, -1.0, 1.0))
        f = np.sqrt(np.maximum(rho * rho - d * d, 0.0))
    r0 = ref[:, 0]
    best_tot = np.full(nb, np.inf)
    best_q = np.full((nb, 3), np.nan)
    best_yaw = np.full(nb, np.nan)
    dense: list[tuple[int, NDArray[np.intp]]] = []  # (yaw, rows) the coarse search missed
    yaws = []
    for back in (False, True):
        raw = st.s0 * ((phi_t - math.pi + a_s if back else phi_t - a_s) - st.phi_u0)
        wy, oky = wrap_vec(np.where(live, raw, 0.0), r0, lo[0], hi[0])
        cost = (wy - r0) ** 2 + (BACK_PENALTY if back and not have else 0.0)
        u = (-f if back else f) - st.root_uv[0]
        yaws.append((wy, oky & live, cost, u))
    # the scalar solve takes the cheaper yaw first; equal totals keep the first taken
    swap = yaws[0][1] & yaws[1][1] & (yaws[1][2] < yaws[0][2])
    for step in range(2):
        for which in (0, 1):
            wy, oky, ycost, u = yaws[which]
            rows = oky & (swap if (step == 0) == (which == 1) else ~swap)
            dist = np.hypot(u, v)
            rows &= (dist <= outer + tol) & (dist >= inner - tol)
            # a yaw that costs more than the best total so far cannot win (the scalar breaks)
            rows &= ~(ycost >= best_tot)
            idx = np.nonzero(rows)[0]
            if idx.size == 0:
                continue
            q, good, again = _planar(st, fx, l3[idx], plo3[idx], phi3[idx], u[idx], v[idx],
                                     p3[idx], have, elbow,
                                     None if pitch is None else pitch[idx], delta[idx])
            if pitch is None:
                dense.append((which, idx[again]))
            else:
                todo[idx[again]] = True
            _take(idx, good, q, ycost, wy, p3, best_tot, best_q, best_yaw)
    # where the coarse search found nothing and its yaw could still win, the dense one (as the
    # scalar solve: limits can leave a window between the coarse samples)
    for which, idx0 in dense:
        wy, _, ycost, u = yaws[which]
        idx = idx0[ycost[idx0] < best_tot[idx0]]
        if idx.size:
            q, good, _ = _planar(st, fx, l3[idx], plo3[idx], phi3[idx], u[idx], v[idx],
                                 p3[idx], have, elbow, None, delta[idx], DENSE_SAMPLES)
            _take(idx, good, q, ycost, wy, p3, best_tot, best_q, best_yaw)
    # no yaw solved it: the scalar solve has the last word (the numeric solver, a diagnosis)
    free_pitch = pitch is None and elbow == "nearest"
    todo |= live & ~np.isfinite(best_tot) & free_pitch
    done = np.isfinite(best_tot) & ~todo
    out[done, 0] = best_yaw[done]
    for i in range(3):
        qi = st.signs[i] * (best_q[done, i] - offs[i] if i < 2 else best_q[done, i] - ol[done])
        out[done, 1 + i] = np.clip(qi, lo[1 + i], hi[1 + i])
    if st.held:
        out[done, 4] = roll[done]
    ok[done] = True
    return out, ok, todo


def _take(idx: NDArray[np.intp], good: BoolArray, q: FloatArray, ycost: FloatArray,
          wy: FloatArray, p3: FloatArray, best_tot: FloatArray, best_q: FloatArray,
          best_yaw: FloatArray) -> None:
    """Rows ``idx`` solved (``good``) at this yaw take it where its total is strictly less."""
    tot = ycost[idx] + ((q - p3[idx]) ** 2).sum(axis=1)
    win = good & (tot < best_tot[idx])
    w = idx[win]
    best_tot[w] = tot[win]
    best_q[w] = q[win]
    best_yaw[w] = wy[w]


def _planar(st: YawPitch, fx: Fixed, l3: FloatArray, plo3: FloatArray, phi3: FloatArray,
            u: FloatArray, v: FloatArray, ref: FloatArray, have: bool, elbow: str,
            pitch: FloatArray | None, delta: FloatArray, samples: int = SAMPLES
            ) -> tuple[FloatArray, BoolArray, BoolArray]:
    """The planar 3-link solve of each row: (angles (B, 3), ok, ask the scalar solve)."""
    pts = np.stack((u, v), axis=1)
    lim = np.array([(fx.plo[0], fx.phi[0]), (fx.plo[1], fx.phi[1]), (0.0, 0.0)])
    if pitch is None:
        q, good = solve_free_vec(np.array([fx.l1, fx.l2, 1.0]), lim, pts, ref, have, elbow,
                                 samples, rows3=(l3, plo3, phi3))
        return q, good, ~good
    back = u + st.root_uv[0] < 0
    ppsi = np.where(back, math.pi - pitch, pitch) - delta
    return _pitched_rows(fx.l1, fx.l2, l3, lim, plo3, phi3, u, v, ppsi, ref, have, elbow)


def _pitched_rows(l1: float, l2: float, l3: FloatArray, lim: FloatArray, plo3: FloatArray,
                  phi3: FloatArray, x: FloatArray, y: FloatArray, psi: FloatArray,
                  ref: FloatArray, have: bool, elbow: str
                  ) -> tuple[FloatArray, BoolArray, BoolArray]:
    """``three_link.solve_pitch_scalar`` over rows (the last link and its limits per row)."""
    total = l1 + l2 + l3
    tol = REACH_RTOL * total
    r = np.sqrt(x * x + y * y)
    inner = np.maximum(0.0, 2.0 * np.maximum(max(l1, l2), l3) - total)
    band = (r <= total + tol) & (r >= inner - tol) & np.isfinite(psi)
    wx = x - l3 * np.cos(psi)
    wy = y - l3 * np.sin(psi)
    r2 = wx * wx + wy * wy
    root = band & (r2 <= ROOT_TOL2 * (l1 + l2) ** 2)  # the free shoulder: the scalar solve
    c = (r2 - (l1 * l1 + l2 * l2)) * (1.0 / (2.0 * l1 * l2))
    rtol = REACH_TOL * (l1 + l2)
    rw = np.sqrt(r2)
    reach = band & ((c >= -1.0 - COS_TOL) | (rw >= abs(l1 - l2) - rtol)) & (
        (c <= 1.0 + COS_TOL) | (rw <= l1 + l2 + rtol))
    c = np.clip(c, -1.0, 1.0)
    c = np.where(c >= 1.0 - COS_TOL, 1.0,
                 np.where((c <= -1.0 + COS_TOL) & (r2 <= inner_snap2(l1, l2)), -1.0, c))
    q2 = np.arccos(c)
    s = np.sqrt(1.0 - c * c)
    th = np.arctan2(wy, wx)
    b = np.arctan2(l2 * s, l1 + l2 * c)
    best = np.full((x.shape[0], 3), np.nan)
    best_cost = np.full(x.shape[0], np.inf)
    for branch, a1, a2 in ((0, th + b, -q2), (1, th - b, q2)):
        if (elbow == "up" and branch == 1) or (elbow == "down" and branch == 0):
            continue
        a3 = psi - a1 - a2
        w1, ok1 = wrap_vec(a1, ref[:, 0], float(lim[0, 0]), float(lim[0, 1]))
        w2, ok2 = wrap_vec(a2, ref[:, 1], float(lim[1, 0]), float(lim[1, 1]))
        w3, ok3 = wrap_rows(a3, ref[:, 2], plo3, phi3)
        d1, d2, d3 = w1 - ref[:, 0], w2 - ref[:, 1], w3 - ref[:, 2]
        cost = 0.0 + d1 * d1 + d2 * d2 + d3 * d3
        if branch == 1 and not have and elbow == "nearest":
            cost = cost + NO_REF_DOWN_PENALTY
        take = reach & ~root & ok1 & ok2 & ok3 & (cost < best_cost)
        best_cost = np.where(take, cost, best_cost)
        best[take] = np.stack((w1, w2, w3), axis=1)[take]
    return best, np.isfinite(best_cost), root


__all__ = ["Fixed", "closed_batch", "fixed_part", "planar_limits"]
