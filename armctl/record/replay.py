"""Replaying a recording within the arm's limits: checked whole, re-timed only where it is
faster than the joints may go, then sampled at the control rate and checked like any move."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from armctl import bounds
from armctl.errors import JointLimitError, MotionError, WorkspaceError
from armctl.plan import motion as motion
from armctl.plan.workspace import Points, check, violations
from armctl.record.take import Recording, number

if TYPE_CHECKING:
    from armctl.arm.core import Arm, Plan


@dataclass(frozen=True)
class ReplayPlan:
    approach: Plan
    replay: Plan
    recorded_seconds: float  # the recording's own duration, divided by the speed factor
    slowed: bool  # some part had to be slowed down to stay within the limits


def onto_range_within_half_a_tick(arm: Arm, angles: np.ndarray) -> np.ndarray:
    """``angles`` (samples, joints) with each value that lies outside the usable range by at
    most half a tick moved onto the range's edge; every other value as it is.

    A goal inside the range is sent as the nearest tick (``Joints.to_ticks`` rounds), and
    that tick can read back up to half a tick past the edge: ``home`` puts an SO-101's
    elbow_flex at ``max`` = 95.8 deg as tick 3138, which reads 95.8008 deg. A recording that
    starts at the rest pose would otherwise be refused for a pose armctl itself commanded. The
    edge is sent as the tick the sample was read as (or, at a rounding tie, the one inside
    it), so no goal goes past the recorded pose: this is no clamp (a sample further out is
    still refused, naming it)."""
    jm = arm.joints
    half = jm.tick_step() / 2
    a = np.asarray(angles, dtype=float)
    below = (a < jm.lower) & (a >= jm.lower - half)
    above = (a > jm.upper) & (a <= jm.upper + half)
    out: np.ndarray = np.where(below, jm.lower, np.where(above, jm.upper, a))
    return out


def _check_samples(arm: Arm, rec: Recording, angles: np.ndarray) -> None:
    jm = arm.joints
    bad = (angles < jm.lower - 1e-9) | (angles > jm.upper + 1e-9)
    if bad.any():
        row, col = (int(v[0]) for v in np.nonzero(bad))
        j = jm.joints[col]
        raise JointLimitError(
            f"sample {row + 1} (t = {number(rec.times[row], 3)} s): joint {j.name!r} at "
            f"{number(math.degrees(angles[row, col]))} deg is outside its range "
            f"{math.degrees(j.min_rad):.1f}..{math.degrees(j.max_rad):.1f} deg; nothing was sent",
            joint=j.name,
            hint="record within this arm's ranges, or replay on the arm it was recorded with",
        )


def _check_workspace(arm: Arm, rec: Recording, angles: np.ndarray) -> None:
    """Every recorded pose inside the arm's workspace (floor, keep-outs), else refused naming
    the first sample outside, as a range refusal names its sample (the re-timed path is checked
    again by the planner; this says where in the recording)."""
    model = arm.model
    ws = model.workspace
    if ws is None or ws.empty:
        return

    pts = model.workspace_points(model.chain_angles_batch(angles))
    bad = violations(ws, pts.xyz).any(axis=1)
    if not bad.any():
        return
    row = int(np.nonzero(bad)[0][0])
    try:
        check(ws, Points(pts.xyz[row:row + 1], pts.labels), None, from_start=False)
    except WorkspaceError as exc:
        raise WorkspaceError(
            f"sample {row + 1} (t = {number(rec.times[row], 3)} s): {exc.message}; nothing was "
            "sent",
            point=exc.point, limit=exc.limit, time=float(rec.times[row]),
            position=exc.position,
            hint="record within this arm's workspace, or replay on the arm it was recorded "
                 "with",
        ) from None
    raise AssertionError("a violation that check() does not find")  # pragma: no cover


def _check_samples_bound(total: float, dt: float) -> None:
    if not total / dt <= motion.MAX_SAMPLES:  # bounded before it is allocated
        raise MotionError(
            f"the replay would last {total:.4g} s: more than the {motion.MAX_SAMPLES} "
            f"control samples at {1 / dt:g} Hz a plan may have; nothing was sent",
            hint="replay part of the recording (cut it into shorter files)")


def pchip_slopes(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Slopes at the knots of a monotone piecewise-cubic (PCHIP, Fritsch and Carlson 1980;
    Fritsch and Butland's weighted harmonic mean, as ``scipy.interpolate.PchipInterpolator``):
    zero where the data turns, so the curve never goes beyond two neighbouring samples (a joint
    stays within the range its samples were checked in), and C1, so a step between two still
    poses becomes an S-curve instead of a jump of velocity that only a long stretch could make
    gentle. The end slopes are the end segments' own (as a straight line would start)."""
    h = np.diff(t)[:, None]
    delta = np.diff(q, axis=0) / h
    d = np.empty_like(q)
    d[0], d[-1] = delta[0], delta[-1]
    if len(t) > 2:
        dl, dr = delta[:-1], delta[1:]
        w1 = 2.0 * h[1:] + h[:-1]
        w2 = h[1:] + 2.0 * h[:-1]
        same = dl * dr > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            inner = (w1 + w2) / (w1 / dl + w2 / dr)
        d[1:-1] = np.where(same, inner, 0.0)
    return d


