"""The tool pitch along a straight tip line, held where every joint can follow it.

The planner (``armctl.plan.planner``) interpolates the tool pitch along a straight line from
the present pose's to the goal's. From a pose on its stops that schedule can ask a joint a
fraction of a degree past one in the first millimetres, though other pitches reach the same
points; this module finds a schedule that every joint can hold, for the planner to try when the
linear one is refused. The tip line itself never changes: only the redundant pitch does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from armctl.errors import KinematicsError


def pitch_within_limits(
    kin: Any,
    start: np.ndarray,
    p0: np.ndarray,
    p1: np.ndarray,
    pitch_at: Callable[[np.ndarray], float | None],
) -> Callable[[np.ndarray], float | None] | None:
    """A tool-pitch schedule along the line p0 -> p1 that stays where every joint can hold
    it, or None (no such schedule found: the line itself leaves the reach).

    Why: from a pose on its stops (the SO-101's rest: shoulder_lift, elbow_flex and
    wrist_flex each on one) the linear schedule turns the tool at once, and at the first
    millimetres of the line that pitch needs the wrist a fraction of a degree past its stop,
    though other pitches reach the same point. At each sample the scheduled pitch is kept
    where it is feasible; elsewhere a feasible pitch next to the limit (where the last two
    samples' pitches point, a few bisections towards the schedule, then a small margin
    inside) is taken, so the schedule follows the limit and rejoins the linear one. Every
    sample's tip is still on the line, and the whole path is checked again as any other.
    """
    if pitch_at(p0) is None or getattr(kin, "tool_pitch", None) is None:
        return None

    def feasible(p: np.ndarray, prev: np.ndarray, pt: float) -> np.ndarray | None:
        try:
            return np.asarray(kin.ik(p, prev, pitch=pt, elbow="nearest"),
                              dtype=float)
        except KinematicsError:
            return None

    # a sample every mm (the line's own are every 0.25 mm: the margin covers between)
    samples = min(max(32, math.ceil(float(np.linalg.norm(p1 - p0)) / 0.001)), 400)
    margin, step, bisections = math.radians(0.15), math.radians(0.5), 4
    s_grid = np.linspace(0.0, 1.0, samples + 1)
    pts = p0[None, :] + s_grid[:, None] * (p1 - p0)[None, :]
    prev_q = np.asarray(start, dtype=float)
    out = [float(kin.tool_pitch(prev_q))]  # type: ignore[attr-defined]
    for k in range(1, samples + 1):
        want = float(pitch_at(pts[k]))  # type: ignore[arg-type]
        q = feasible(pts[k], prev_q, want)
        if q is None:
            last = out[-1]
            away = -1.0 if want > last else 1.0
            # where the limit was heading (the last two pitches), a little inside it
            guess = 2.0 * last - out[-2] if len(out) > 1 else last
            good = None
            for cand in (guess + away * margin, last + away * margin,
                         *(last + away * j * step for j in range(1, 61))):
                q = feasible(pts[k], prev_q, cand)
                if q is not None:
                    good = cand
                    break
            if good is None or q is None:
                return None
            bad = want
            for _ in range(bisections):  # towards the schedule, still holding
                mid = 0.5 * (good + bad)
                qm = feasible(pts[k], prev_q, mid)
                if qm is None:
                    bad = mid
                else:
                    good, q = mid, qm
            # a little inside the limit, so the schedule between samples holds too
            qi = feasible(pts[k], prev_q, good + away * margin)
            if qi is not None:
                good, q = good + away * margin, qi
            want = good
        out.append(want)
        prev_q = q
    sched = smooth_deviation(np.array(out),
                              np.array([float(pitch_at(pt)) for pt in pts]),  # type: ignore[arg-type]
                              radius=5)
    span = float(np.linalg.norm(p1 - p0))

    def at(p: np.ndarray) -> float:
        s = 1.0 if span < 1e-12 else min(1.0, float(np.linalg.norm(p - p0)) / span)
        return float(np.interp(s, s_grid, sched))

    return at



def smooth_deviation(held: np.ndarray, linear: np.ndarray, radius: int) -> np.ndarray:
    """``held`` (a pitch per sample that every joint can hold) as ``linear`` plus a smooth
    deviation at least as deep: the samples' pitches are found by a few bisections each, and
    their jitter would make joint accelerations (and so the move's duration) explode.

    Each side of the deviation is widened (a running min/max) and then averaged, with windows
    that shrink towards the ends so the first and last samples keep their own values (the
    present pose and the goal). Every averaged value comes from a widened window that contains
    the sample itself, so the result is never shallower than ``held`` there (and deeper is
    still held: the feasible pitches at a point are an interval many degrees wide).
    """
    dev = held - linear
    n = len(dev)
    out = np.zeros(n)
    for part, widen in ((np.minimum(dev, 0.0), np.min), (np.maximum(dev, 0.0), np.max)):
        wide = np.array([widen(part[max(0, j - r):j + r + 1])
                         for j in range(n) for r in (min(2 * radius, j, n - 1 - j),)])
        out += np.array([np.mean(wide[k - r:k + r + 1])
                         for k in range(n) for r in (min(radius, k // 2, (n - 1 - k) // 2),)])
    return linear + out


__all__ = ["pitch_within_limits", "smooth_deviation"]
