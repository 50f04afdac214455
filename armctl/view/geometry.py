"""What the page draws, as plain 3-D points (metres): the arm's links, each joint's range as an
arc, the tip path, the workspace limits.

Kept apart from the viser code so it can be checked without a browser: the drawn arm is the
arm's own forward kinematics, never a second model of it. A planar arm is drawn in the z = 0
plane (x right, y up when seen from above); a yaw arm in its 3-D frame (x forward, y left, z up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from armctl.arm.core import Arm

ARC_POINTS = 24
NEAR_LIMIT = math.radians(5.0)  # a joint this close to an end of its range is drawn as warning


def to_3d(points: np.ndarray) -> np.ndarray:
    """(N, 2) plane points -> (N, 3) at z = 0; (N, 3) unchanged."""
    p = np.atleast_2d(np.asarray(points, dtype=float))
    if p.shape[1] == 3:
        return p
    return np.column_stack([p, np.zeros(len(p))])


def joint_points(arm: Arm, q: np.ndarray) -> np.ndarray:
    """(K, 3) points along the arm for the full joint vector ``q``: base, joints, tip."""
    pts = arm.kinematics.fk(arm.chain_angles(q), all_joints=True)
    return to_3d(np.asarray(pts, dtype=float))


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """(N, 3) points -> (N - 1, 2, 3) segments, as viser's line segments take them."""
    p = to_3d(points)
    if len(p) < 2:
        return np.zeros((0, 2, 3))
    return np.stack([p[:-1], p[1:]], axis=1)


@dataclass(frozen=True)
class Arc:
    """One joint's range, drawn around the joint: ``points`` the arc, ``pointer`` the present
    angle as a segment from the joint's centre, ``near_limit`` if within 5 deg of an end."""

    joint: str
    points: np.ndarray  # (ARC_POINTS, 3)
    pointer: np.ndarray  # (2, 3)
    near_limit: bool


def range_arcs(arm: Arm, q: np.ndarray, radius: float | None = None) -> list[Arc]:
    """Each kinematic joint's range, at the present pose: the yaw's arc lies flat around the
    base, a planar joint's in the arm's plane, starting from the link before it."""
    cfg = arm.config
    chain = list(arm.chain_angles(q))
    names = kinematic_names(arm)
    pts = joint_points(arm, q)
    reach = float(sum(cfg.segments)) or 0.1
    r = radius if radius is not None else 0.12 * reach
    arcs: list[Arc] = []
    yaw = 0.0
    if cfg.kind == "yaw":
        yaw = float(chain[0])
    # chain joint i sits at pts[i]: a yaw arm's pts are base, shoulder, ..., a planar arm's
    # root, elbow, ...
    absolute = 0.0
    for i, name in enumerate(names):
        jc = cfg.joint(name)
        lo, hi, now = jc.min_rad, jc.max_rad, float(chain[i])
        near = (now - lo) < NEAR_LIMIT or (hi - now) < NEAR_LIMIT
        ts = np.linspace(lo, hi, ARC_POINTS)
        if jc.role == "yaw":
            centre = np.zeros(3)
            circle = np.column_stack([np.cos(ts), np.sin(ts), np.zeros_like(ts)]) * r * 1.5
            tip = np.array([math.cos(now), math.sin(now), 0.0]) * r * 1.5
            arcs.append(Arc(name, centre + circle, np.stack([centre, centre + tip]), near))
            continue
        if jc.role != "planar":
            continue  # wrist roll turns about the tool axis: its range is on its slider only
        centre = pts[i]
        base = absolute
        absolute += now

        def plane(angles: np.ndarray, centre: np.ndarray = centre, base: float = base
                  ) -> np.ndarray:
            u = np.cos(base + angles) * r
            v = np.sin(base + angles) * r
            if cfg.kind == "yaw":
                return centre + np.column_stack([u * math.cos(yaw), u * math.sin(yaw), v])
            return centre + np.column_stack([u, v, np.zeros_like(u)])

        arcs.append(Arc(name, plane(ts), np.vstack([centre, plane(np.array([now]))]), near))
    return arcs


def kinematic_names(arm: Arm) -> tuple[str, ...]:
    return arm.model.chain_names


@dataclass(frozen=True)
class Box:
    """An axis-aligned box (metres): a keep-out box, or the floor slab."""

    name: str
    centre: tuple[float, float, float]
    size: tuple[float, float, float]


@dataclass(frozen=True)
class Cylinder:
    """An upright cylinder keep-out (metres; a planar arm's disc is a thin one at z = 0)."""

    name: str
    centre: tuple[float, float, float]
    radius: float
    height: float


FLOOR_THICKNESS = 0.004
DISC_THICKNESS = 0.004


def workspace_shapes(arm: Arm) -> list[Box | Cylinder]:
    """The config's ``[workspace]`` limits as shapes to draw; none for an arm without them.

    The floor bounds the last coordinate (z for a yaw arm, y for a planar one) and is drawn as a
    thin slab; keep-outs are boxes (``lo``/``hi`` corners) or upright cylinders (``center``,
    ``radius``, and for a yaw arm ``lo``/``hi`` = (z_min,)/(z_max,)), as ``armctl.plan.workspace``
    describes them. Read by attribute, so a limit this drawing does not know is skipped, not
    drawn wrong."""
    ws = getattr(arm.config, "workspace", None)
    if ws is None:
        return []
    out: list[Box | Cylinder] = []
    yaw = arm.config.kind == "yaw"
    reach = float(sum(arm.config.segments)) + 0.05
    floor = _first(ws, "floor", "floor_z")
    if isinstance(floor, (int, float)) and math.isfinite(floor):
        f = float(floor) - FLOOR_THICKNESS / 2
        if yaw:
            out.append(Box("floor", (0.0, 0.0, f), (2 * reach, 2 * reach, FLOOR_THICKNESS)))
        else:
            out.append(Box("floor", (0.0, f, 0.0), (2 * reach, FLOOR_THICKNESS, DISC_THICKNESS)))
    for k, zone in enumerate(_first(ws, "keep_out", "keep_outs") or ()):
        name = str(_first(zone, "name") or f"keep-out {k + 1}")
        kind = _first(zone, "kind") or "box"
        try:
            if kind == "box":
                a = to_3d(np.asarray(_first(zone, "lo", "min"), float)[None, :])[0]
                b = to_3d(np.asarray(_first(zone, "hi", "max"), float)[None, :])[0]
                size = np.abs(b - a)
                if not yaw:
                    size[2] = DISC_THICKNESS
                out.append(Box(name, _xyz((a + b) / 2), _xyz(np.maximum(size, 1e-3))))
            elif kind == "cylinder":
                cx, cy = (float(v) for v in _first(zone, "center"))
                r = float(_first(zone, "radius"))
                lo, hi = _first(zone, "lo"), _first(zone, "hi")
                if yaw and lo and hi:
                    z0, z1 = float(lo[0]), float(hi[0])
                    out.append(Cylinder(name, (cx, cy, (z0 + z1) / 2), r, z1 - z0))
                else:
                    out.append(Cylinder(name, (cx, cy, 0.0), r, DISC_THICKNESS))
        except (TypeError, ValueError, IndexError):
            continue  # a shape this drawing does not understand: not drawn rather than wrong
    return out


def _xyz(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _first(obj: Any, *names: str) -> Any:
    for n in names:
        if isinstance(obj, dict) and n in obj:
            return obj[n]
        v = getattr(obj, n, None)
        if v is not None:
            return v
    return None
