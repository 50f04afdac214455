"""Shared numerics for the kinematics solvers: tolerances, angle wrapping, input checks, messages.

Wrapping is where joint limits meet the solvers. Every closed form produces angles in a principal
range (atan2/acos), but a joint may allow e.g. [0, 2pi] or [-270, 270] degrees; so each angle is
moved by whole turns to the equivalent *inside* its limits that is nearest a reference (the current
posture), and only if no equivalent fits is the posture rejected. Unlimited joints therefore stay
continuous along a path instead of jumping at +-pi.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armctl.errors import JointLimitError, KinematicsError, UnreachableError

FloatArray = NDArray[np.float64]

TWO_PI = 2.0 * math.pi
INV_2PI = 1.0 / TWO_PI
# An angle this far (rad) outside a limit is treated as rounding and snapped onto the limit.
# Rounding in atan2/acos chains is ~1e-15 rad in general, but near a fully folded elbow acos
# amplifies it to ~1e-10 rad; the snap moves the tip by at most this times the tip's distance from
# the joint (there, small), so <= 1e-9 m for arms under 1 m.
ANGLE_TOL = 1e-9
# A law-of-cosines cosine within this of +-1 is taken as exactly +-1. Near full (or innermost) reach
# acos amplifies rounding to ~1e-8 rad, which would fail a limit placed at the straight posture; the
# snap moves the tip only to second order. Kept small (a snap changes the elbow by up to
# sqrt(2 * COS_TOL) ~ 1.4e-7 rad, which can itself cross a limit set right there).
COS_TOL = 1e-14
# Relative reach tolerance: a target this fraction of the outer radius beyond the band still solves
# (the cosine is clamped), so a target at exactly full reach computed by forward kinematics solves.
REACH_RTOL = 1e-12


def parse_lengths(lengths: Sequence[float] | FloatArray) -> FloatArray:
    """Strict: a zero or negative length makes the solvers divide by zero or mirror silently."""
    try:
        arr = np.array(lengths, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise KinematicsError(
            f"segment lengths must be numbers in metres, got {lengths!r}"
        ) from exc
    if arr.size == 0:
        raise KinematicsError("a chain needs at least one segment length (metres)")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise KinematicsError(
            f"segment lengths must be finite and > 0 metres, got {arr.tolist()}",
            hint="give every segment's length in metres",
        )
    return arr


def parse_limits(
    limits: Sequence[tuple[float, float] | None] | FloatArray | None, n: int
) -> FloatArray:
    """(n, 2) array of [lower, upper] radians; ``None`` (for all, or one joint) means unlimited."""
    out = np.empty((n, 2), dtype=np.float64)
    out[:, 0] = -np.inf
    out[:, 1] = np.inf
    if limits is None:
        return out
    rows = list(limits)
    if len(rows) != n:
        raise KinematicsError(f"expected {n} joint limits (one per joint), got {len(rows)}")
    for i, row in enumerate(rows):
        if row is None:
            continue
        try:
            lo, hi = (float(v) for v in row)
        except (TypeError, ValueError) as exc:
            raise KinematicsError(
                f"joint {i} limits must be a (lower, upper) pair in radians, got {row!r}"
            ) from exc
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise KinematicsError(
                f"joint {i} limits must satisfy lower <= upper (radians), got ({lo}, {hi})"
            )
        out[i] = (lo, hi)
    return out


def as_point(target: Any, dim: int) -> tuple[float, ...]:
    """A target as ``dim`` Python floats (fast for the scalar solvers); shape errors are typed."""
    if isinstance(target, np.ndarray) and target.dtype == np.float64 and target.shape == (dim,):
        return tuple(target.tolist())
    try:
        vals = tuple(float(v) for v in target)
    except (TypeError, ValueError) as exc:
        raise KinematicsError(f"target must be {dim} numbers (metres), got {target!r}") from exc
    if len(vals) != dim:
        raise KinematicsError(f"target must be {dim} numbers (metres), got {len(vals)}")
    return vals


def as_angles_tuple(angles: Any, n: int, what: str = "angles") -> tuple[float, ...]:
    """``as_angles`` as Python floats, for the scalar solvers; a float64 array or a sequence of
    floats skips numpy's conversion (the common case, and several microseconds of a solve)."""
    if isinstance(angles, np.ndarray):
        if angles.shape == (n,) and angles.dtype == np.float64:
            vals = tuple(angles.tolist())
        else:
            vals = tuple(as_angles(angles, n, what).tolist())
    elif isinstance(angles, (list, tuple)) and len(angles) == n:
        try:
            vals = tuple(float(v) for v in angles)
        except (TypeError, ValueError):
            vals = tuple(as_angles(angles, n, what).tolist())
    else:
        vals = tuple(as_angles(angles, n, what).tolist())
    if not all(map(math.isfinite, vals)):  # the loop in C: a solve's fixed cost
        raise KinematicsError(f"{what} must be finite, got {list(vals)}")
    return vals


