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
    """From ``start`` (n,): (angles, final tip error in metres)."""
    lo, hi = lim[:, 0], lim[:, 1]
    q = np.clip(np.asarray(start, dtype=float), lo, hi)
    tip, jac = chain.jacobian1(q)
    e = target - tip
    err2 = float(e @ e)
    mu = 1.0
    eye = np.eye(3)
    for _ in range(max_iter):
        if err2 <= tol * tol or mu > 1e10:
            break
        j = jac
        g = j.T @ e
        frozen = ((q <= lo) & (g < 0.0)) | ((q >= hi) & (g > 0.0))
        if frozen.any():
            j = j.copy()
            j[:, frozen] = 0.0
        lam = mu * err2 + 1e-18
        y = np.linalg.solve(j @ j.T + lam * eye, e)
        dq = j.T @ y
        big = float(np.abs(dq).max())
        if big > MAX_STEP:
            dq *= MAX_STEP / big
        qt = np.clip(q + dq, lo, hi)
        tip_t, jac_t = chain.jacobian1(qt)
        et = target - tip_t
        err2t = float(et @ et)
        if err2t < err2:
            q, e, err2, jac = qt, et, err2t, jac_t
            mu = max(mu * 0.3, 1e-6)
        else:
            mu *= 4.0
    return q, math.sqrt(err2)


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
    seeds = seeds_for(lim, N_SEEDS)
    if held:
        seeds[:, -held:] = ref_in[-held:]
    order = np.argsort(((seeds - ref_in) ** 2).sum(axis=1), kind="stable")
    for i in order:
        q, err = dls(chain, lim, target, seeds[i], tol)
        if err <= tol:
            return q
    return None


__all__ = ["MAX_ITER", "N_SEEDS", "TOL", "dls", "solve"]
