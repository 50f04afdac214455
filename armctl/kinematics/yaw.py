"""``YawArm``: a base yaw joint, a planar chain in the vertical plane it turns, an optional wrist
roll.

The shape of the SO-101, Koch and OpenMANIPULATOR-X arms. Frame: x forward, y left, z up; the
shoulder (the planar chain's root) is at (0, 0, shoulder_height); yaw 0 puts the arm's plane on the
x-z plane. The 3-D solve is reduced analytically: the yaw comes from atan2(y, x), the rest is the
planar problem for (horizontal distance, height above the shoulder). Two yaws reach any point off
the axis: facing it, and facing away with the planar chain reaching backwards over the top (yaw +
pi); both are tried, so a yaw range that forbids one still finds the other. Above the yaw axis the
yaw does not move the tip and keeps its current value.

``pitch`` for this arm is the tool's angle in its vertical plane, measured from the horizontal
pointing away from the yaw axis towards the target, positive up (-pi/2 = pointing straight down); it
means the same for the facing and the back-reaching solution.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armctl.errors import KinematicsError
from armctl.kinematics import free3
from armctl.kinematics._common import (
    FloatArray,
    as_angles,
    as_angles_tuple,
    as_batch,
    as_batch_current,
    as_point,
    clamp_free,
    deg,
    limit_error,
    not_finite,
    parse_limits,
    unreachable,
    wrap_scalar,
    wrap_vec,
)
from armctl.kinematics.planar import PlanarChain
from armctl.kinematics.two_link import check_elbow, solve2_opt

BoolArray = NDArray[np.bool_]
# Horizontal distance (m) below which the target counts as on the yaw axis (yaw undetermined).
# Keeping the current yaw there moves the tip by at most this much.
AXIS_TOL = 1e-12
BACK_PENALTY = 1e9  # with no current posture, prefer facing the target


class YawArm:
    """Yaw + planar chain (+ optional wrist roll). Joints: yaw, planar root..tip, roll."""

    def __init__(
        self,
        lengths: Sequence[float] | FloatArray,
        shoulder_height: float,
        limits: Sequence[tuple[float, float] | None] | FloatArray | None = None,
        *,
        wrist_roll: bool = False,
    ) -> None:
        probe = PlanarChain(lengths)
        self.wrist_roll = bool(wrist_roll)
        self.n: int = 1 + probe.n + (1 if self.wrist_roll else 0)
        self.limits: FloatArray = parse_limits(limits, self.n)
        h = float(shoulder_height)
        if not math.isfinite(h):
            raise KinematicsError(f"shoulder_height must be finite metres, got {shoulder_height}")
        self.shoulder_height = h
        self.planar = PlanarChain(probe.lengths, self.limits[1 : 1 + probe.n])
        self._np = probe.n
        # the single-solve path works on floats: everything per-arm it needs, once
        self._ylo, self._yhi = float(self.limits[0, 0]), float(self.limits[0, 1])
        self._rlo, self._rhi = float(self.limits[-1, 0]), float(self.limits[-1, 1])
        self._inner, self._outer = self.planar.reach()

    def __repr__(self) -> str:
        return (
            f"YawArm(lengths={self.planar.lengths.tolist()}, "
            f"shoulder_height={self.shoulder_height}, "
            f"limits={self.limits.tolist()}, wrist_roll={self.wrist_roll})"
        )

    def reach(self) -> tuple[float, float]:
        """(inner, outer) radius in metres around the shoulder, ignoring limits."""
        return self.planar.reach()

    def fk(self, angles: Any, *, all_joints: bool = False) -> FloatArray:
        """Tip (3,), or (planar n + 2, 3) points: base, shoulder, each planar joint, tip."""
        q = as_angles(angles, self.n)
        pts = self.planar.fk(q[1 : 1 + self._np], all_joints=True)
        cy, sy = math.cos(q[0]), math.sin(q[0])
        xyz = np.stack((pts[:, 0] * cy, pts[:, 0] * sy, pts[:, 1] + self.shoulder_height), axis=1)
        if all_joints:
            return np.concatenate((np.zeros((1, 3)), xyz))
        out: FloatArray = xyz[-1]
        return out

    def fk_batch(self, angles: Any) -> FloatArray:
        q = np.asarray(angles, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.n:
            raise KinematicsError(f"angles must have shape (N, {self.n}), got {q.shape}")
        uv = self.planar.fk_batch(q[:, 1 : 1 + self._np])
        return np.stack(
            (
                uv[:, 0] * np.cos(q[:, 0]),
                uv[:, 0] * np.sin(q[:, 0]),
                uv[:, 1] + self.shoulder_height,
            ),
            axis=1,
        )

    def fk_frames_batch(self, angles: Any) -> FloatArray:
        """Every frame for postures (N, n): (N, planar n + 2, 3): base, shoulder, each planar
        joint, tip (the points of ``fk(all_joints=True)``, for a whole path at once)."""
        q = np.asarray(angles, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.n:
            raise KinematicsError(f"angles must have shape (N, {self.n}), got {q.shape}")
        uv = self.planar.fk_frames_batch(q[:, 1 : 1 + self._np])  # (N, np + 1, 2)
        cy = np.cos(q[:, 0])[:, None]
        sy = np.sin(q[:, 0])[:, None]
        out = np.zeros((q.shape[0], self._np + 2, 3))
        out[:, 1:, 0] = uv[:, :, 0] * cy
        out[:, 1:, 1] = uv[:, :, 0] * sy
        out[:, 1:, 2] = uv[:, :, 1] + self.shoulder_height
        return out

    def ik(
        self,
        target: Any,
        current: Any = None,
        *,
        pitch: float | None = None,
        elbow: str = "nearest",
        method: str | None = None,
    ) -> FloatArray:
        """Joint angles (n,) putting the tip on ``target`` (x, y, z metres); roll keeps its value.

        Nearest ``current`` over both yaw solutions and both elbow postures; with no current, facing
        the target and elbow up are preferred. Errors as ``PlanarChain.ik``; a yaw range that allows
        neither facing yaw is reported as joint 0.
        """
        x, y, z = as_point(target, 3)
        check_elbow(elbow)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            raise not_finite((x, y, z))
        inner, outer = self._inner, self._outer
        dist = math.hypot(math.hypot(x, y), z - self.shoulder_height)
        tol = self.planar.reach_tol
        if dist > outer + tol or dist < inner - tol:
            raise unreachable(dist, inner, outer, "shoulder", (x, y, z))
        if pitch is not None and not math.isfinite(float(pitch)):
            raise KinematicsError(f"pitch must be finite (radians), got {pitch}")
        ct = None if current is None else as_angles_tuple(current, self.n, "current")
        if pitch is None and method in (None, "exact") and self._np in (2, 3):
            fast = self._ik_scalar(x, y, z, ct, elbow)
            if fast is not None:
                return np.array(fast)
        cur = None if ct is None else np.array(ct)[None, :]
        psi = None if pitch is None else np.array([float(pitch)])
        q, ok, info = self._solve_rows(np.array([[x, y, z]]), cur, elbow, psi, method)
        if ok[0]:
            row: FloatArray = q[0]
            return row
        raise self._diagnose(info, cur, elbow, psi, method)

    def ik_track(
        self, target: Any, seed: Any, *, elbow: str = "nearest", pitch: float | None = None
    ) -> FloatArray:
        """``ik`` for a stream of targets, each near the last: solved from ``seed`` (the last
        solution) by a few Gauss-Newton steps of least norm, which converge, quadratically, to
        the solution next to the seed: the same elbow, the same reach (forward or back), the
        tool pitch moving only as much as the target makes it. Accepted only if the tip is on
        the target to the solver's tolerance, inside every limit, and in the asked elbow
        posture; anything else (a far target, a singular pose, a limit in the way) falls back
        to ``ik``, so the answer is the same kind of answer, only sooner: the continuity a
        stream needs (no branch switch, no wrist flip) and about 4x less time per target.
        """
        if pitch is None and self._np == 3 and seed is not None:
            x, y, z = as_point(target, 3)
            q = self._track3(x, y, z, as_angles_tuple(seed, self.n, "seed"), elbow)
            if q is not None:
                return np.array(q)
        return self.ik(target, seed, elbow=elbow, pitch=pitch)

    def _track3(self, x: float, y: float, z: float, seed: tuple[float, ...], elbow: str
                ) -> tuple[float, ...] | None:
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            return None
        rho = math.hypot(x, y)
        if rho < 1e-6:
            return None  # on the yaw axis: any yaw; the full solver decides
        l1, l2, l3 = self.planar.lens[0], self.planar.lens[1], self.planar.lens[2]
        a, b, c = seed[1], seed[2], seed[3]
        # the seed's reach: forward (u > 0) or back over the top (u < 0); keep it
        su = (l1 * math.cos(a) + l2 * math.cos(a + b) + l3 * math.cos(a + b + c))
        back = su < 0.0
        yaw = wrap_scalar(math.atan2(y, x) + (math.pi if back else 0.0), seed[0],
                          self._ylo, self._yhi)
        if yaw is None:
            return None
        u = -rho if back else rho
        v = z - self.shoulder_height
        tol = 1e-12 * (l1 + l2 + l3)
        for _ in range(8):
            p1, p2, p3 = a, a + b, a + b + c
            c1, s1, c2, s2, c3, s3 = (math.cos(p1), math.sin(p1), math.cos(p2),
                                      math.sin(p2), math.cos(p3), math.sin(p3))
            ru = u - (l1 * c1 + l2 * c2 + l3 * c3)
            rv = v - (l1 * s1 + l2 * s2 + l3 * s3)
            if ru * ru + rv * rv <= tol * tol:
                break
            # columns of the 2x3 Jacobian d(u, v)/d(a, b, c)
            ju3, jv3 = -l3 * s3, l3 * c3
            ju2, jv2 = ju3 - l2 * s2, jv3 + l2 * c2
            ju1, jv1 = ju2 - l1 * s1, jv2 + l1 * c1
            m11 = ju1 * ju1 + ju2 * ju2 + ju3 * ju3
            m12 = ju1 * jv1 + ju2 * jv2 + ju3 * jv3
            m22 = jv1 * jv1 + jv2 * jv2 + jv3 * jv3
            det = m11 * m22 - m12 * m12
            if det < 1e-12 * (m11 + m22) ** 2:
                return None  # near a singular pose
            w1 = (m22 * ru - m12 * rv) / det
            w2 = (m11 * rv - m12 * ru) / det
            a += ju1 * w1 + jv1 * w2
            b += ju2 * w1 + jv2 * w2
            c += ju3 * w1 + jv3 * w2
        else:
            return None
        lo, hi = self.planar.lo, self.planar.hi
        if not (lo[0] <= a <= hi[0] and lo[1] <= b <= hi[1] and lo[2] <= c <= hi[2]):
            return None
        if (elbow == "up" and b > 0.0) or (elbow == "down" and b < 0.0):
            return None
        # the step from the seed stays small: a long one means the stream jumped
        if abs(a - seed[1]) + abs(b - seed[2]) + abs(c - seed[3]) > 0.5:
            return None
        out: tuple[float, ...] = (yaw, a, b, c)
        if self.wrist_roll:
            out = (*out, clamp_free(seed[-1], self._rlo, self._rhi))
        return out

    def _ik_scalar(
        self, x: float, y: float, z: float, cur: tuple[float, ...] | None, elbow: str
    ) -> tuple[float, ...] | None:
        """Single solve on floats (the common 4/5-joint case); None: let the batch path decide.

        Same choice rule as ``_solve_rows``: for each yaw (facing the target, and facing away with
        the chain reaching back), the coarse pitch search, then the dense one only where the coarse
        found nothing in limits; least total cost wins. Yaws are tried in order of their own cost,
        and one is skipped once that alone cannot beat the best total; the dense searches run after
        every coarse one, so a yaw the coarse search solved can make another's dense search moot.
        """
        pl = self.planar
        npl = self._np
        ylo, yhi = self._ylo, self._yhi
        have = cur is not None
        yref = cur[0] if cur is not None else 0.0
        pref = cur[1 : 1 + npl] if cur is not None else (0.0,) * npl
        rho = math.hypot(x, y)
        v = z - self.shoulder_height
        cands: list[tuple[float, float, float]] = []  # (yaw cost incl. penalty, yaw, u)
        if rho < AXIS_TOL:
            wf = clamp_free(yref, ylo, yhi)
            cands.append(((wf - yref) ** 2, wf, rho))
        else:
            yd = math.atan2(y, x)
            w = wrap_scalar(yd, yref, ylo, yhi)
            if w is not None:
                cands.append(((w - yref) ** 2, w, rho))
            w = wrap_scalar(yd + math.pi, yref, ylo, yhi)
            if w is not None:
                cands.append(((w - yref) ** 2 + (0.0 if have else BACK_PENALTY), w, -rho))
            if len(cands) == 2 and cands[1][0] < cands[0][0]:
                cands.reverse()
        best_total = math.inf
        best: tuple[float, ...] | None = None
        if npl == 3:
            p3 = (pref[0], pref[1], pref[2])
            lo, hi, ll = pl.lo, pl.hi, pl.lens
            dense: list[tuple[float, float, float]] = []
            for cand in cands:
                ycost, yaw, u = cand
                if ycost >= best_total:
                    break
                res = free3.solve_free_scalar(ll, lo, hi, u, v, p3, have, elbow)
                if res is None:
                    dense.append(cand)
                    continue
                total = ycost + res[0]
                if total < best_total:
                    best_total = total
                    best = (yaw, *res[1])
            for ycost, yaw, u in dense:
                if ycost >= best_total:
                    continue
                res = free3.solve_free_scalar(
                    ll, lo, hi, u, v, p3, have, elbow, free3.DENSE_SAMPLES
                )
                if res is None:
                    continue
                total = ycost + res[0]
                if total < best_total:
                    best_total = total
                    best = (yaw, *res[1])
        else:
            p2 = (pref[0], pref[1]) if have else None
            for ycost, yaw, u in cands:
                if ycost >= best_total:
                    break
                qp = solve2_opt(pl.lens[0], pl.lens[1], pl.lo, pl.hi, u, v, p2, elbow)
                if qp is None:
                    continue
                total = ycost + ((qp[0] - pref[0]) ** 2 + (qp[1] - pref[1]) ** 2)
                if total < best_total:
                    best_total = total
                    best = (yaw, *qp)
        if best is None:
            return None
        if self.wrist_roll:
            rref = cur[-1] if cur is not None else 0.0
            best = (*best, clamp_free(rref, self._rlo, self._rhi))
        return best

    def ik_batch(
        self,
        targets: Any,
        current: Any = None,
        *,
        pitch: Any = None,
        elbow: str = "nearest",
        method: str | None = None,
    ) -> tuple[FloatArray, BoolArray]:
        """Vectorised ``ik``: (angles (N, n), ok (N,)); unreachable rows NaN/False, never raises."""
        pts = as_batch(targets, 3)
        nb = pts.shape[0]
        check_elbow(elbow)
        cur = as_batch_current(current, nb, self.n)
        psi = None
        if pitch is not None:
            psi = np.broadcast_to(np.asarray(pitch, dtype=np.float64), (nb,)).copy()
        q, ok, _ = self._solve_rows(pts, cur, elbow, psi, method)
        return q, ok

    def _solve_rows(
        self,
        pts: FloatArray,
        cur: FloatArray | None,
        elbow: str,
        psi: FloatArray | None,
        method: str | None,
    ) -> tuple[FloatArray, BoolArray, dict[str, Any]]:
        nb = pts.shape[0]
        npl = self._np
        x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
        rho = np.hypot(x, y)
        yref = np.zeros(nb) if cur is None else cur[:, 0]
        ylo, yhi = float(self.limits[0, 0]), float(self.limits[0, 1])
        axis = rho < AXIS_TOL
        with np.errstate(invalid="ignore"):
            yaw_d = np.arctan2(y, x)
        if axis.any():
            yaw_d[axis] = [clamp_free(float(v), ylo, yhi) for v in yref[axis]]
        yaw_b = yaw_d + math.pi
        wd, okd = wrap_vec(yaw_d, yref, ylo, yhi)
        wb, okb = wrap_vec(yaw_b, yref, ylo, yhi)
        okb &= ~axis  # on the axis "backwards" is the same set of postures
        u = np.concatenate((rho, -rho))
        v = np.concatenate((z, z)) - self.shoulder_height
        pref = None if cur is None else np.concatenate((cur[:, 1 : 1 + npl],) * 2)
        ppsi = None if psi is None else np.concatenate((psi, math.pi - psi))
        m = self.planar.pick_method(method, ppsi)
        uv = np.stack((u, v), axis=1)
        qp, okp = self.planar.solve_rows(uv, pref, elbow, ppsi, m, fallback=False)
        # rows where no yaw worked get the planar solver's slow last resort, for both yaws
        none = ~((okd & okp[:nb]) | (okb & okp[nb:])) & (okd | okb)
        if none.any():
            both = np.concatenate((none, none))
            q2, ok2 = self.planar.solve_rows(
                uv[both],
                None if pref is None else pref[both],
                elbow,
                None if ppsi is None else ppsi[both],
                m,
            )
            qp[both] = q2
            okp[both] = ok2
        okd = okd & okp[:nb]
        okb = okb & okp[nb:]
        if cur is None:
            pick_b = okb & ~okd
        else:
            dd = (wd - yref) ** 2 + ((qp[:nb] - cur[:, 1 : 1 + npl]) ** 2).sum(axis=1)
            db = (wb - yref) ** 2 + ((qp[nb:] - cur[:, 1 : 1 + npl]) ** 2).sum(axis=1)
            pick_b = okb & (~okd | (db < dd))
        ok = okd | okb
        out = np.full((nb, self.n), np.nan)
        out[:, 0] = np.where(pick_b, wb, wd)
        out[:, 1 : 1 + npl] = np.where(pick_b[:, None], qp[nb:], qp[:nb])
        if self.wrist_roll:
            rlo, rhi = float(self.limits[-1, 0]), float(self.limits[-1, 1])
            rref = np.zeros(nb) if cur is None else cur[:, -1]
            out[:, -1] = [clamp_free(float(r), rlo, rhi) for r in rref]
        out[~ok] = np.nan
        info = {
            "pts": pts,
            "yaw": (yaw_d, yaw_b),
            "yaw_ok": (wrap_vec(yaw_d, yref, ylo, yhi)[1], okb | (~axis & okb)),
            "planar": np.stack((u, v), axis=1),
            "ppsi": ppsi,
            "m": m,
        }
        return out, ok, info

    def _diagnose(
        self,
        info: dict[str, Any],
        cur: FloatArray | None,
        elbow: str,
        psi: FloatArray | None,
        method: str | None,
    ) -> Exception:
        ylo, yhi = float(self.limits[0, 0]), float(self.limits[0, 1])
        yaw_d, yaw_b = info["yaw"]
        yref = 0.0 if cur is None else float(cur[0, 0])
        okd = wrap_vec(yaw_d[:1], yref, ylo, yhi)[1][0]
        okb = wrap_vec(yaw_b[:1], yref, ylo, yhi)[1][0]
        x, y = float(info["pts"][0, 0]), float(info["pts"][0, 1])
        if math.hypot(x, y) < AXIS_TOL:
            okb = False
        if not okd and not okb:
            return limit_error(
                0, float(yaw_d[0]), ylo, yhi, f"facing the target (or away, at {deg(yaw_b[0])} deg)"
            )
        pcur = None if cur is None else cur[:, 1 : 1 + self._np]
        planar = info["planar"]
        ppsi = info["ppsi"]
        rows = [0] if okd else [1]
        if okd and okb:
            rows = [0, 1]
        err: Exception | None = None
        for r in rows:
            e = self.planar.diagnose(
                planar[r : r + 1],
                pcur,
                elbow,
                None if ppsi is None else ppsi[r : r + 1],
                info["m"],
                offset=1,
                origin="shoulder",
            )
            if err is None or not isinstance(e, type(err)):
                err = e if err is None else err
        assert err is not None
        return err


__all__ = ["YawArm"]
