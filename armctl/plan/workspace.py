"""The space an arm may use: a floor and keep-out boxes and cylinders, checked for every sample of
a path, for the tip *and* for the joints and links between, before the first byte is written.

A joint range keeps each servo inside its travel but says nothing about the table the base stands
on or the base column itself: an SO-101 with every joint in range can still drive its gripper
into the table or its elbow into its own base. ``Workspace`` is that second fence, described in the
arm's config (``[workspace]``) and checked by the planner on every path (``move-to-xy``,
``move-joints``, ``jog``, ``home``, the interactive jog: all of them are planned there).

What is checked: every frame of the kinematic chain that moves (the elbow, the wrist, the tip)
and points along each link at most ``link_step`` apart, so a forearm cannot pass through a
keep-out between two joints that stay outside it. Frames that never move (the base, the shoulder
on the yaw axis) are not checked per path; the config loader refuses a workspace that puts them
in violation (every move would be refused).

Pure numpy, SI (metres), vectorised over (samples, points). A violation is a point strictly
inside a keep-out or strictly below the floor: touching is allowed. A point that already starts
in violation (an arm resting a millimetre into the table by model error) may move out, or stay,
but never deeper: the same rule as a joint resting a hair outside its range.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from armctl.errors import WorkspaceError
from armctl.numfmt import apart, fmt

FloatArray = NDArray[np.float64]

# Deeper than this (m) counts as a violation: rounding in the FK is ~1e-16 m, a real collision mm.
TOL = 1e-9
DEFAULT_LINK_STEP = 0.010  # m between checked points along a link


@dataclass(frozen=True)
class KeepOut:
    """A region no checked point may enter: an axis-aligned box, or an upright cylinder (for a
    planar arm: a disc). Metres, in the arm's base frame."""

    name: str
    kind: str  # "box" | "cylinder"
    lo: tuple[float, ...] = ()  # box: min corner; cylinder (3-D): (z_min,)
    hi: tuple[float, ...] = ()  # box: max corner; cylinder (3-D): (z_max,)
    center: tuple[float, float] = (0.0, 0.0)  # cylinder: axis (x, y)
    radius: float = 0.0  # cylinder

    def depth(self, pts: FloatArray) -> FloatArray:
        """How far inside each point is (m, > 0 inside; <= 0 outside), for points (..., d)."""
        if self.kind == "box":
            lo = np.asarray(self.lo)
            hi = np.asarray(self.hi)
            out: FloatArray = np.minimum(pts - lo, hi - pts).min(axis=-1)
            return out
        radial = self.radius - np.hypot(pts[..., 0] - self.center[0], pts[..., 1] - self.center[1])
        if pts.shape[-1] == 2:
            return radial
        axial = np.minimum(pts[..., 2] - self.lo[0], self.hi[0] - pts[..., 2])
        res: FloatArray = np.minimum(radial, axial)
        return res

    def describe(self) -> str:
        def mm(v: float) -> str:
            return f"{v * 1000:g}"

        if self.kind == "box":
            corners = " .. ".join(
                "(" + ", ".join(mm(v) for v in c) + ")" for c in (self.lo, self.hi)
            )
            return f"keep-out {self.name!r} (box {corners} mm)"
        where = f"radius {mm(self.radius)} mm about ({mm(self.center[0])}, {mm(self.center[1])})"
        if self.lo:
            where += f", z {mm(self.lo[0])}..{mm(self.hi[0])} mm"
        return f"keep-out {self.name!r} (cylinder, {where})"


@dataclass(frozen=True)
class Workspace:
    """Floor and keep-outs of one arm. ``dims``: 3 for a yaw arm (x, y, z), 2 for a planar arm
    (x, y); the floor bounds the last coordinate (z, or y for a planar arm)."""

    dims: int
    floor: float | None = None
    keep_out: tuple[KeepOut, ...] = ()
    link_step: float = DEFAULT_LINK_STEP

    @property
    def axis(self) -> str:
        return "z" if self.dims == 3 else "y"

    @property
    def empty(self) -> bool:
        return self.floor is None and not self.keep_out

    def depths(self, pts: FloatArray) -> FloatArray:
        """(..., limits): how deep each point is past each limit (floor first, then keep-outs)."""
        cols = []
        if self.floor is not None:
            cols.append(self.floor - pts[..., -1])
        cols.extend(k.depth(pts) for k in self.keep_out)
        if not cols:
            return np.zeros((*pts.shape[:-1], 0))
        return np.stack(cols, axis=-1)

    def limit_text(self, index: int, depth: float, point: FloatArray) -> str:
        """Describe crossing limit ``index`` by ``depth`` metres."""
        d_mm = depth * 1000.0
        shown = fmt(d_mm, apart(d_mm, [0.0]))
        if self.floor is not None:
            if index == 0:
                f_mm = self.floor * 1000.0
                return f"{shown} mm below the floor ({self.axis} = {f_mm:g} mm)"
            index -= 1
        return f"{shown} mm inside {self.keep_out[index].describe()}"

    def limit_name(self, index: int) -> str:
        if self.floor is not None:
            if index == 0:
                return "floor"
            index -= 1
        return self.keep_out[index].name


@dataclass(frozen=True)
class Points:
    """The checked points of an arm for many postures: (samples, points, d) and their names."""

    xyz: FloatArray
    labels: tuple[str, ...]