def as_angles(angles: Any, n: int, what: str = "angles") -> FloatArray:
    arr = np.asarray(angles, dtype=np.float64)
    if arr.shape != (n,):
        raise KinematicsError(f"{what} must be {n} joint angles (radians), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise KinematicsError(f"{what} must be finite, got {arr.tolist()}")
    return arr


def as_batch(points: Any, dim: int) -> FloatArray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise KinematicsError(f"targets must have shape (N, {dim}) in metres, got {arr.shape}")
    return arr


def as_batch_current(current: Any, count: int, n: int) -> FloatArray | None:
    """``current`` for a batch: None, one posture (n,) shared by all rows, or one per row (N, n)."""
    if current is None:
        return None
    arr = np.asarray(current, dtype=np.float64)
    if arr.shape == (n,):
        arr = np.broadcast_to(arr, (count, n))
    elif arr.shape != (count, n):
        raise KinematicsError(f"current must have shape ({n},) or ({count}, {n}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise KinematicsError("current posture must be finite")
    return np.ascontiguousarray(arr)


def wrap_scalar(a: float, ref: float, lo: float, hi: float) -> float | None:
    """The whole-turn equivalent of ``a`` inside [lo, hi] nearest ``ref``; None if none fits."""
    a0 = a + TWO_PI * round((ref - a) * INV_2PI)
    if lo <= a0 <= hi:
        return a0
    if a0 < lo:
        if a0 < lo - ANGLE_TOL:
            # the smallest equivalent >= lo is the nearest to ref (a0 was within pi of ref)
            a0 += TWO_PI * math.ceil((lo - ANGLE_TOL - a0) / TWO_PI)
    elif a0 > hi + ANGLE_TOL:
        a0 -= TWO_PI * math.ceil((a0 - hi - ANGLE_TOL) / TWO_PI)
    if a0 < lo - ANGLE_TOL or a0 > hi + ANGLE_TOL:
        return None
    return min(max(a0, lo), hi)


def wrap_vec(
    a: FloatArray, ref: FloatArray | float, lo: float, hi: float
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Vectorised ``wrap_scalar``: (wrapped, ok). Fast path when everything is already inside."""
    a0 = a + TWO_PI * np.round((ref - a) * INV_2PI)
    if lo == -math.inf and hi == math.inf:
        return a0, np.ones(a0.shape, dtype=np.bool_)
    ok = (a0 >= lo) & (a0 <= hi)
    if ok.all():
        return a0, ok
    idx = np.nonzero(~ok)
    s = a0[idx]
    with np.errstate(invalid="ignore"):
        up = np.where(s < lo - ANGLE_TOL, np.ceil((lo - ANGLE_TOL - s) / TWO_PI), 0.0)
        dn = np.where(s > hi + ANGLE_TOL, np.ceil((s - hi - ANGLE_TOL) / TWO_PI), 0.0)
    s = s + TWO_PI * (up - dn)
    good = (s >= lo - ANGLE_TOL) & (s <= hi + ANGLE_TOL)
    a0[idx] = np.clip(s, lo, hi)
    ok[idx] = good
    return a0, ok


def clamp_free(ref: float, lo: float, hi: float) -> float:
    """A *free* joint (its value does not move the tip) takes the in-limit value nearest ``ref``."""
    w = wrap_scalar(ref, ref, lo, hi)
    if w is not None:
        return w
    return min(max(ref, lo), hi)


def deg(x: float) -> str:
    return f"{math.degrees(x):.1f}"


def unreachable(
    dist: float, inner: float, outer: float, origin: str, target: Sequence[float]
) -> UnreachableError:
    # millimetres, the unit users give targets in, with enough digits that a target a hair
    # outside the band does not print as if it were on its edge
    pt = ", ".join(f"{v * 1e3:.2f}" for v in target)
    where = "beyond the arm's reach" if dist > outer else "inside the arm's inner dead zone"
    return UnreachableError(
        f"target ({pt}) mm is {dist * 1e3:.3f} mm from the {origin}: {where}; the reachable "
        f"band is {inner * 1e3:.3f}..{outer * 1e3:.3f} mm from it"
    )


def not_finite(target: Sequence[float]) -> UnreachableError:
    return UnreachableError(f"target {tuple(target)} is not finite", hint="give finite coordinates")


def deg_apart(angle: float, lo: float, hi: float) -> tuple[str, str, str]:
    """``angle``, ``lo``, ``hi`` in degrees with the fewest decimals (1..6) that show the angle
    apart from the limits: never "-97.0 deg, outside its range [-97.0, 97.0]"."""
    a, lo_d, hi_d = (math.degrees(v) for v in (angle, lo, hi))
    d = 1
    while d < 6 and any(
        r != a and f"{r:.{d}f}" == f"{a:.{d}f}" for r in (lo_d, hi_d) if math.isfinite(r)
    ):
        d += 1
    return f"{a:.{d}f}", f"{lo_d:.{d}f}", f"{hi_d:.{d}f}"


def limit_error(joint: int, angle: float, lo: float, hi: float, what: str) -> JointLimitError:
    a, lo_s, hi_s = deg_apart(angle, lo, hi)
    return JointLimitError(
        f"target reachable only outside the joint limits: {what} needs joint {joint} at "
        f"{a} deg, outside its range [{lo_s}, {hi_s}] deg",
        joint=joint,
    )


def worst_violation(q: FloatArray, lim: FloatArray) -> tuple[int, float, float]:
    """(joint, violation rad, wrapped angle) of the joint furthest outside its range in posture
    ``q``.

    Each angle is first moved by whole turns to its least-violating equivalent, so the joint named
    is one that really blocks, not one that merely came out of atan2 on the wrong side of +-pi.
    """
    best_j, best_v, best_a = 0, -1.0, float(q[0])
    for j in range(q.shape[0]):
        lo, hi = float(lim[j, 0]), float(lim[j, 1])
        a = float(q[j])
        mid = 0.5 * (lo + hi) if math.isfinite(lo + hi) else (lo if math.isfinite(lo) else hi)
        if math.isfinite(mid):
            a = a + TWO_PI * round((mid - a) / TWO_PI)
        v = max(lo - a, a - hi, 0.0)
        if v > best_v:
            best_j, best_v, best_a = j, v, a
    return best_j, best_v, best_a
