"""A serial kinematic chain of revolute, prismatic and fixed joints, as a URDF describes one.

Why a chain of its own: armctl's planar and yaw models put every joint axis through one plane
and every link on a line, which the real arms do not (the SO-101's shoulder_lift axis is 30 mm
in front of the pan axis, its jaw tip 7.9 mm off the roll axis: issue 21). A ``Chain`` keeps
every joint's origin (xyz + rpy) and axis exactly, so the forward kinematics *are* the
description's: the same convention as URDF (a joint's frame is its parent link's frame moved by
``origin``; the joint then turns about, or slides along, ``axis`` in that frame; the child link's
frame is the result).

Pure numpy, SI (metres, radians), vectorised over postures: every joint's motion for a batch
is formed at once (a revolute joint's transform is ``A + cos q B + sin q C`` with A, B, C
worked out once per joint), then the transforms are multiplied down the chain, one matmul per
joint for the whole batch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from armctl.errors import KinematicsError
from armctl.kinematics._common import FloatArray
from armctl.kinematics.chain_scalar import ScalarChain

JointKind = Literal["revolute", "prismatic", "fixed"]
KINDS: tuple[JointKind, ...] = ("revolute", "prismatic", "fixed")


def rpy_matrix(roll: float, pitch: float, yaw: float) -> FloatArray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) @ Ry(pitch) @ Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def origin_matrix(xyz: Sequence[float], rpy: Sequence[float]) -> FloatArray:
    """The 4x4 transform of a URDF ``<origin xyz rpy>``."""
    t = np.eye(4)
    t[:3, :3] = rpy_matrix(float(rpy[0]), float(rpy[1]), float(rpy[2]))
    t[:3, 3] = [float(v) for v in xyz]
    return t


@dataclass(frozen=True)
class ChainJoint:
    """One joint of a chain: its parent and child links, origin, axis and (for a moving joint)
    limits in radians or metres (``-inf, inf`` for none, as a URDF ``continuous`` joint)."""

    name: str
    kind: JointKind
    parent: str
    child: str
    origin: FloatArray = field(default_factory=lambda: np.eye(4))
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    lower: float = -math.inf
    upper: float = math.inf

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise KinematicsError(f"joint {self.name!r}: unsupported type {self.kind!r}")
        o = np.asarray(self.origin, dtype=float)
        if o.shape != (4, 4) or not np.isfinite(o).all():
            raise KinematicsError(f"joint {self.name!r}: origin must be a finite 4x4 transform")
        if self.kind != "fixed":
            a = np.asarray(self.axis, dtype=float)
            norm = float(np.linalg.norm(a))
            if a.shape != (3,) or not math.isfinite(norm) or norm < 1e-12:
                raise KinematicsError(f"joint {self.name!r}: axis must be a non-zero 3-vector")
            object.__setattr__(self, "axis", tuple(float(v) for v in a / norm))
            if not self.lower <= self.upper:
                raise KinematicsError(f"joint {self.name!r}: lower limit above upper")
        object.__setattr__(self, "origin", o)


class Chain:
    """Joints from a base link to a tip link, in order (each joint's parent is the previous
    joint's child). ``n`` moving joints, ``limits`` (n, 2), ``names`` their names."""

    def __init__(self, joints: Sequence[ChainJoint], base: str) -> None:
        self.joints: tuple[ChainJoint, ...] = tuple(joints)
        self.base = base
        link = base
        for j in self.joints:
            if j.parent != link:
                raise KinematicsError(
                    f"joint {j.name!r} hangs from {j.parent!r}, not from {link!r}: not a chain")
            link = j.child
        self.tip = link
        self.links: tuple[str, ...] = (base, *(j.child for j in self.joints))
        self.moving: tuple[int, ...] = tuple(
            i for i, j in enumerate(self.joints) if j.kind != "fixed")
        self.names: tuple[str, ...] = tuple(self.joints[i].name for i in self.moving)
        self.n = len(self.moving)
        self.limits: FloatArray = np.array(
            [(self.joints[i].lower, self.joints[i].upper) for i in self.moving]
        ).reshape(self.n, 2)
        # per joint: T(q) = A + cos(q) B + sin(q) C (revolute) or A + q C (prismatic)
        nj = len(self.joints)
        a = np.zeros((nj, 4, 4))
        b = np.zeros((nj, 4, 4))
        c = np.zeros((nj, 4, 4))
        self._revolute = np.zeros(nj, dtype=bool)
        self._prismatic = np.zeros(nj, dtype=bool)
        for i, j in enumerate(self.joints):
            o = j.origin
            if j.kind == "fixed":
                a[i] = o
                continue
            w = np.array(j.axis)
            if j.kind == "revolute":
                self._revolute[i] = True
                p = np.outer(w, w)
                k = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
                ma = np.zeros((4, 4))
                ma[:3, :3] = p
                ma[3, 3] = 1.0
                mb = np.zeros((4, 4))
                mb[:3, :3] = np.eye(3) - p
                mc = np.zeros((4, 4))
                mc[:3, :3] = k
                a[i], b[i], c[i] = o @ ma, o @ mb, o @ mc
            else:
                self._prismatic[i] = True
                mc = np.zeros((4, 4))
                mc[:3, 3] = w
                a[i], c[i] = o, o @ mc
        self._a, self._b, self._c = a, b, c
        self._qi = np.full(nj, -1)
        for k_, i in enumerate(self.moving):
            self._qi[i] = k_
        self._child_idx = np.array([i + 1 for i in self.moving], dtype=int)
        self._moving_idx = np.array(self.moving, dtype=int)
        self._rev_f = self._revolute.astype(float)
        self._axes = np.array([self.joints[i].axis for i in self.moving]).reshape(self.n, 3)
        self._moving_rev = np.array([self.joints[i].kind == "revolute" for i in self.moving],
                                    dtype=bool)
        self._all_rev = bool(self._moving_rev.all())
        self._scalar: ScalarChain | None = None

    def __repr__(self) -> str:
        return f"Chain({self.base!r} -> {self.tip!r}, joints={list(self.names)})"

    def _angles(self, q: Any) -> FloatArray:
        arr = np.asarray(q, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.n:
            raise KinematicsError(f"angles must have shape (N, {self.n}), got {arr.shape}")
        return arr

    def joint_transforms(self, q: Any) -> FloatArray:
        """(N, joints, 4, 4): each joint's own transform (origin then motion) for postures q."""
        qq = self._angles(q)
        nb = qq.shape[0]
        full = np.zeros((nb, len(self.joints)))
        mv = list(self.moving)
        if mv:
            full[:, mv] = qq
        rev = self._revolute
        cos = np.where(rev, np.cos(full), 0.0)
        sin = np.where(rev, np.sin(full), full)  # prismatic: the displacement itself
        out: FloatArray = (self._a[None] + cos[:, :, None, None] * self._b[None]
                           + sin[:, :, None, None] * self._c[None])
        return out

    def link_transforms(self, q: Any) -> FloatArray:
        """(N, links, 4, 4): every link's frame in the base frame (link 0 is the base)."""
        t = self.joint_transforms(q)
        nb, nj = t.shape[0], t.shape[1]
        out = np.empty((nb, nj + 1, 4, 4))
        out[:, 0] = np.eye(4)
        acc = np.broadcast_to(np.eye(4), (nb, 4, 4))
        for i in range(nj):
            acc = acc @ t[:, i]
            out[:, i + 1] = acc
        return out

    def link_positions(self, q: Any) -> FloatArray:
        """(N, links, 3): every link frame's origin (the base's first, the tip's last)."""
        return self.link_transforms(q)[:, :, :3, 3]

    def tip_transform(self, q: Any) -> FloatArray:
        """(N, 4, 4): the tip link's frame.

        Joint by joint (each joint's (N, 4, 4) transform formed just before it is multiplied
        in), not ``joint_transforms`` all at once: for a large batch the (N, joints, 4, 4)
        array and its temporaries were hundreds of megabytes, and the time went on memory."""
        qq = self._angles(q)
        nb = qq.shape[0]
        acc: FloatArray | None = None
        for i in range(len(self.joints)):
            k = int(self._qi[i])
            if k < 0:
                t = np.broadcast_to(self._a[i], (nb, 4, 4))
            else:
                qi = qq[:, k, None, None]
                if self._revolute[i]:
                    t = self._a[i] + np.cos(qi) * self._b[i] + np.sin(qi) * self._c[i]
                else:  # prismatic: the displacement itself
                    t = self._a[i] + qi * self._c[i]
            acc = np.array(t) if acc is None else acc @ t
        if acc is None:
            return np.broadcast_to(np.eye(4), (nb, 4, 4)).copy()
        return acc

    def tip_positions(self, q: Any) -> FloatArray:
        """(N, 3): the tip's position for postures (N, n).

        A batch goes through the fused chain (``scalar()``: the fixed joints folded into the
        next moving one) one column of numbers at a time: each 3x3 entry and each coordinate an
        (N,) array, the products written out and every product with an exact zero of the
        description left out (a URDF's axes and origins are mostly axis-aligned). Against
        ``tip_transform``'s (N, 4, 4) matmuls that is a fraction of the arithmetic and of the
        memory traffic; the sums are taken in another order, so tips agree to rounding."""
        qq = self._angles(q)
        if qq.shape[0] < FUSED_MIN:
            return self.tip_transform(qq)[:, :3, 3]
        return _fused_tips(self.scalar(), qq)

    def jacobian(self, q: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
        """For postures (N, n): (tip positions (N, 3), position Jacobians (N, 3, n), link
        frames (N, links, 4, 4)). A revolute column is axis x (tip - joint), a prismatic one
        the axis, both in the base frame."""
        frames = self.link_transforms(q)
        tip = frames[:, -1, :3, 3]
        nb = frames.shape[0]
        jac = np.zeros((nb, 3, self.n))
        if self.n:
            # a joint's axis and point are its child's frame's (the motion does not move them)
            fr = frames[:, self._child_idx]  # (N, n, 4, 4)
            w = np.einsum("nkij,kj->nki", fr[:, :, :3, :3], self._axes)
            rev = np.cross(w, tip[:, None, :] - fr[:, :, :3, 3])
            cols = np.where(self._moving_rev[None, :, None], rev, w)
            jac[:] = cols.transpose(0, 2, 1)
        return tip, jac, frames

    def jacobian1(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``jacobian`` for one posture (n,), without the batch's overhead: (tip (3,), position
        Jacobian (3, n)). The numeric solver's inner loop."""
        full = np.zeros(len(self.joints))
        full[self._moving_idx] = q
        c = np.cos(full) * self._rev_f
        sn = np.where(self._revolute, np.sin(full), full)
        t = self._a + c[:, None, None] * self._b + sn[:, None, None] * self._c
        acc = np.eye(4)
        child = []
        for i in range(len(self.joints)):
            acc = acc @ t[i]
            if self._qi[i] >= 0:
                child.append(acc)
        tip = acc[:3, 3].copy()
        if not child:
            return tip, np.zeros((3, 0))
        fr = np.array(child)
        w = (fr[:, :3, :3] @ self._axes[:, :, None])[:, :, 0]  # (n, 3) axes in the base frame
        r = tip - fr[:, :3, 3]
        jac = np.array((w[:, 1] * r[:, 2] - w[:, 2] * r[:, 1],
                        w[:, 2] * r[:, 0] - w[:, 0] * r[:, 2],
                        w[:, 0] * r[:, 1] - w[:, 1] * r[:, 0]))
        if not self._all_rev:
            jac[:, ~self._moving_rev] = w[~self._moving_rev].T
        return tip, jac

    def scalar(self) -> ScalarChain:
        """The chain for one posture in Python floats (``chain_scalar``), built on first use:
        the numeric solver's tip and Jacobian without numpy's per-call overhead."""
        if self._scalar is None:
            self._scalar = ScalarChain([(j.kind, j.origin, j.axis) for j in self.joints])
        return self._scalar

    def axes_at(self, q: Any) -> tuple[FloatArray, FloatArray]:
        """For one posture: (points on each moving joint's axis (n, 3), axis directions (n, 3))
        in the base frame."""
        frames = self.link_transforms(q)[0]
        pts = np.array([frames[i + 1, :3, 3] for i in self.moving]).reshape(self.n, 3)
        dirs = np.array([frames[i + 1, :3, :3] @ np.array(self.joints[i].axis)
                         for i in self.moving]).reshape(self.n, 3)
        return pts, dirs

    def with_limits(self, limits: Sequence[tuple[float, float]]) -> Chain:
        """The same chain with other limits on its moving joints (the config's ranges)."""
        lim = list(limits)
        if len(lim) != self.n:
            raise KinematicsError(f"{len(lim)} limits for {self.n} moving joints")
        new = []
        for i, j in enumerate(self.joints):
            if j.kind == "fixed":
                new.append(j)
                continue
            lo, hi = lim[self.moving.index(i)]
            new.append(ChainJoint(j.name, j.kind, j.parent, j.child, j.origin, j.axis,
                                  float(lo), float(hi)))
        return Chain(new, self.base)


#: postures: fewer go through ``tip_transform`` (numpy's per-call overhead would dominate)
FUSED_MIN = 8

def _dot(row: Sequence[Any], vec: Sequence[float]) -> Any:
    """sum(row[j] * vec[j]) over the terms whose constant ``vec[j]`` is not an exact zero and
    whose ``row[j]`` is not a constant zero (a float 0.0 from the identity it started at)."""
    acc: Any = 0.0
    for r, v in zip(row, vec, strict=True):
        if v == 0.0 or (isinstance(r, float) and r == 0.0):
            continue
        acc = acc + (r * v if v != 1.0 else r)
    return acc


def _fused_tips(sc: ScalarChain, qq: FloatArray) -> FloatArray:
    """``ScalarChain``'s tip, each quantity an (N,) column (``Chain.tip_positions``)."""
    rot: list[Any] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    pos: list[Any] = [0.0, 0.0, 0.0]
    for k, (rev, ma, mb, mc, gp, ga) in enumerate(sc.steps):
        rows = (rot[0:3], rot[3:6], rot[6:9])
        pos = [pos[i] + _dot(rows[i], gp) for i in range(3)]
        qk = qq[:, k]
        m: list[Any]
        if rev:
            c, s = np.cos(qk), np.sin(qk)
            m = []
            for j in range(9):
                e: Any = ma[j]
                if mb[j] != 0.0:
                    e = e + mb[j] * c
                if mc[j] != 0.0:
                    e = e + mc[j] * s
                m.append(e)
        else:  # prismatic: slides along its axis, then the origin's rotation
            pos = [pos[i] + qk * _dot(rows[i], ga) for i in range(3)]
            m = list(ma)
        rot = [_mul_entry(rows[i], m, j) for i in range(3) for j in range(3)]
    rows = (rot[0:3], rot[3:6], rot[6:9])
    tip = [pos[i] + _dot(rows[i], sc.tip_offset) for i in range(3)]
    nb = qq.shape[0]
    return np.stack([np.broadcast_to(np.asarray(v, dtype=np.float64), (nb,)) for v in tip],
                    axis=1)


def _mul_entry(row: Sequence[Any], m: Sequence[Any], j: int) -> Any:
    """(row @ m)[j] for a 3x3 ``m`` given row-major, skipping constant zeros on either side."""
    acc: Any = 0.0
    for i in range(3):
        a, b = row[i], m[3 * i + j]
        if (isinstance(a, float) and a == 0.0) or (isinstance(b, float) and b == 0.0):
            continue
        if isinstance(a, float) and a == 1.0:
            term = b
        elif isinstance(b, float) and b == 1.0:
            term = a
        else:
            term = a * b
        acc = acc + term
    return acc


__all__ = ["KINDS", "Chain", "ChainJoint", "JointKind", "origin_matrix", "rpy_matrix"]