def hermite(t: np.ndarray, q: np.ndarray, d: np.ndarray, ts: np.ndarray) -> np.ndarray:
    """The cubic Hermite curve through knots ``(t, q)`` with slopes ``d``, at times ``ts``."""
    k = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, len(t) - 2)
    h = (t[k + 1] - t[k])[:, None]
    s = ((ts - t[k])[:, None] / h).clip(0.0, 1.0)
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * q[k] + (s3 - 2 * s2 + s) * h * d[k]
            + (3 * s2 - 2 * s3) * q[k + 1] + (s3 - s2) * h * d[k + 1])


def retime(times: np.ndarray, angles: np.ndarray, vmax: np.ndarray, amax: np.ndarray,
           dt: float) -> tuple[np.ndarray, np.ndarray, bool, np.ndarray]:
    """Sample times stretched, where needed only, so the path keeps within speed and
    acceleration, then resampled every ``dt``. Returns (times, angles, slowed, knots): knots are
    the recorded samples' own times on the new time line (to say which sample a step is at).

    1. A recording with samples closer than a fifth of the control period is first sampled
       every ``dt`` on its own time line (more samples cannot be played; 50,651 samples 10 us
       apart, each jiggle stretched to the speed limit, made a half-second take last 40 min).
    2. Each segment between two samples is stretched until its speed is within the limits.
    3. The path is the monotone cubic through the samples (``pchip_slopes``), sampled every
       ``dt`` and checked as the planner checks it (``motion.overshoot``); only the segments
       where a sample is still over a limit are stretched further. The uniform stretch of the
       whole take is tried too, and the shorter of the two is played: a take recorded faster
       than the limits throughout is best slowed evenly, a 60 deg step in a still 2 s take
       costs the step about 1.5 s (it made the whole take last 40 s, 23 s at ``--speed 10``).
    """
    times = np.asarray(times, float) - float(times[0])
    angles = np.asarray(angles, float)
    base, knots_q = times, angles
    if len(times) > 2 and float(np.min(np.diff(times))) < 0.2 * dt:
        _check_samples_bound(float(times[-1]), dt)
        n = max(1, math.ceil(float(times[-1]) / dt - 1e-9))
        base = np.linspace(0.0, float(times[-1]), n + 1)
        knots_q = np.array([np.interp(base, times, angles[:, j])
                            for j in range(angles.shape[1])]).T
    h = np.diff(base).astype(float)
    if not len(h):  # one sample: nothing to time
        return (np.zeros(1), knots_q[:1].copy(), False, np.zeros(len(times)))
    # 2. speed, segment by segment
    vel = np.diff(knots_q, axis=0) / h[:, None]
    h_speed = h * np.maximum(np.max(np.abs(vel) / vmax, axis=1) * 1.001, 1.0)
    slowed = bool(np.any(h_speed > h))

    def sampled(t_knots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        total = float(t_knots[-1])
        _check_samples_bound(total, dt)
        n = max(1, math.ceil(total / dt - 1e-9))
        ts = np.linspace(0.0, total, n + 1)
        out = hermite(t_knots, knots_q, pchip_slopes(t_knots, knots_q), ts)
        out[0], out[-1] = knots_q[0], knots_q[-1]
        return ts, out, motion.overshoot(ts, out, vmax, amax)

    def knot_times(hh: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(hh)])

    # 3. local: only the segments where the sampled curve is over a limit (and their
    #    neighbours: the slope at a knot, so the samples beside it, depends on both segments),
    #    by the square root of the excess (gentle: a stretched segment changes its neighbours)
    local: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    hh = h_speed.copy()
    for _ in range(80):
        t_new = knot_times(hh)
        ts, out, over = sampled(t_new)
        bad = over > 1.0 + 1e-6
        if not bad.any():
            local = (ts, out, t_new)
            break
        seg = np.clip(np.searchsorted(t_new, ts[bad], side="right") - 1, 0, len(hh) - 1)
        grow = np.ones(len(hh))
        factor = np.minimum(np.sqrt(over[bad]) * 1.02, 2.0)
        for shift in (-1, 0, 1):
            np.maximum.at(grow, np.clip(seg + shift, 0, len(hh) - 1), factor)
        hh = hh * grow
    # the uniform stretch of the whole take, which is the better one where all of it is too
    # fast (a take recorded at twice the limits): the shorter of the two is played
    uniform: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    k = float(np.max(h_speed / h))  # at least as slow as the fastest segment needs
    for _ in range(20):
        if local is not None and float(h.sum()) * k >= float(local[0][-1]):
            break  # cannot beat the local one (the take stretched by k is longer)
        t_new = knot_times(h * k)
        ts, out, over = sampled(t_new)
        worst = float(over.max())
        if worst <= 1.0 + 1e-6:
            uniform = (ts, out, t_new)
            break
        k *= worst * 1.02
    best = min((c for c in (local, uniform) if c is not None),
               key=lambda c: float(c[0][-1]), default=None)
    if best is None:
        raise MotionError("could not time the recording within the joints' limits",
                          hint="the recording is too jerky to replay; try speed=0.5",
                          param="speed")
    ts, out, t_new = best
    slowed = slowed or float(t_new[-1]) > float(base[-1]) * (1 + 1e-9)
    return ts, out, slowed, np.interp(times, base, t_new)


