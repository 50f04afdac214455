"""Numeric inverse kinematics of a whole ``Chain`` on the tip's 3-D position.

Damped least squares (Levenberg-Marquardt with Sugihara's damping ``mu |e|^2``, as
``armctl.kinematics.numeric`` does for planar chains): far from the target it behaves like
gradient descent, near it like Gauss-Newton, converging quadratically to ``TOL``. Limits are
honoured by projection: each trial step is clipped into the limits and a joint resting on a limit
whose gradient points outwards is frozen for that step. A step is kept only if it reduces the
error. The least-norm step keeps a redundant arm near where it starts, so starting from the
current posture finds the solution nearest it.

Deterministic: the first start is the current posture (clipped into the limits), then the fixed
seeds of ``numeric.seeds_for`` (a seeded generator, no global random state), nearest the current
posture first; the first converged answer wins. Used for chains whose structure has no closed
form, and to polish a closed form on a chain that is only nearly of its structure (a URDF whose
quarter turns are written to 5 digits).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from armctl.kinematics._common import FloatArray
from armctl.kinematics.chain import Chain
from armctl.kinematics.numeric import seeds_for

TOL = 1e-10  # m: the tip on its target
MAX_ITER = 60
MAX_STEP = 0.5  # rad (or m) per step: keeps the linearisation honest
N_SEEDS = 32


def dls(chain: Chain, lim: FloatArray, target: FloatArray, start: FloatArray,
        tol: float = TOL, max_iter: int = MAX_ITER) -> tuple[FloatArray, float]:
    """From ``start`` (n,): (angles, final tip error in metres).

    In Python floats (``Chain.scalar``): for one posture numpy's per-call overhead was most of
    the time. Each iteration: the gradient ``J^T e``, the joints resting on a limit with the
    gradient pointing outwards frozen (their columns zero), ``(J J^T + lam I) y = e`` by a 3x3
    Cholesky factorisation (symmetric positive definite: ``lam > 0``), ``dq = J^T y``; numpy's
    general solver only where rounding leaves a pivot that is not positive.
    """
    sc = chain.scalar()
    lo = [float(v) for v in lim[:, 0]]
    hi = [float(v) for v in lim[:, 1]]
    q = [min(max(float(v), a), b) for v, a, b in zip(np.asarray(start, dtype=float), lo, hi,
                                                      strict=True)]
    tx, ty, tz = float(target[0]), float(target[1]), float(target[2])
    tip, jac = sc.tip_jacobian(q)
    ex, ey, ez = tx - tip[0], ty - tip[1], tz - tip[2]
    err2 = ex * ex + ey * ey + ez * ez
    mu = 1.0
    tol2 = tol * tol
    n = len(q)
    rng = range(n)
    sqrt = math.sqrt
    for _ in range(max_iter):
        if err2 <= tol2 or mu > 1e10:
            break
        cols = jac
        frozen = False
        for i in rng:
            qi = q[i]
            if qi <= lo[i] or qi >= hi[i]:
                jx, jy, jz = cols[i]
                g = jx * ex + jy * ey + jz * ez
                if (qi <= lo[i] and g < 0.0) or (qi >= hi[i] and g > 0.0):
                    if not frozen:
                        cols = list(cols)
                        frozen = True
                    cols[i] = (0.0, 0.0, 0.0)
        lam = mu * err2 + 1e-18
        s00 = s01 = s02 = s11 = s12 = s22 = 0.0
        for jx, jy, jz in cols:
            s00 += jx * jx
            s01 += jx * jy
            s02 += jx * jz
            s11 += jy * jy
            s12 += jy * jz
            s22 += jz * jz
        s00 += lam
        s11 += lam
        s22 += lam
        y0, y1, y2 = _solve_spd3(s00, s01, s02, s11, s12, s22, ex, ey, ez)
        dq = [jx * y0 + jy * y1 + jz * y2 for jx, jy, jz in cols]
        big = max(map(abs, dq)) if n else 0.0
        if big > MAX_STEP:
            f = MAX_STEP / big
            dq = [d * f for d in dq]
        qt = [min(max(q[i] + dq[i], lo[i]), hi[i]) for i in rng]
        tip_t, jac_t = sc.tip_jacobian(qt)
        etx, ety, etz = tx - tip_t[0], ty - tip_t[1], tz - tip_t[2]
        err2t = etx * etx + ety * ety + etz * etz
        if err2t < err2:
            q, ex, ey, ez, err2, jac = qt, etx, ety, etz, err2t, jac_t
            mu = max(mu * 0.3, 1e-6)
        else:
            mu *= 4.0
    return np.array(q, dtype=float), sqrt(err2)


def _solve_spd3(a00: float, a01: float, a02: float, a11: float, a12: float, a22: float,
                b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """The symmetric 3x3 system ``A y = b`` by Cholesky (A positive definite: J J^T + lam I);
    numpy's LU where rounding leaves a pivot that is not positive (a nearly singular A), as
    before."""
    d0 = a00
    if d0 > 0.0:
        l00 = math.sqrt(d0)
        l10 = a01 / l00
        l20 = a02 / l00
        d1 = a11 - l10 * l10
        if d1 > 0.0:
            l11 = math.sqrt(d1)
            l21 = (a12 - l20 * l10) / l11
            d2 = a22 - l20 * l20 - l21 * l21
            if d2 > 0.0:
                l22 = math.sqrt(d2)
                z0 = b0 / l00
                z1 = (b1 - l10 * z0) / l11
                z2 = (b2 - l20 * z0 - l21 * z1) / l22
                y2 = z2 / l22
                y1 = (z1 - l21 * y2) / l11
                y0 = (z0 - l10 * y1 - l20 * y2) / l00
                return y0, y1, y2
    m = np.array([[a00, a01, a02], [a01, a11, a12], [a02, a12, a22]])
    y = np.linalg.solve(m, np.array([b0, b1, b2]))
    return float(y[0]), float(y[1]), float(y[2])


@functools.lru_cache(maxsize=32)
def _seeds(lim_bytes: bytes, n: int) -> FloatArray:
    """``seeds_for`` the limits (given as their bytes, to be hashable), drawn once per chain and
    read-only: a generator's construction cost more than a converging solve."""
    lim = np.frombuffer(lim_bytes, dtype=np.float64).reshape(n, 2)
    out = seeds_for(lim, N_SEEDS)
    out.flags.writeable = False
    return out


def solve(chain: Chain, lim: FloatArray, target: FloatArray, current: FloatArray | None,
          tol: float = TOL, held: int = 0) -> FloatArray | None:
    """Angles putting the tip on ``target``, from ``current`` then the fixed seeds; None if no
    start converges (the target is out of reach, or only outside the limits). ``held``: the
    last joints keep their current values (the wrist roll a position target does not set)."""
    ref = np.zeros(chain.n) if current is None else np.asarray(current, dtype=float)
    ref_in = np.clip(ref, lim[:, 0], lim[:, 1])
    if held:
        lim = lim.copy()
        lim[-held:, 0] = lim[-held:, 1] = ref_in[-held:]
    q, err = dls(chain, lim, target, ref_in, tol)
    if err <= tol:
        return q
    seeds = _seeds(lim.tobytes(), lim.shape[0])
    if held:
        seeds = seeds.copy()
        seeds[:, -held:] = ref_in[-held:]
    order = np.argsort(((seeds - ref_in) ** 2).sum(axis=1), kind="stable")
    for i in order:
        q, err = dls(chain, lim, target, seeds[i], tol)
        if err <= tol:
            return q
    return None


__all__ = ["MAX_ITER", "N_SEEDS", "TOL", "dls", "solve"]
