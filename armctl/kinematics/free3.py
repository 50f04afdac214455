"""Three segments with the pitch free: an exact answer nearest the current posture.

The solutions for a target p form one-parameter families, parametrised by the pitch psi (the
absolute angle of the last segment), one per elbow posture. For a given psi the wrist is
``w = p - l3 * u(psi)`` and the rest is the two-link closed form, so every candidate is exact. The
pitches that put the wrist in the two-link band come in closed form: ``p . u(psi) = |p| cos(psi -
theta_p)`` must lie in an interval, so ``delta = psi - theta_p`` lies in two arcs +-[alpha, beta].

Nearest means least sum of squared joint differences to the current posture (angles wrapped to their
nearest in-limit equivalents). The search: the current pitch projected onto the arcs (so a posture
that already reaches the target comes back unchanged), plus ``SAMPLES`` evenly spaced pitches on
each arc, both postures at each; the best in-limit candidate is then polished by Gauss-Newton steps
in psi (analytic derivatives of the closed form). A coarse global search, then a local polish: it is
deterministic and every answer is exact, but "nearest" is not guaranteed. Measured on random targets
and unrelated current postures, the answer is farther from the current posture than the posture that
generated the target in ~0.5% of cases without limits and ~3% with SO-101-like limits: the polish
stops where the two postures meet (wrist at the band's edge) and at joint limits. The scalar version
serves single solves (numpy's per-call overhead would cost ~10x on one row); the vectorised one
mirrors it step for step for batches.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from armctl.kinematics._common import (
    COS_TOL,
    INV_2PI,
    TWO_PI,
    FloatArray,
    wrap_scalar,
    wrap_vec,
)
from armctl.kinematics.two_link import inner_snap2

BoolArray = NDArray[np.bool_]

SAMPLES = 5  # per arc
# When the coarse search finds no in-limit candidate, a dense one (this many per arc, vectorised)
# looks again before the target is declared blocked: limits can leave a narrow window open.
DENSE_SAMPLES = 48
GN_STEPS = 3
# Gauss-Newton stops where the wrist is this close (in sin of the elbow angle) to the band's edge:
# the psi parametrisation is singular there (the two postures meet), and the margin keeps the scalar
# and vectorised versions from deciding differently on last-bit differences of their trig functions.
S_MIN = 1e-6
# Added to elbow-down costs when there is no current posture and elbow="nearest": "nearest" then
# means "up if the limits allow it, else down".
NO_REF_DOWN_PENALTY = 1e9
_INF = math.inf
# A target closer to the root than this is at the root: 1/r of a subnormal distance overflows.
R_ZERO = 1e-15


def arcs(l1: float, l2: float, l3: float, x: float, y: float) -> tuple[float, float, float] | None:
    """(theta_p, alpha, beta) or None if no pitch puts the wrist in the two-link band."""
    r = math.hypot(x, y)
    thp = math.atan2(y, x)
    if r < R_ZERO:
        return thp, 0.0, math.pi
    inv = 1.0 / (2.0 * l3 * r)
    a = (r * r + l3 * l3 - (l1 + l2) ** 2) * inv
    b = (r * r + l3 * l3 - (l1 - l2) ** 2) * inv
    if a > 1.0 + 1e-9 or b < -1.0 - 1e-9:
        return None
    return thp, math.acos(min(1.0, max(-1.0, b))), math.acos(min(1.0, max(-1.0, a)))


def _sample_ts(count: int = SAMPLES) -> list[tuple[float, float]]:
    return [(sg, (k + 0.5) / count) for sg in (1.0, -1.0) for k in range(count)]


_TS = _sample_ts()


def _wrap3(
    a1: float,
    a2: float,
    a3: float,
    ref: tuple[float, float, float],
    lo: tuple[float, ...],
    hi: tuple[float, ...],
) -> tuple[float, float, float] | None:
    """``wrap_scalar`` on three joints, with the all-inside case inlined (it is the common one)."""
    r1, r2, r3 = ref
    w1 = a1 + TWO_PI * round((r1 - a1) * INV_2PI)
    w2 = a2 + TWO_PI * round((r2 - a2) * INV_2PI)
    w3 = a3 + TWO_PI * round((r3 - a3) * INV_2PI)
    if lo[0] <= w1 <= hi[0] and lo[1] <= w2 <= hi[1] and lo[2] <= w3 <= hi[2]:
        return w1, w2, w3
    v1 = wrap_scalar(a1, r1, lo[0], hi[0])
    v2 = wrap_scalar(a2, r2, lo[1], hi[1])
    v3 = wrap_scalar(a3, r3, lo[2], hi[2])
    if v1 is None or v2 is None or v3 is None:
        return None
    return v1, v2, v3


def solve_free_scalar(
    lengths: tuple[float, ...],
    lo: tuple[float, ...],
    hi: tuple[float, ...],
    x: float,
    y: float,
    ref: tuple[float, float, float],
    have_ref: bool,
    elbow: str,
) -> tuple[float, tuple[float, float, float]] | None:
    """(cost, angles) nearest ``ref`` within limits, or None if the search finds no in-limit one."""
    l1, l2, l3 = lengths
    arc = arcs(l1, l2, l3, x, y)
    if arc is None:
        return None
    thp, al, be = arc
    span = be - al
    r1, r2, r3 = ref
    k1 = l1 * l1 + l2 * l2
    k2 = 1.0 / (2.0 * l1 * l2)
    kin = inner_snap2(l1, l2)
    use_up = elbow != "down"
    use_dn = elbow != "up"
    pen_dn = NO_REF_DOWN_PENALTY if (not have_ref and elbow == "nearest") else 0.0
    cos, sin, acos, atan2, sqrt = math.cos, math.sin, math.acos, math.atan2, math.sqrt

    def pose(psi: float, branch: int) -> tuple[float, float, float, float, int] | None:
        """Best in-limit (cost, q1, q2, q3, branch) at this pitch; ``branch`` -1 means either."""
        wx = x - l3 * cos(psi)
        wy = y - l3 * sin(psi)
        rw2 = wx * wx + wy * wy
        c = (rw2 - k1) * k2
        if c >= 1.0 - COS_TOL:
            c = 1.0
        elif c <= -1.0 + COS_TOL and (c < -1.0 or rw2 <= kin):
            c = -1.0
        q2a = acos(c)
        th = atan2(wy, wx)
        b = atan2(l2 * sqrt(1.0 - c * c), l1 + l2 * c)
        out = None
        if use_up and branch != 1:
            ws = _wrap3(th + b, -q2a, psi - th - b + q2a, ref, lo, hi)
            if ws is not None:
                w1, w2, w3 = ws
                out = ((w1 - r1) ** 2 + (w2 - r2) ** 2 + (w3 - r3) ** 2, w1, w2, w3, 0)
        if use_dn and branch != 0:
            ws = _wrap3(th - b, q2a, psi - th + b - q2a, ref, lo, hi)
            if ws is not None:
                w1, w2, w3 = ws
                cd = (w1 - r1) ** 2 + (w2 - r2) ** 2 + (w3 - r3) ** 2 + pen_dn
                if out is None or cd < out[0]:
                    out = (cd, w1, w2, w3, 1)
        return out

    # candidates: (sign, t); the first is the current pitch projected onto the nearer arc
    dc = r1 + r2 + r3 - thp
    dc -= TWO_PI * round(dc / TWO_PI)
    sgc = -1.0 if dc < 0.0 else 1.0
    tc = 0.0 if span <= 0.0 else min(1.0, max(0.0, (abs(dc) - al) / span))
    best_cost = _INF
    best: tuple[float, float, float] = (0.0, 0.0, 0.0)
    best_sg, best_t, best_br = 1.0, 0.0, 0
    for sg, t in [(sgc, tc), *_TS]:
        p = pose(thp + sg * (al + span * t), -1)
        if p is not None and p[0] < best_cost:
            best_cost = p[0]
            best = (p[1], p[2], p[3])
            best_sg, best_t, best_br = sg, t, p[4]
    if best_cost == _INF:
        return None
    if span > 0.0:
        sgb = 1.0 if best_br == 0 else -1.0  # sign of q1's beta term
        for _ in range(GN_STEPS):
            psi = thp + best_sg * (al + span * best_t)
            wx = x - l3 * cos(psi)
            wy = y - l3 * sin(psi)
            rw2 = wx * wx + wy * wy
            c = (rw2 - k1) * k2
            s = sqrt(max(0.0, 1.0 - c * c))
            if s < S_MIN or rw2 == 0.0:
                break
            dwx, dwy = l3 * sin(psi), -l3 * cos(psi)
            dc_ = 2.0 * (wx * dwx + wy * dwy) * k2
            dq2a = -dc_ / s
            dth = (wx * dwy - wy * dwx) / rw2
            dbe = dq2a * (l2 * l2 + l1 * l2 * c) / rw2
            d1 = dth + sgb * dbe
            d2 = -sgb * dq2a
            d3 = 1.0 - d1 - d2
            e1, e2, e3 = best[0] - r1, best[1] - r2, best[2] - r3
            den = d1 * d1 + d2 * d2 + d3 * d3
            dpsi = -(e1 * d1 + e2 * d2 + e3 * d3) / den
            dt = best_sg * dpsi / span
            lim_dt = 1.0 / SAMPLES
            dt = min(lim_dt, max(-lim_dt, dt))
            t_new = min(1.0, max(0.0, best_t + dt))
            if t_new == best_t:
                break
            p = pose(thp + best_sg * (al + span * t_new), best_br)
            if p is None or not p[0] < best_cost:
                break
            best_cost = p[0]
            best = (p[1], p[2], p[3])
            best_t = t_new
    if best_br == 1:
        best_cost -= pen_dn
    return best_cost, best


def _wrap_cols(
    q: FloatArray, ref: FloatArray, lim: FloatArray
) -> tuple[FloatArray, BoolArray, FloatArray]:
    """Wrap the last axis (3 joints) of q (..., 3) nearest ref; (wrapped, ok, cost)."""
    out = np.empty_like(q)
    ok = np.ones(q.shape[:-1], dtype=np.bool_)
    cost = np.zeros(q.shape[:-1])
    for j in range(3):
        w, okj = wrap_vec(q[..., j], ref[..., j], float(lim[j, 0]), float(lim[j, 1]))
        out[..., j] = w
        ok &= okj
        d = w - ref[..., j]
        cost += d * d
    return out, ok, cost


def _poses_vec(
    lengths: FloatArray, px: FloatArray, py: FloatArray, psi: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Raw (th, beta, q2a, c, rw2) for the wrist at each pitch; shapes follow psi."""
    l1, l2, l3 = float(lengths[0]), float(lengths[1]), float(lengths[2])
    wx = px - l3 * np.cos(psi)
    wy = py - l3 * np.sin(psi)
    rw2 = wx * wx + wy * wy
    c = (rw2 - (l1 * l1 + l2 * l2)) * (1.0 / (2.0 * l1 * l2))
    fold = (c <= -1.0 + COS_TOL) & ((c < -1.0) | (rw2 <= inner_snap2(l1, l2)))
    c = np.where(c >= 1.0 - COS_TOL, 1.0, np.where(fold, -1.0, c))
    q2a = np.arccos(c)
    th = np.arctan2(wy, wx)
    b = np.arctan2(l2 * np.sqrt(1.0 - c * c), l1 + l2 * c)
    return th, b, q2a, c, rw2


