"""Three segments, pitch free: the vectorised search (many targets at once), the batch twin of
``free3.solve_free_scalar``; same samples, same refinement, same choice rule, so batch and single
answers agree."""

from __future__ import annotations

import math

import numpy as np

from armctl.kinematics._common import ANGLE_TOL, COS_TOL, INV_2PI, TWO_PI, FloatArray, wrap_vec
from armctl.kinematics.free3 import (
    DENSE_SAMPLES,
    GN_HALVINGS,
    GN_STEPS,
    NO_REF_DOWN_PENALTY,
    S_MIN,
    SAMPLES,
    TS,
    BoolArray,
    sample_ts,
)
from armctl.kinematics.free3_setup import R_ZERO, T_PAD, elbow_window
from armctl.kinematics.two_link import inner_snap2


def wrap_rows(
    a: FloatArray, ref: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[FloatArray, BoolArray]:
    """``wrap_vec`` with limits per row (``lo``, ``hi`` broadcast against ``a``): the same
    arithmetic element by element, for a chain whose last joint's planar limits move with the
    wrist roll (``serial_batch``)."""
    a0 = a + TWO_PI * np.round((ref - a) * INV_2PI)
    ok = (a0 >= lo) & (a0 <= hi)
    if ok.all():
        return a0, ok
    with np.errstate(invalid="ignore"):
        up = np.where(a0 < lo - ANGLE_TOL, np.ceil((lo - ANGLE_TOL - a0) / TWO_PI), 0.0)
        dn = np.where(a0 > hi + ANGLE_TOL, np.ceil((a0 - hi - ANGLE_TOL) / TWO_PI), 0.0)
    s = a0 + TWO_PI * (up - dn)
    good = (s >= lo - ANGLE_TOL) & (s <= hi + ANGLE_TOL)
    return np.where(ok, a0, np.clip(s, lo, hi)), ok | good


def _rows(v: FloatArray, like: FloatArray) -> FloatArray:
    """A per-row (B,) array shaped to broadcast against ``like`` (B, ...)."""
    out: FloatArray = v.reshape(v.shape + (1,) * (like.ndim - 1))
    return out


def _wrap_cols(
    q: FloatArray, ref: FloatArray, lim: FloatArray,
    lim3: tuple[FloatArray, FloatArray] | None = None,
) -> tuple[FloatArray, BoolArray, FloatArray]:
    """Wrap the last axis (3 joints) of q (..., 3) nearest ref; (wrapped, ok, cost).
    ``lim3``: the last joint's limits per row (B,), in place of ``lim[2]``."""
    out = np.empty_like(q)
    ok = np.ones(q.shape[:-1], dtype=np.bool_)
    cost = np.zeros(q.shape[:-1])
    for j in range(3):
        if j == 2 and lim3 is not None:
            qj = q[..., j]
            w, okj = wrap_rows(qj, ref[..., j], _rows(lim3[0], qj), _rows(lim3[1], qj))
        else:
            w, okj = wrap_vec(q[..., j], ref[..., j], float(lim[j, 0]), float(lim[j, 1]))
        out[..., j] = w
        ok &= okj
        d = w - ref[..., j]
        cost += d * d
    return out, ok, cost


def _poses_vec(
    lengths: FloatArray, px: FloatArray, py: FloatArray, psi: FloatArray,
    l3: float | FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Raw (th, beta, q2a, c, rw2) for the wrist at each pitch; shapes follow psi. ``l3``:
    the last segment (per row, shaped like ``px``) in place of ``lengths[2]``."""
    l1, l2 = float(lengths[0]), float(lengths[1])
    if l3 is None:
        l3 = float(lengths[2])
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
    rows3: tuple[FloatArray, FloatArray, FloatArray] | None = None,
) -> tuple[FloatArray, BoolArray]:
    """Vectorised ``solve_free_scalar``: (angles (B, 3), NaN where not found; ok (B,)).

    ``rows3``: (last segment, last joint's lower and upper limit), each per row (B,), in place
    of ``lengths[2]`` and ``lim[2]``: a URDF chain's last virtual link turns with the wrist roll
    (``serial_batch``), so a batch of targets from different rolls has one per row."""
    l1, l2 = float(lengths[0]), float(lengths[1])
    l3: float | FloatArray = float(lengths[2]) if rows3 is None else rows3[0]
    lim3 = None if rows3 is None else (rows3[1], rows3[2])
    l3c = l3 if rows3 is None else rows3[0][:, None]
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
    win = elbow_window(float(lim[1, 0]), float(lim[1, 1]), elbow)
    if win is None:
        return np.full((nb, 3), np.nan), np.zeros(nb, dtype=np.bool_)
    if win[0] > 0.0 or win[1] < math.pi:
        # the same sub-arc as the scalar search (see ``elbow_window``)
        sub = has_arc & ~zero & (span > 0.0)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            k0 = r * r + l3 * l3 - (l1 * l1 + l2 * l2)
            den = 2.0 * l3 * r
            cmax = (k0 - 2.0 * l1 * l2 * math.cos(win[1])) / den
            cmin = (k0 - 2.0 * l1 * l2 * math.cos(win[0])) / den
            t0 = np.clip((np.arccos(np.clip(cmax, -1.0, 1.0)) - al) / span, 0.0, 1.0)
            t1 = np.clip((np.arccos(np.clip(cmin, -1.0, 1.0)) - al) / span, 0.0, 1.0)
        t0 = np.maximum(0.0, t0 - T_PAD)
        t1 = np.minimum(1.0, t1 + T_PAD)
        al = np.where(sub, al + span * t0, al)
        span = np.where(sub, span * np.maximum(0.0, t1 - t0), span)
    dc = ref.sum(axis=1) - thp
    dc -= TWO_PI * np.round(dc / TWO_PI)
    sgc = np.where(dc < 0.0, -1.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        tc = np.where(span <= 0.0, 0.0, np.clip((np.abs(dc) - al) / span, 0.0, 1.0))
    grid = TS if samples == SAMPLES else sample_ts(samples)
    ts = np.array([t for _, t in grid])
    sgs = np.array([sg for sg, _ in grid])
    sg_all = np.concatenate((sgc[:, None], np.broadcast_to(sgs, (nb, sgs.size))), axis=1)
    t_all = np.concatenate((tc[:, None], np.broadcast_to(ts, (nb, ts.size))), axis=1)
    psi = thp[:, None] + sg_all * (al[:, None] + span[:, None] * t_all)
    th, bb, q2a, _, _ = _poses_vec(lengths, x[:, None], y[:, None], psi, l3c)
    q1 = np.stack((th + bb, th - bb), axis=-1)
    q2 = np.stack((-q2a, q2a), axis=-1)
    q3 = psi[..., None] - q1 - q2
    raw = np.stack((q1, q2, q3), axis=-1)  # (B, S, 2, 3)
    refb = ref[:, None, None, :]
    wq, ok, cost = _wrap_cols(raw, np.broadcast_to(refb, raw.shape), lim, lim3)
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
    # the scalar search's Gauss-Newton steps and halvings, row by row in lock step
    halve = np.zeros(nb, dtype=np.bool_)
    nhalf = np.zeros(nb, dtype=np.int64)
    nder = np.zeros(nb, dtype=np.int64)
    dt = np.zeros(nb)
    for _ in range(GN_STEPS + GN_HALVINGS):
        active &= halve | (nder < GN_STEPS)
        if not active.any():
            break
        der = active & ~halve
        psi_b = thp + best_sg * (al + span * best_t)
        sn, cs = np.sin(psi_b), np.cos(psi_b)
        wx = x - l3 * cs
        wy = y - l3 * sn
        rw2 = wx * wx + wy * wy
        c = (rw2 - k1) * k2
        s = np.sqrt(np.maximum(0.0, 1.0 - c * c))
        active &= ~der | ((s >= S_MIN) & (rw2 != 0.0))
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
            dt_der = np.clip(best_sg * dpsi / span, -lim_dt, lim_dt)
        dt = np.where(der, dt_der, np.where(halve, dt * 0.5, dt))
        nder += der
        t_new = np.clip(best_t + dt, 0.0, 1.0)
        active &= t_new != best_t
        halve[:] = False
        if not active.any():
            break
        psi_n = thp + best_sg * (al + span * t_new)
        th, bb, q2a, _, _ = _poses_vec(lengths, x, y, psi_n, l3)
        n1 = th + sgb * bb
        n2 = -sgb * q2a
        rawn = np.stack((n1, n2, psi_n - n1 - n2), axis=-1)
        wn, okn, cn = _wrap_cols(rawn, ref, lim, lim3)
        cn = cn + np.where(br == 1, pen_dn, 0.0)
        acc = active & okn & (cn < best_cost)
        best[acc] = wn[acc]
        best_cost = np.where(acc, cn, best_cost)
        best_t = np.where(acc, t_new, best_t)
        can = active & ~acc & (nhalf < GN_HALVINGS)
        nhalf += can
        halve = can
        active = acc | can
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
