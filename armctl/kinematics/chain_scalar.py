"""One posture of a serial chain in Python floats: the tip and its position Jacobian, for the
numeric solver's inner loop.

Why not numpy: for one posture of a 6-joint chain every array is 3x3 or 4x4, and numpy's
per-call overhead (about a microsecond per operation, ~25 operations for a tip and a Jacobian,
another ~10 for a 3x3 solve) cost several times the arithmetic. Here the fixed joints are fused
into the next moving joint's origin once (``ScalarChain``), each revolute joint's rotation is
``A + cos q B + sin q C`` (the same decomposition ``Chain`` uses, on 3x3 blocks), and the
products are written out. Same mathematics as ``Chain.jacobian1``; the sums are taken in another
order, so figures agree to rounding (~1e-16 relative), not bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from armctl.kinematics._common import FloatArray

Vec3 = tuple[float, float, float]
Mat3 = tuple[float, float, float, float, float, float, float, float, float]


def _m3(m: FloatArray) -> Mat3:
    v = [float(x) for x in np.asarray(m, dtype=float).reshape(9)]
    return (v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8])


def _v3(v: FloatArray) -> Vec3:
    return float(v[0]), float(v[1]), float(v[2])


class ScalarChain:
    """A chain's moving joints with the fixed transforms between them folded in.

    ``joints``: (kind, origin 4x4, unit axis) per joint, base to tip, kind one of "revolute",
    "prismatic", "fixed" (``Chain``'s own joints; taken as plain data so that this module does
    not import ``chain``, which builds one of these on first use).
    """

    def __init__(self, joints: Sequence[tuple[str, FloatArray, Sequence[float]]]) -> None:
        steps: list[tuple[bool, Mat3, Mat3, Mat3, Vec3, Vec3]] = []
        g = np.eye(4)
        for kind, origin, axis in joints:
            g = g @ np.asarray(origin, dtype=float)
            if kind == "fixed":
                continue
            rot, pos = g[:3, :3], g[:3, 3]
            a = np.asarray(axis, dtype=float)
            if kind == "revolute":
                p = np.outer(a, a)
                k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
                steps.append((True, _m3(rot @ p), _m3(rot @ (np.eye(3) - p)), _m3(rot @ k),
                              _v3(pos), _v3(rot @ a)))
            else:  # prismatic: the rotation is the origin's; the joint slides along rot @ a
                zero = (0.0,) * 9
                steps.append((False, _m3(rot), zero, zero, _v3(pos),  # type: ignore[arg-type]
                              _v3(rot @ a)))
            g = np.eye(4)
        self.steps = tuple(steps)
        self.n = len(steps)
        self.tip_offset = _v3(g[:3, 3])  # the tip in the last moving joint's child frame

    def tip_jacobian(self, q: Sequence[float]) -> tuple[Vec3, list[Vec3]]:
        """(tip (x, y, z), Jacobian columns d tip / d q_i) for one posture ``q`` (n floats): a
        revolute column is axis x (tip - joint), a prismatic one the axis, in the base frame."""
        cos, sin = math.cos, math.sin
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
        px = py = pz = 0.0
        axes: list[tuple[bool, float, float, float, float, float, float]] = []
        for (rev, ma, mb, mc, gp, ga), qi in zip(self.steps, q, strict=True):
            gx, gy, gz = gp
            px += r00 * gx + r01 * gy + r02 * gz
            py += r10 * gx + r11 * gy + r12 * gz
            pz += r20 * gx + r21 * gy + r22 * gz
            ax, ay, az = ga
            wx = r00 * ax + r01 * ay + r02 * az
            wy = r10 * ax + r11 * ay + r12 * az
            wz = r20 * ax + r21 * ay + r22 * az
            axes.append((rev, wx, wy, wz, px, py, pz))
            a0, a1, a2, a3, a4, a5, a6, a7, a8 = ma
            if rev:
                c, s = cos(qi), sin(qi)
                b0, b1, b2, b3, b4, b5, b6, b7, b8 = mb
                c0, c1, c2, c3, c4, c5, c6, c7, c8 = mc
                a0 += c * b0 + s * c0
                a1 += c * b1 + s * c1
                a2 += c * b2 + s * c2
                a3 += c * b3 + s * c3
                a4 += c * b4 + s * c4
                a5 += c * b5 + s * c5
                a6 += c * b6 + s * c6
                a7 += c * b7 + s * c7
                a8 += c * b8 + s * c8
            else:
                px += qi * wx
                py += qi * wy
                pz += qi * wz
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
                r00 * a0 + r01 * a3 + r02 * a6,
                r00 * a1 + r01 * a4 + r02 * a7,
                r00 * a2 + r01 * a5 + r02 * a8,
                r10 * a0 + r11 * a3 + r12 * a6,
                r10 * a1 + r11 * a4 + r12 * a7,
                r10 * a2 + r11 * a5 + r12 * a8,
                r20 * a0 + r21 * a3 + r22 * a6,
                r20 * a1 + r21 * a4 + r22 * a7,
                r20 * a2 + r21 * a5 + r22 * a8,
            )
        tx, ty, tz = self.tip_offset
        px += r00 * tx + r01 * ty + r02 * tz
        py += r10 * tx + r11 * ty + r12 * tz
        pz += r20 * tx + r21 * ty + r22 * tz
        cols: list[Vec3] = []
        for rev, wx, wy, wz, jx, jy, jz in axes:
            if rev:
                dx, dy, dz = px - jx, py - jy, pz - jz
                cols.append((wy * dz - wz * dy, wz * dx - wx * dz, wx * dy - wy * dx))
            else:
                cols.append((wx, wy, wz))
        return (px, py, pz), cols


__all__ = ["ScalarChain"]
