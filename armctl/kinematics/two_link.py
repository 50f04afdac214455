"""Two segments: the law-of-cosines closed form, as a scalar fast path and a vectorised batch.

Postures: "up" has the elbow to the left of the root->target line (above it when reaching forward
along +x), i.e. joint 1 <= 0; "down" is its mirror image, joint 1 >= 0. The scalar path uses
``math`` on floats because numpy's per-call overhead (~1 us a ufunc) would dominate a single solve.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from armctl.errors import KinematicsError
from armctl.kinematics._common import (
    COS_TOL,
    FloatArray,
    clamp_free,
    limit_error,
    worst_violation,
    wrap_scalar,
    wrap_vec,
)
from armctl.kinematics.protocol import ELBOWS

# When there is no current posture to be near, "nearest" means elbow up (the natural posture of a
# table-top arm reaching forward and down), falling back to elbow down if limits block up.
DEFAULT_ELBOW = "up"
# A target within this fraction of the reach from the root (only possible if l1 == l2) leaves joint
# 0 free; squared. Rounding puts "the root" ~1e-17 m off it, and atan2 of that noise is arbitrary.
ROOT_TOL2 = 1e-24
# Distance tolerance of the reach test, as a fraction of the reach (a clamped cosine there moves
# the tip by at most this much: far below the 1e-9 m the solvers promise).
REACH_TOL = 1e-12


def inner_snap2(l1: float, l2: float) -> float:
    """Squared radius up to which a cosine near -1 may be snapped to -1 (fully folded).

    At the outer edge the snap moves the tip only to second order; at the inner edge it moves it by
    ~l1*l2*eps/|l1 - l2|, which is large when l1 ~= l2. So fold only if the radius is already within
    1e-12 of the reach of the inner radius.
    """
    return (abs(l1 - l2) + 1e-12 * (l1 + l2)) ** 2


def check_elbow(elbow: str) -> None:
    if elbow not in ELBOWS:
        raise KinematicsError(f"elbow must be one of {', '.join(ELBOWS)}, got {elbow!r}")


def solve2_scalar(
    l1: float,
    l2: float,
    lo: tuple[float, ...],
    hi: tuple[float, ...],
    x: float,
    y: float,
    ref: tuple[float, float] | None,
    elbow: str,
) -> tuple[float, float]:
    """Solve a target the caller has checked is in the band; JointLimitError if blocked."""
    res = solve2_opt(l1, l2, lo, hi, x, y, ref, elbow)
    if res is not None:
        return res
    th, b, q2 = _raw2(l1, l2, lo, hi, x, y, ref)
    lim = np.array([[lo[0], hi[0]], [lo[1], hi[1]]])
    cands = []
    if elbow != "down":
        cands.append(("the elbow-up posture", np.array([th + b, -q2])))
    if elbow != "up":
        cands.append(("the elbow-down posture", np.array([th - b, q2])))
    raise _blocked(cands, lim)


def _raw2(
    l1: float,
    l2: float,
    lo: tuple[float, ...],
    hi: tuple[float, ...],
    x: float,
    y: float,
    ref: tuple[float, float] | None,
) -> tuple[float, float, float]:
    """(theta, beta, q2): up = (theta + beta, -q2), down = (theta - beta, q2), not yet wrapped."""
    r2 = x * x + y * y
    c = (r2 - (l1 * l1 + l2 * l2)) * (1.0 / (2.0 * l1 * l2))
    if c >= 1.0 - COS_TOL:
        c = 1.0
    elif c <= -1.0 + COS_TOL and (c < -1.0 or r2 <= inner_snap2(l1, l2)):
        c = -1.0
    q2 = math.acos(c)
    s = math.sqrt(1.0 - c * c)
    if r2 <= ROOT_TOL2 * (l1 + l2) ** 2:
        # target on the root (l1 == l2): joint 0 does not move the tip; keep it where it is
        return clamp_free(0.0 if ref is None else ref[0], lo[0], hi[0]), 0.0, q2
    return math.atan2(y, x), math.atan2(l2 * s, l1 + l2 * c), q2


def solve2_opt(
    l1: float,
    l2: float,
    lo: tuple[float, ...],
    hi: tuple[float, ...],
    x: float,
    y: float,
    ref: tuple[float, float] | None,
    elbow: str,
) -> tuple[float, float] | None:
    """``solve2_scalar`` returning None where it would raise: a blocked posture is a normal
    outcome for callers that try several (the yaw arm's two yaws), and building the error costs
    more than the solve."""
    th, b, q2 = _raw2(l1, l2, lo, hi, x, y, ref)
    r1, rr2 = (0.0, 0.0) if ref is None else ref
    up1 = wrap_scalar(th + b, r1, lo[0], hi[0])
    up2 = wrap_scalar(-q2, rr2, lo[1], hi[1])
    dn1 = wrap_scalar(th - b, r1, lo[0], hi[0])
    dn2 = wrap_scalar(q2, rr2, lo[1], hi[1])
    up_ok = up1 is not None and up2 is not None and elbow != "down"
    dn_ok = dn1 is not None and dn2 is not None and elbow != "up"
    if up_ok and dn_ok:
        assert up1 is not None and up2 is not None and dn1 is not None and dn2 is not None
        if ref is None:
            return up1, up2
        cu = (up1 - r1) ** 2 + (up2 - rr2) ** 2
        cd = (dn1 - r1) ** 2 + (dn2 - rr2) ** 2
        return (up1, up2) if cu <= cd else (dn1, dn2)
    if up_ok:
        assert up1 is not None and up2 is not None
        return up1, up2
    if dn_ok:
        assert dn1 is not None and dn2 is not None
        return dn1, dn2
    return None


def _blocked(cands: list[tuple[str, FloatArray]], lim: FloatArray) -> Exception:
    best: tuple[float, int, float, str] | None = None
    for what, q in cands:
        j, v, a = worst_violation(q, lim)
        if best is None or v < best[0]:
            best = (v, j, a, what)
    assert best is not None
    _, j, a, what = best
    return limit_error(j, a, float(lim[j, 0]), float(lim[j, 1]), what)


def candidates2_vec(
    l1: float, l2: float, x: FloatArray, y: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    """(theta, beta, q2, reach_ok): up = (theta + beta, -q2), down = (theta - beta, q2)."""
    r2 = x * x + y * y
    c = (r2 - (l1 * l1 + l2 * l2)) * (1.0 / (2.0 * l1 * l2))
    # reach by distance, with a tolerance in metres: a cosine tolerance alone is too tight at the
    # inner edge when l1 and l2 differ a lot (c's rounding error grows like r^2 / (l1 l2))
    tol = REACH_TOL * (l1 + l2)
    with np.errstate(invalid="ignore"):
        r = np.sqrt(r2)
    reach = ((c >= -1.0 - COS_TOL) | (r >= abs(l1 - l2) - tol)) & (
        (c <= 1.0 + COS_TOL) | (r <= l1 + l2 + tol)
    )
    c = np.clip(c, -1.0, 1.0)
    c[c >= 1.0 - COS_TOL] = 1.0
    c[(c <= -1.0 + COS_TOL) & (x * x + y * y <= inner_snap2(l1, l2))] = -1.0
    q2 = np.arccos(c)
    s = np.sqrt(1.0 - c * c)
    th = np.arctan2(y, x)
    b = np.arctan2(l2 * s, l1 + l2 * c)
    return th, b, q2, reach


def solve2_vec(
    l1: float,
    l2: float,
    lim: FloatArray,
    x: FloatArray,
    y: FloatArray,
    ref: FloatArray | None,
    elbow: str,
    band: NDArray[np.bool_],
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Batch closed form: (angles (N, 2), NaN rows where infeasible; ok (N,)).

    Same arithmetic and the same choice rule as ``solve2_scalar`` (up to last-bit differences
    between numpy's and libm's trig), so batch and single answers agree.
    """
    # ``band``: the caller's reach test by distance (the same test the scalar path uses), so batch
    # and single agree at the band's edges; rows outside it are computed on clamped numbers, then
    # dropped
    with np.errstate(invalid="ignore"):
        th, b, q2, _ = candidates2_vec(l1, l2, x, y)
    reach = band
    r1: FloatArray | float
    rr2: FloatArray | float
    if ref is None:
        r1, rr2 = 0.0, 0.0
    else:
        r1, rr2 = ref[:, 0], ref[:, 1]
    with np.errstate(invalid="ignore"):
        zero = (x * x + y * y) <= ROOT_TOL2 * (l1 + l2) ** 2
    if zero.any():
        base = np.broadcast_to(np.asarray(r1, dtype=np.float64), x.shape)
        th = th.copy()
        th[zero] = [clamp_free(float(v), float(lim[0, 0]), float(lim[0, 1])) for v in base[zero]]
        b = b.copy()
        b[zero] = 0.0
    n = x.shape[0]
    out = np.full((n, 2), np.nan)
    ok = np.zeros(n, dtype=np.bool_)
    lo0, hi0, lo1, hi1 = float(lim[0, 0]), float(lim[0, 1]), float(lim[1, 0]), float(lim[1, 1])
    if elbow != "down":
        u1, k1 = wrap_vec(th + b, r1, lo0, hi0)
        u2, k2 = wrap_vec(-q2, rr2, lo1, hi1)
        up_ok = k1 & k2 & reach
    if elbow != "up":
        d1, m1 = wrap_vec(th - b, r1, lo0, hi0)
        d2, m2 = wrap_vec(q2, rr2, lo1, hi1)
        dn_ok = m1 & m2 & reach
    if elbow == "up":
        pick_up = up_ok
        pick_dn = np.zeros(n, dtype=np.bool_)
    elif elbow == "down":
        pick_dn = dn_ok
        pick_up = np.zeros(n, dtype=np.bool_)
    else:
        if ref is None:
            pick_up = up_ok
        else:
            cu = (u1 - r1) ** 2 + (u2 - rr2) ** 2
            cd = (d1 - r1) ** 2 + (d2 - rr2) ** 2
            pick_up = up_ok & (~dn_ok | (cu <= cd))
        pick_dn = dn_ok & ~pick_up
    if elbow != "down":
        out[pick_up, 0] = u1[pick_up]
        out[pick_up, 1] = u2[pick_up]
    if elbow != "up":
        out[pick_dn, 0] = d1[pick_dn]
        out[pick_dn, 1] = d2[pick_dn]
    ok = pick_up | pick_dn
    return out, ok