def chain_points(
    frames: FloatArray,
    labels: Sequence[str],
    first: int,
    link_step: float = DEFAULT_LINK_STEP,
) -> Points:
    """The points to check, from the chain's frames (samples, F, d) (``fk_frames_batch``).

    ``labels[i]`` names frame i (the joint at it; the last frame is the tip); frames ``first``..
    move and are checked, and so are points along every link from frame ``first - 1`` on, at most
    ``link_step`` apart.
    """
    fr = np.asarray(frames, dtype=float)
    if fr.ndim != 3:
        raise ValueError(f"frames must be (samples, frames, dims), got {fr.shape}")
    last = fr.shape[1] - 1
    pieces = [fr[:, first:, :]]
    names = ["the tip" if i == last else f"joint {labels[i]!r}" for i in range(first, last + 1)]
    for i, s, length in link_fractions(fr[0], first, link_step):
        a = fr[:, i, None, :]
        b = fr[:, i + 1, None, :]
        pieces.append(a + (b - a) * s[None, :, None])
        names.extend(
            f"the link {labels[i]} -> {labels[i + 1]}, {v * length * 1000:.0f} mm from "
            f"{labels[i]}" for v in s
        )
    return Points(np.concatenate(pieces, axis=1), tuple(names))


def link_fractions(
    frames: FloatArray, first: int, link_step: float = DEFAULT_LINK_STEP
) -> list[tuple[int, FloatArray, float]]:
    """Where ``chain_points`` puts the points along the links, from one posture's frames (F, d):
    (link i, from frame i to i + 1; the interior fractions along it; its length in m), in
    ``chain_points``' order. Links are rigid, so one posture's lengths hold for all (and the
    count of points does not depend on the posture's rounding)."""
    fr = np.asarray(frames, dtype=float)
    out = []
    for i in range(max(first - 1, 0), fr.shape[0] - 1):
        length = float(np.linalg.norm(fr[i + 1] - fr[i]))
        # a link of a whole number of steps (the SO-101's 100 mm at 10 mm) must not get one
        # point more in one posture than in another as its length rounds a hair up or down
        count = max(1, math.ceil(length / link_step - 1e-9))
        if count < 2:
            continue
        out.append((i, np.arange(1, count) / count, length))  # interior fractions
    return out


def point_weights(frames: FloatArray, first: int,
                  link_step: float = DEFAULT_LINK_STEP) -> FloatArray:
    """(P, F): ``chain_points``' points as weighted sums of the frames (a point on a link is
    ``(1 - s) a + s b``), so one posture's points are one matrix product (``armctl.plan.guard``:
    a stream checks every control step). ``frames``: one posture's (F, d), for the lengths."""
    fr = np.asarray(frames, dtype=float)
    n = fr.shape[0]
    rows = [np.eye(n)[first:]]
    for i, s, _ in link_fractions(fr, first, link_step):
        w = np.zeros((len(s), n))
        w[:, i] = 1.0 - s
        w[:, i + 1] = s
        rows.append(w)
    return np.vstack(rows)


def violations(ws: Workspace, pts: FloatArray) -> NDArray[np.bool_]:
    """(samples, points): True where a point is strictly past some limit."""
    d = ws.depths(np.asarray(pts, dtype=float))
    if d.shape[-1] == 0:
        return np.zeros(d.shape[:-1], dtype=bool)
    return np.asarray((d > TOL).any(axis=-1), dtype=bool)


def check(
    ws: Workspace,
    points: Points,
    times: FloatArray | None = None,
    *,
    from_start: bool = True,
) -> None:
    """Raise ``WorkspaceError`` for the first sample (in time) at which a point is past a limit.

    ``from_start``: row 0 is where the arm is now; a point already past a limit there may go no
    deeper (rows 1.. are checked against that depth), so an arm resting a hair into the table
    can be moved out of it. Otherwise every row must be clear.
    """
    if ws.empty:
        return
    xyz = points.xyz
    d = ws.depths(xyz)  # (N, P, L)
    if from_start and d.shape[0] > 0:
        allowed = np.maximum(d[0], 0.0)[None, :, :]
        excess = d[1:] - allowed
        offset = 1
    else:
        excess = d
        offset = 0
    bad = excess > TOL
    if not bad.any():
        return
    rows = np.nonzero(bad.any(axis=(1, 2)))[0]
    row = int(rows[0])
    # the worst point at the first bad sample is the one to name
    k = row + offset
    depth_here = np.where(bad[row], d[k], -np.inf)
    flat = np.unravel_index(int(np.argmax(depth_here)), depth_here.shape)
    p, lim = int(flat[0]), int(flat[1])
    pos = xyz[k, p]
    label = points.labels[p]
    where = ", ".join(_mm(v) for v in pos)
    n = xyz.shape[0]
    when = ""
    t: float | None = None
    if times is not None and n > 1:
        t = float(times[k])
        when = f" at t = {t:.2f} s (step {k} of {n - 1})"
    what = ws.limit_text(lim, float(d[k, p, lim]), pos)
    raise WorkspaceError(
        f"{label} would go to ({where}) mm{when}, {what}",
        point=label,
        limit=ws.limit_name(lim),
        time=t,
        position=pos.tolist(),
    )


def _mm(v: float) -> str:
    """Millimetres to 0.1, without a "-0.0" for a coordinate a rounding error below zero."""
    text = f"{v * 1000:.1f}"
    return "0.0" if text == "-0.0" else text


def first_problem(ws: Workspace, points: Points) -> str | None:
    """For one posture (or a few): the refusal a move there would get, or None (for ``ik``)."""
    try:
        check(ws, points, None, from_start=False)
    except WorkspaceError as exc:
        return exc.message
    return None


__all__ = [
    "DEFAULT_LINK_STEP",
    "KeepOut",
    "Points",
    "Workspace",
    "chain_points",
    "check",
    "first_problem",
    "link_fractions",
    "point_weights",
    "violations",
]