def solve_free_vec(
    lengths: FloatArray,
    lim: FloatArray,
    points: FloatArray,
    ref: FloatArray,
    have_ref: bool,
    elbow: str,
    samples: int = SAMPLES,
) -> tuple[FloatArray, BoolArray]:
    """Vectorised ``solve_free_scalar``: (angles (B, 3), NaN where not found; ok (B,))."""
    l1, l2, l3 = float(lengths[0]), float(lengths[1]), float(lengths[2])
    nb = points.shape[0]
    x, y = points[:, 0], points[:, 1]
    r = np.hypot(x, y)
    thp = np.arctan2(y, x)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv = 1.0 / (2.0 * l3 * r)
        a = (r * r + l3 * l3 - (l1 + l2) ** 2) * inv
        b = (r * r + l3 * l3 - (l1 - l2) ** 2) * inv
    zero = r < R_ZERO
    a[zero] = -1.0
    b[zero] = 1.0
    has_arc = ~((a > 1.0 + 1e-9) | (b < -1.0 - 1e-9))
    al = np.arccos(np.clip(b, -1.0, 1.0))
    be = np.arccos(np.clip(a, -1.0, 1.0))
    al[zero] = 0.0
    be[zero] = math.pi
    span = be - al
    dc = ref.sum(axis=1) - thp
    dc -= TWO_PI * np.round(dc / TWO_PI)
    sgc = np.where(dc < 0.0, -1.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        tc = np.where(span <= 0.0, 0.0, np.clip((np.abs(dc) - al) / span, 0.0, 1.0))
    grid = _TS if samples == SAMPLES else _sample_ts(samples)
    ts = np.array([t for _, t in grid])
    sgs = np.array([sg for sg, _ in grid])
    sg_all = np.concatenate((sgc[:, None], np.broadcast_to(sgs, (nb, sgs.size))), axis=1)
    t_all = np.concatenate((tc[:, None], np.broadcast_to(ts, (nb, ts.size))), axis=1)
    psi = thp[:, None] + sg_all * (al[:, None] + span[:, None] * t_all)
    th, bb, q2a, _, _ = _poses_vec(lengths, x[:, None], y[:, None], psi)
    q1 = np.stack((th + bb, th - bb), axis=-1)
    q2 = np.stack((-q2a, q2a), axis=-1)
    q3 = psi[..., None] - q1 - q2
    raw = np.stack((q1, q2, q3), axis=-1)  # (B, S, 2, 3)
    refb = ref[:, None, None, :]
    wq, ok, cost = _wrap_cols(raw, np.broadcast_to(refb, raw.shape), lim)
    pen_dn = NO_REF_DOWN_PENALTY if (not have_ref and elbow == "nearest") else 0.0
    cost[..., 1] += pen_dn
    cost[~ok] = np.inf
    if elbow == "up":
        cost[..., 1] = np.inf
    elif elbow == "down":
        cost[..., 0] = np.inf
    cost[~has_arc] = np.inf
    flat = cost.reshape(nb, -1)
    k = np.argmin(flat, axis=1)
    rows = np.arange(nb)
    best_cost = flat[rows, k]
    good = np.isfinite(best_cost)
    si, br = np.divmod(k, 2)
    best = wq[rows, si, br]
    best_sg = sg_all[rows, si]
    best_t = t_all[rows, si]
    sgb = np.where(br == 0, 1.0, -1.0)
    active = good & (span > 0.0)
    k1 = l1 * l1 + l2 * l2
    k2 = 1.0 / (2.0 * l1 * l2)
    lim_dt = 1.0 / samples
    for _ in range(GN_STEPS):
        if not active.any():
            break
        psi_b = thp + best_sg * (al + span * best_t)
        sn, cs = np.sin(psi_b), np.cos(psi_b)
        wx = x - l3 * cs
        wy = y - l3 * sn
        rw2 = wx * wx + wy * wy
        c = (rw2 - k1) * k2
        s = np.sqrt(np.maximum(0.0, 1.0 - c * c))
        active &= (s >= S_MIN) & (rw2 != 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            dwx, dwy = l3 * sn, -l3 * cs
            dq2a = -(2.0 * (wx * dwx + wy * dwy) * k2) / s
            dth = (wx * dwy - wy * dwx) / rw2
            dbe = dq2a * (l2 * l2 + l1 * l2 * c) / rw2
            d1 = dth + sgb * dbe
            d2 = -sgb * dq2a
            d3 = 1.0 - d1 - d2
            e = best - ref
            den = d1 * d1 + d2 * d2 + d3 * d3
            dpsi = -(e[:, 0] * d1 + e[:, 1] * d2 + e[:, 2] * d3) / den
            dt = np.clip(best_sg * dpsi / span, -lim_dt, lim_dt)
        t_new = np.clip(best_t + dt, 0.0, 1.0)
        active &= t_new != best_t
        if not active.any():
            break
        psi_n = thp + best_sg * (al + span * t_new)
        th, bb, q2a, _, _ = _poses_vec(lengths, x, y, psi_n)
        n1 = th + sgb * bb
        n2 = -sgb * q2a
        rawn = np.stack((n1, n2, psi_n - n1 - n2), axis=-1)
        wn, okn, cn = _wrap_cols(rawn, ref, lim)
        cn = cn + np.where(br == 1, pen_dn, 0.0)
        acc = active & okn & (cn < best_cost)
        best[acc] = wn[acc]
        best_cost = np.where(acc, cn, best_cost)
        best_t = np.where(acc, t_new, best_t)
        active &= acc
    best[~good] = np.nan
    return best, good


def solve_free_rows(
    lengths: FloatArray,
    lim: FloatArray,
    points: FloatArray,
    ref: FloatArray,
    have_ref: bool,
    elbow: str,
) -> tuple[FloatArray, BoolArray]:
    """Coarse search, then the dense one for the rows it left unsolved (the batch path)."""
    q, good = solve_free_vec(lengths, lim, points, ref, have_ref, elbow)
    if not good.all():
        idx = np.nonzero(~good)[0]
        qd, okd = solve_free_vec(
            lengths, lim, points[idx], ref[idx], have_ref, elbow, DENSE_SAMPLES
        )
        q[idx] = qd
        good[idx] = okd
    return q, good
