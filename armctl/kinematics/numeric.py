"""Numeric solvers for any number of segments: damped least squares (default) and CCD (for
comparison).

Damped least squares here is Levenberg-Marquardt on the 2-D tip error, vectorised over rows: the
damping is ``mu * |e|^2`` (Sugihara's choice), so far from the target it behaves like gradient
descent and near it like Gauss-Newton, converging quadratically to the 1e-12 m tolerance ("polish"
is just the last few iterations). Joint limits are honoured by projection: each trial step is
clipped into the limits, and joints sitting on a limit whose gradient points outwards are frozen for
that step, so the step is spent on the joints that can still move. A step is kept only if it reduces
the error (else the damping grows).

Determinism: the start is the reference posture (the current one) clipped into the limits; rows that
do not converge are retried from a fixed set of seeds (a seeded generator, drawn once per chain) all
at once, and the converged answer nearest the reference wins. No global random state is touched.

``scripts/bench_ik.py`` measures DLS against CCD (accuracy to 1e-9 m, success rate, time): CCD
converges only linearly near the target and stalls in folded postures, which is why DLS is the
default.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from armctl.kinematics._common import FloatArray

BoolArray = NDArray[np.bool_]

MAX_ITER = 100
MAX_STEP = 0.6  # rad: the largest joint change in one step (keeps the linearisation honest)
N_SEEDS = 24


def seeds_for(lim: FloatArray, count: int = N_SEEDS) -> FloatArray:
    """Fixed restart postures inside the limits (unlimited sides replaced by one turn)."""
    rng = np.random.default_rng(0x1C0FFEE)
    lo = lim[:, 0].copy()
    hi = lim[:, 1].copy()
    both = ~np.isfinite(lo) & ~np.isfinite(hi)
    lo[both], hi[both] = -np.pi, np.pi
    lo_only = ~np.isfinite(hi) & np.isfinite(lo)
    hi[lo_only] = lo[lo_only] + 2 * np.pi
    hi_only = ~np.isfinite(lo) & np.isfinite(hi)
    lo[hi_only] = hi[hi_only] - 2 * np.pi
    u: FloatArray = rng.random((count, lim.shape[0]))
    return lo + (hi - lo) * u


def tip_error_tol(lengths: FloatArray) -> float:
    return 1e-12 * max(1.0, float(lengths.sum()))


def dls(
    lengths: FloatArray,
    lim: FloatArray,
    points: FloatArray,
    start: FloatArray,
    tol: float,
    max_iter: int = MAX_ITER,
) -> tuple[FloatArray, FloatArray]:
    """Levenberg-Marquardt from ``start`` (B, n): (angles (B, n), final tip error (B,))."""
    lo, hi = lim[:, 0], lim[:, 1]
    q = np.clip(start, lo, hi)
    nb = q.shape[0]
    tx, ty = points[:, 0], points[:, 1]
    floor = 1e-14 * float(lengths.sum()) ** 2
    mu = np.full(nb, 1.0)

    def fk(qq: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        phi = np.cumsum(qq, axis=1)
        lc = lengths * np.cos(phi)
        ls = lengths * np.sin(phi)
        ex = tx - lc.sum(axis=1)
        ey = ty - ls.sum(axis=1)
        return lc, ls, ex, ey

    lc, ls, ex, ey = fk(q)
    err2 = ex * ex + ey * ey
    tol2 = tol * tol
    for _ in range(max_iter):
        active = (err2 > tol2) & (mu < 1e10)
        if not active.any():
            break
        # Jacobian of the tip: d tip / d q_i = sum over segments j >= i of L_j * (-sin, cos)(phi_j)
        jx = -np.cumsum(ls[:, ::-1], axis=1)[:, ::-1]
        jy = np.cumsum(lc[:, ::-1], axis=1)[:, ::-1]
        g = jx * ex[:, None] + jy * ey[:, None]
        frozen = ((q <= lo) & (g < 0.0)) | ((q >= hi) & (g > 0.0))
        jx[frozen] = 0.0
        jy[frozen] = 0.0
        a = (jx * jx).sum(axis=1)
        b = (jx * jy).sum(axis=1)
        d = (jy * jy).sum(axis=1)
        lam = mu * err2 + floor
        a += lam
        d += lam
        det = a * d - b * b
        yx = (d * ex - b * ey) / det
        yy = (a * ey - b * ex) / det
        dq = jx * yx[:, None] + jy * yy[:, None]
        big = np.abs(dq).max(axis=1)
        scale = np.where(big > MAX_STEP, MAX_STEP / np.maximum(big, 1e-300), 1.0)
        dq *= (scale * active)[:, None]
        qt = np.clip(q + dq, lo, hi)
        lct, lst, ext, eyt = fk(qt)
        err2t = ext * ext + eyt * eyt
        acc = active & (err2t < err2)
        mu = np.where(acc, np.maximum(mu * 0.3, 1e-6), np.where(active, mu * 4.0, mu))
        if acc.any():
            q[acc] = qt[acc]
            lc[acc] = lct[acc]
            ls[acc] = lst[acc]
            ex[acc] = ext[acc]
            ey[acc] = eyt[acc]
            err2[acc] = err2t[acc]
    return q, np.sqrt(err2)


def ccd(
    lengths: FloatArray,
    lim: FloatArray,
    points: FloatArray,
    start: FloatArray,
    tol: float,
    max_sweeps: int = 200,
) -> tuple[FloatArray, FloatArray]:
    """Cyclic coordinate descent, tip to root, clipped to limits: (angles, tip error)."""
    lo, hi = lim[:, 0], lim[:, 1]
    q = np.clip(start, lo, hi)
    n = q.shape[1]
    tx, ty = points[:, 0], points[:, 1]
    err = np.full(q.shape[0], np.inf)
    for _ in range(max_sweeps):
        for i in range(n - 1, -1, -1):
            phi = np.cumsum(q, axis=1)
            px = np.concatenate(
                (np.zeros((q.shape[0], 1)), np.cumsum(lengths * np.cos(phi), axis=1)), axis=1
            )
            py = np.concatenate(
                (np.zeros((q.shape[0], 1)), np.cumsum(lengths * np.sin(phi), axis=1)), axis=1
            )
            ax, ay = px[:, -1] - px[:, i], py[:, -1] - py[:, i]
            bx, by = tx - px[:, i], ty - py[:, i]
            rot = np.arctan2(ax * by - ay * bx, ax * bx + ay * by)
            q[:, i] = np.clip(q[:, i] + rot, lo[i], hi[i])
        phi = np.cumsum(q, axis=1)
        ex = tx - (lengths * np.cos(phi)).sum(axis=1)
        ey = ty - (lengths * np.sin(phi)).sum(axis=1)
        err = np.hypot(ex, ey)
        if (err <= tol).all():
            break
    return q, err


def solve_numeric(
    lengths: FloatArray,
    lim: FloatArray,
    points: FloatArray,
    ref: FloatArray,
    seeds: FloatArray,
    method: str = "numeric",
) -> tuple[FloatArray, BoolArray]:
    """Rows from ``ref``, then unconverged rows from every seed: (angles (B, n), converged (B,))."""
    tol = tip_error_tol(lengths)
    solver = ccd if method == "ccd" else dls
    q, err = solver(lengths, lim, points, ref.copy(), tol)
    ok = err <= tol
    todo = np.nonzero(~ok & np.isfinite(points).all(axis=1))[0]
    if todo.size:
        ns = seeds.shape[0]
        pts = np.repeat(points[todo], ns, axis=0)
        st = np.tile(seeds, (todo.size, 1))
        qs, es = solver(lengths, lim, pts, st, tol)
        qs = qs.reshape(todo.size, ns, -1)
        es = es.reshape(todo.size, ns)
        d = qs - ref[todo][:, None, :]
        cost = np.where(es <= tol, (d * d).sum(axis=2), np.inf)
        k = np.argmin(cost, axis=1)
        found = np.isfinite(cost[np.arange(todo.size), k])
        rows = todo[found]
        q[rows] = qs[np.arange(todo.size), k][found]
        ok[rows] = True
    return q, ok