def plan_replay(arm: Arm, rec: Recording, speed: float = 1.0,
                start: np.ndarray | None = None) -> ReplayPlan:
    """The approach from the present pose to the first sample, and the re-timed recording, both
    checked (ranges, workspace, step cap) before anything is sent."""
    problem = bounds.REPLAY_SPEED.problem(speed)  # as the CLI's --speed checks it first
    if problem:
        raise MotionError(f"the replay's pace factor (speed) {problem}",
                          hint="1 plays at the recorded pace, 0.5 at half")
    rec.check_replayable(arm.names)
    angles = onto_range_within_half_a_tick(arm, rec.for_joints(arm.names))
    _check_samples(arm, rec, angles)
    _check_workspace(arm, rec, angles)
    # the per-step cap is a limit like the speed: a recording is slowed to keep within it too
    # (a config whose cap is below max_speed / control_hz would otherwise refuse every replay)
    cap = float(arm.config.motion.max_step)
    vmax = np.minimum(arm.vmax, 0.999 * cap / arm.dt)
    times, path, slowed, knots = retime(rec.times / speed, angles, vmax, arm.amax, arm.dt)
    _check_step_cap(arm, rec, times, path, knots, cap)
    q0 = arm.read_vector() if start is None else np.asarray(start, float)
    approach = arm.plan_move_joints(dict(zip(arm.names, angles[0].tolist(), strict=True)),
                                    start=q0)
    # the tips of every sample in one batch (FK sample by sample took 25 s for an hour's take)
    model = arm.model
    tips = np.asarray(model.kinematics.fk_batch(model.chain_angles_batch(path)), dtype=float)
    mp = motion.Path(times=times, angles=path, tips=tips)
    replay = arm.planner.finish_plan(mp, "replay", None,
                                     ["slowed where the recording was faster than the "
                                      "limits"] if slowed else [])
    return ReplayPlan(approach, replay, float(rec.times[-1] / speed), slowed)


def _check_step_cap(arm: Arm, rec: Recording, times: np.ndarray, path: np.ndarray,
                    knots: np.ndarray, cap: float) -> None:
    """No step of the re-timed path above the per-step cap, else refused naming the recorded
    sample at the first such step (the planner's own check, run again in ``finish_plan``, names
    the worst step of the re-timed path, not a place in the recording)."""
    jumps = np.abs(np.diff(path, axis=0))
    over = np.nonzero((jumps > cap + 1e-9).any(axis=1))[0]
    if not len(over):
        return
    k = int(over[0])
    j = int(np.argmax(jumps[k]))
    # step k ends at times[k + 1], moving toward the first recorded sample at or after that
    # time on the re-timed line (the stretch is not uniform: the knots, not a scale)
    i = min(int(np.searchsorted(knots, float(times[k + 1]) - 1e-9)), len(rec.times) - 1)
    raise MotionError(
        f"sample {i + 1} (t = {number(rec.times[i], 3)} s) of the recording: step {k + 1} of "
        "the replay "
        f"would move joint {arm.names[j]!r} by {math.degrees(jumps[k, j]):.1f} deg in one "
        f"control period, above the {math.degrees(cap):.1f} deg cap; nothing was sent",
        hint="the recording jumps there (a lost reading?); cut or smooth it, then replay",
    )


__all__ = ["ReplayPlan", "hermite", "pchip_slopes", "plan_replay", "retime"]
