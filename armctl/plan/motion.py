"""Time-parameterised paths that respect every joint's speed and acceleration limits.

A move is planned completely, sampled at the control rate, and checked (joint ranges, per-step
cap) before the first byte is written: all or nothing. Two shapes:

* ``plan_joint_move``: every joint travels its own straight line in joint space, all arriving
  together; a trapezoidal velocity profile on the common path parameter ``s`` in [0, 1].
* ``plan_line_move``: the tip travels a straight line in Cartesian space; each control sample is
  solved by IK from the previous one (so the posture never flips), and the time scaling is
  stretched until the sampled joint velocities and accelerations are within limits.

Everything here is SI: seconds, radians, metres.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from armctl.errors import KinematicsError, MotionError


@dataclass(frozen=True)
class Path:
    times: np.ndarray  # (steps,), starts at 0
    angles: np.ndarray  # (steps, n), row 0 = the start posture
    tips: np.ndarray | None = None  # (steps, d) tip positions, for plots and reports

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    @property
    def steps(self) -> int:
        return len(self.times)


@dataclass(frozen=True)
class Profile:
    """Trapezoidal velocity profile of s: 0 -> 1 with peak speed v and acceleration a."""

    v: float
    a: float

    @property
    def duration(self) -> float:
        if self.v * self.v / self.a >= 1.0:  # never reaches v: a triangle
            return 2.0 * math.sqrt(1.0 / self.a)
        return 1.0 / self.v + self.v / self.a

    def s(self, t: np.ndarray) -> np.ndarray:
        a = self.a
        v = min(self.v, math.sqrt(a))  # triangle peak
        ta = v / a
        total = self.duration
        t = np.clip(t, 0.0, total)
        out = np.empty_like(t)
        acc = t < ta
        dec = t > total - ta
        cru = ~acc & ~dec
        out[acc] = 0.5 * a * t[acc] ** 2
        out[cru] = 0.5 * a * ta**2 + v * (t[cru] - ta)
        td = total - t[dec]
        out[dec] = 1.0 - 0.5 * a * td**2
        return np.clip(out, 0.0, 1.0)

    def stretched_to(self, duration: float) -> Profile:
        """The profile with the same peak acceleration that lasts ``duration`` (>= own)."""
        if duration <= self.duration:
            return self
        a = self.a
        disc = a * a * duration * duration - 4.0 * a
        v = (a * duration - math.sqrt(max(disc, 0.0))) / 2.0
        return Profile(v=v, a=a)

    def slowed(self, k: float) -> Profile:
        """Time scaled by ``k`` >= 1: speeds / k, accelerations / k^2."""
        return Profile(v=self.v / k, a=self.a / (k * k))


#: the most control samples one plan may have, whatever the limits say: a plan is held in memory
#: whole (checked before the first byte is sent), so its size is bounded here, not by luck
#: (200,000 samples: over an hour at 50 Hz, a few tens of MB for a 6-joint arm)
MAX_SAMPLES = 200_000


def check_length(duration: float, dt: float, max_duration: float | None) -> None:
    """Refuse a move longer than ``max_duration`` (``motion.max_move_s``) or with more than
    ``MAX_SAMPLES`` control samples, before any memory is allocated for it."""
    if not math.isfinite(duration) or (max_duration is not None
                                       and duration > max_duration + 1e-9):
        limit = f"the {max_duration:g} s allowed" if max_duration is not None else "any limit"
        raise MotionError(
            f"this move would take {_human_time(duration)}, longer than {limit} "
            "(motion.max_move_s)",
            hint="raise the speed or shorten duration, move in shorter steps, or raise "
            "motion.max_move_s in the config", param="duration",
        )
    if duration / dt > MAX_SAMPLES:
        raise MotionError(
            f"this move would take {_human_time(duration)} at {1 / dt:g} Hz: "
            f"{math.ceil(duration / dt)} control samples, more than the {MAX_SAMPLES} a plan "
            "may have",
            hint="move in shorter steps, or lower motion.control_hz",
        )


def _human_time(seconds: float) -> str:
    if not math.isfinite(seconds) or seconds > 1e9:
        return "forever"
    if seconds < 120:
        return f"{seconds:.1f} s"
    if seconds < 7200:
        return f"{seconds:.0f} s ({seconds / 60:.0f} min)"
    return f"{seconds:.0f} s ({seconds / 3600:.1f} h)"


def _sample_times(duration: float, dt: float, max_duration: float | None = None) -> np.ndarray:
    check_length(duration, dt, max_duration)
    n = max(1, math.ceil(duration / dt - 1e-9))
    return np.linspace(0.0, duration, n + 1)


def _profile_for(span: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> Profile:
    """Fastest common profile given |dq/ds| per joint (``span``) and per-joint limits."""
    with np.errstate(divide="ignore", over="ignore"):
        v = np.min(np.where(span > 0, vmax / span, np.inf))
        a = np.min(np.where(span > 0, amax / span, np.inf))
    return Profile(v=float(v), a=float(a))


def _valid_duration(duration: float | None, max_duration: float | None = None
                    ) -> float | None:
    if duration is None:
        return None
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise MotionError(
            f"duration must be a positive number of seconds, not {duration!r}",
            hint="give duration in seconds, or leave it out", param="duration",
        )
    if max_duration is not None and duration > max_duration + 1e-9:
        raise MotionError(
            f"a {_human_time(duration)} move is longer than the {max_duration:g} s allowed "
            "(motion.max_move_s)",
            hint="move in shorter steps, or raise motion.max_move_s in the config",
        )
    return float(duration)


def _check_duration(wanted: float | None, needed: float) -> None:
    if wanted is not None and wanted + 1e-9 < needed:
        raise MotionError(
            f"a {wanted:.2f} s move would exceed the joints' speed or acceleration limits",
            hint=f"allow at least {needed:.2f} s, or leave duration out", param="duration",
        )


def plan_joint_move(
    q0: np.ndarray,
    q1: np.ndarray,
    vmax: np.ndarray,
    amax: np.ndarray,
    dt: float,
    duration: float | None = None,
    max_duration: float | None = None,
) -> Path:
    """Joint-space move q0 -> q1; ``max_duration`` (s) refuses a longer one before sampling."""
    duration = _valid_duration(duration, max_duration)
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    delta = q1 - q0
    span = np.abs(delta)
    if not np.any(span > 1e-12):
        return Path(times=np.zeros(1), angles=q0[None, :].copy())
    prof = _profile_for(span, np.asarray(vmax, float), np.asarray(amax, float))
    _check_duration(duration, prof.duration)
    if duration is not None:
        prof = prof.stretched_to(duration)
    times = _sample_times(prof.duration, dt, max_duration)
    s = prof.s(times)
    angles = q0[None, :] + s[:, None] * delta[None, :]
    angles[-1] = q1
    return Path(times=times, angles=angles)


def plan_line_move(
    q0: np.ndarray,
    p0: np.ndarray,
    p1: np.ndarray,
    solve: Callable[[np.ndarray, np.ndarray], np.ndarray],
    vmax: np.ndarray,
    amax: np.ndarray,
    dt: float,
    tip_speed: float,
    duration: float | None = None,
    max_step: float | None = None,
    solve_many: Callable[[np.ndarray], np.ndarray] | None = None,
    max_duration: float | None = None,
) -> Path:
    """Straight tip line p0 -> p1 starting from posture ``q0`` (whose tip is p0).

    ``solve_many(points (N, d)) -> postures (N, n)``, where the arm can solve a whole line in one
    vectorised call (its posture branch fixed), replaces the sample-by-sample ``solve``.

    ``solve(p, q_prev)`` is IK nearest ``q_prev``; it raises ``KinematicsError`` where the line
    leaves the workspace or the joint ranges, and the whole move is refused.

    The time scaling is not uniform: near a stretched-out (singular) posture the joints must
    turn fast for little tip motion, so the tip slows down there and only there. A forward and a
    backward pass over the finely sampled path give the fastest speed profile ds/dt that keeps
    every joint within its speed and acceleration limits (and the tip within ``tip_speed``);
    the sampled result is then checked by finite differences and stretched if curvature terms
    push a joint over its limit.

    A move longer than ``max_duration`` (s) is refused before anything is solved or sampled:
    the tip cannot go faster than ``tip_speed``, so length / tip_speed is known up front.
    """
    duration = _valid_duration(duration, max_duration)
    q0 = np.asarray(q0, dtype=float)
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    vmax = np.asarray(vmax, float)
    amax = np.asarray(amax, float)
    length = float(np.linalg.norm(p1 - p0))
    if length < 1e-9:
        q1 = solve(p1, q0)
        return plan_joint_move(q0, q1, vmax, amax, dt, duration, max_duration)
    if not (math.isfinite(tip_speed) and tip_speed > 0):
        raise MotionError(f"tip speed must be a positive number, not {tip_speed!r}")
    check_length(length / tip_speed if duration is None else duration, dt, max_duration)

    # 1. the geometric path, finely sampled (every 0.25 mm), to learn dq/ds along it.
    m = min(max(64, math.ceil(length / 0.00025)), 8000)
    s_geo = np.linspace(0.0, 1.0, m + 1)
    q_geo = _solve_along(q0, p0, p1, s_geo, solve, solve_many)
    ds = 1.0 / m
    # (s/s above a million: no limit at all, and its square stays a float)
    t_nodes = _time_optimal_nodes(q_geo, ds, vmax, amax, min(tip_speed / length, 1e6))

    # 3. sample at the control rate; the finite-difference check catches what the node grid
    #    cannot see, and a uniform stretch (speeds / k, accelerations / k^2) fixes it.
    n_nodes = m + 1
    k = 1.0
    if duration is not None:
        _check_duration(duration, float(t_nodes[-1]))
        k = duration / float(t_nodes[-1])
    for _ in range(12):
        total = float(t_nodes[-1]) * k
        times = _sample_times(total, dt, max_duration)
        s = np.interp(times / k, t_nodes, s_geo)
        idx = np.interp(s, s_geo, np.arange(n_nodes))
        angles = np.array([np.interp(idx, np.arange(n_nodes), q_geo[:, j])
                           for j in range(q_geo.shape[1])]).T
        over = float(overshoot(times, angles, vmax, amax).max())
        if over <= 1.0 + 1e-6:
            break
        if duration is not None:
            _check_duration(duration, total * over * 1.02)
        k *= over * 1.02
    else:
        raise MotionError(
            "could not time the straight line within the joints' limits",
            hint="the line passes near a singular posture; try path=joint", param="path",
        )
    # the samples that will be sent are solved exactly on the line, not interpolated
    angles = _solve_along(q0, p0, p1, s, solve, solve_many)
    tips = p0[None, :] + s[:, None] * (p1 - p0)[None, :]
    path = Path(times=times, angles=angles, tips=tips)
    if max_step is not None:
        check_steps(path, max_step)
    return path


def _time_optimal_nodes(
    q: np.ndarray, ds: float, vmax: np.ndarray, amax: np.ndarray, sdot_max: float
) -> np.ndarray:
    """Times at the path's nodes for the fastest ds/dt within joint speed and acceleration.

    Numerical time-optimal path parameterisation on x = (ds/dt)^2: per node, joint speed bounds
    x, and joint acceleration q' s'' + q'' x bounds s'' to [alpha(x), beta(x)]; the maximum
    velocity curve is where that interval closes. A forward pass accelerates as hard as beta
    allows, a backward pass brakes as alpha allows, both under the curve.
    """
    m = len(q) - 1
    d1 = np.gradient(q, ds, axis=0)  # (m+1, n)
    d2 = np.gradient(d1, ds, axis=0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        x_v = np.min(np.where(np.abs(d1) > 1e-12, (vmax / np.abs(d1)) ** 2, np.inf), axis=1)
    x_cap = np.minimum(x_v, sdot_max**2)

    def bounds(x: np.ndarray, i: np.ndarray | slice) -> tuple[np.ndarray, np.ndarray]:
        a1 = d1[i]
        a2 = d2[i]
        xx = x[:, None] if np.ndim(x) else x
        with np.errstate(divide="ignore", invalid="ignore"):
            lo = (-amax - a2 * xx) / a1
            hi = (amax - a2 * xx) / a1
        neg = a1 < 0
        lo, hi = np.where(neg, hi, lo), np.where(neg, lo, hi)
        flat = np.abs(a1) <= 1e-12
        ok_flat = np.abs(a2 * xx) <= amax
        lo = np.where(flat, np.where(ok_flat, -np.inf, np.inf), lo)
        hi = np.where(flat, np.where(ok_flat, np.inf, -np.inf), hi)
        return np.max(lo, axis=-1), np.min(hi, axis=-1)

    # maximum velocity curve, by bisection on every node at once
    all_nodes = np.arange(m + 1)
    top = np.where(np.isfinite(x_cap), x_cap, 1e6)
    lo_x = np.zeros(m + 1)
    hi_x = top.copy()
    al_top, be_top = bounds(top, all_nodes)
    ok_top = al_top <= be_top
    for _ in range(60):
        mid = 0.5 * (lo_x + hi_x)
        al, be = bounds(mid, all_nodes)
        good = al <= be
        lo_x = np.where(good, mid, lo_x)
        hi_x = np.where(good, hi_x, mid)
    mvc = np.where(ok_top, top, lo_x)

    # the passes go node by node: ``bounds`` of one node in Python floats (the same arithmetic,
    # joint by joint), which on one row cost numpy some 15 calls a node (most of a line plan)
    rows1, rows2 = d1.tolist(), d2.tolist()
    am = np.broadcast_to(np.asarray(amax, dtype=float), d1.shape[1:]).tolist()
    inf = math.inf

    def beta_at(xv: float, i: int) -> float:
        out = inf
        for a1, a2, a in zip(rows1[i], rows2[i], am, strict=True):
            ax = a2 * xv
            if abs(a1) <= 1e-12:
                h = inf if abs(ax) <= a else -inf
            else:
                h = (-a - ax) / a1 if a1 < 0 else (a - ax) / a1
            if h < out:
                out = h
        return out

    def alpha_at(xv: float, i: int) -> float:
        out = -inf
        for a1, a2, a in zip(rows1[i], rows2[i], am, strict=True):
            ax = a2 * xv
            if abs(a1) <= 1e-12:
                h = -inf if abs(ax) <= a else inf
            else:
                h = (a - ax) / a1 if a1 < 0 else (-a - ax) / a1
            if h > out:
                out = h
        return out

    mv = mvc.tolist()
    xs = [0.0] * (m + 1)
    for i in range(m):
        xs[i + 1] = min(mv[i + 1], max(0.0, xs[i] + 2.0 * ds * beta_at(xs[i], i)))
    xs[m] = 0.0
    for i in range(m - 1, -1, -1):
        xs[i] = min(xs[i], max(0.0, xs[i + 1] - 2.0 * ds * alpha_at(xs[i + 1], i + 1)))
    x = np.array(xs)
    v = np.sqrt(np.maximum(x, 0.0))
    # a node where the speed is forced to zero mid-path would stall; give it a crawl
    v[1:-1] = np.maximum(v[1:-1], 1e-6)
    dt_nodes = 2.0 * ds / np.maximum(v[:-1] + v[1:], 1e-12)
    return np.concatenate([[0.0], np.cumsum(dt_nodes)])


def overshoot(
    times: np.ndarray, angles: np.ndarray, vmax: np.ndarray, amax: np.ndarray
) -> np.ndarray:
    """Per control sample: how far over its limits the worst joint is (>1: over), from finite
    differences, with acceleration counted as sqrt (time scaling of k cuts it by k^2)."""
    over = np.zeros(len(times))
    if len(times) < 2:
        return over
    dts = np.diff(times)
    vel = np.diff(angles, axis=0) / dts[:, None]
    rv = np.max(np.abs(vel) / vmax, axis=1)
    over[1:] = np.maximum(over[1:], rv)
    if len(times) > 2:
        acc = np.diff(vel, axis=0) / dts[1:, None]
        ra = np.sqrt(np.max(np.abs(acc) / amax, axis=1))
        over[1:-1] = np.maximum(over[1:-1], ra)
    return over


def _solve_along(
    q0: np.ndarray,
    p0: np.ndarray,
    p1: np.ndarray,
    s: np.ndarray,
    solve: Callable[[np.ndarray, np.ndarray], np.ndarray],
    solve_many: Callable[[np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    out = np.empty((len(s), len(q0)))
    out[0] = q0
    if solve_many is not None and len(s) > 1:
        points = p0[None, :] + s[1:, None] * (p1 - p0)[None, :]
        try:
            out[1:] = solve_many(points)
        except KinematicsError as exc:
            raise type(exc)(
                f"the straight line to the target leaves the arm's reach: {exc.message}",
                hint="try path=joint, or a target that keeps the line inside the workspace",
                param="path",
            ) from None
        return out
    prev = q0
    for i in range(1, len(s)):
        p = p0 + s[i] * (p1 - p0)
        try:
            prev = solve(p, prev)
        except KinematicsError as exc:
            raise type(exc)(
                f"the straight line to the target leaves the arm's reach at "
                f"({', '.join(f'{v * 1000:.1f}' for v in p)}) mm: {exc.message}",
                hint="try path=joint, or a target that keeps the line inside the workspace",
                param="path",
            ) from None
        out[i] = prev
    return out


def check_steps(
    path: Path,
    max_step: float,
    start: np.ndarray | None = None,
    names: Sequence[str] | None = None,
) -> None:
    """Refuse a path in which any joint moves more than ``max_step`` rad in one control period.

    This is the safety net under the speed limits: a posture flip, a stale start or a planning
    bug shows up here as a refusal instead of a lunge.
    """
    angles = path.angles
    if start is not None:
        angles = np.vstack([np.asarray(start, float)[None, :], angles])
    if len(angles) < 2:
        return
    jumps = np.abs(np.diff(angles, axis=0))
    worst = float(jumps.max())
    if worst > max_step + 1e-9:
        step, joint = (int(v[0]) for v in np.nonzero(jumps == jumps.max()))
        who = repr(names[joint]) if names is not None else f"#{joint}"
        raise MotionError(
            f"planned step {step} moves joint {who} by {math.degrees(worst):.1f} deg in one "
            f"control period, above the {math.degrees(max_step):.1f} deg cap",
            hint="the plan is not smooth there (a posture flip?); try another target or "
            "path", param="path",
        )
