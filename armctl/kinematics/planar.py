"""``PlanarChain``: a serial chain of segments in a plane, forward and inverse kinematics.

Frame: x forward, y up; all joint angles 0 = straight along +x; positive = counter-clockwise. Angles
are relative (each segment to the one before), root to tip; joint i sits at the root of segment i.

Which solver ``ik`` uses (``method=None``):
- 1 segment: closed form. 2 segments: law-of-cosines closed form ("exact").
- 3 segments, ``pitch`` given: exact closed form for that tool pitch ("pitch").
- 3 segments, pitch free: "exact" -- an exact answer nearest the current posture (see
  ``three_link``). It is the default because it is the only one of the three that both reaches the
  target exactly (to rounding) and needs nothing the caller may not have: the tutorial's "blend" is
  approximate (it can fall short when its blended wrist is out of reach), and "pitch" needs a pitch.
- 4+ segments: damped least squares ("numeric"); with ``pitch`` given, the wrist is solved with the
  remaining segments and the last joint takes what the pitch needs.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armctl.errors import KinematicsError, UnreachableError
from armctl.kinematics import free3, free3_setup, free3_vec, numeric, three_link
from armctl.kinematics._common import (
    REACH_RTOL,
    FloatArray,
    as_angles,
    as_batch,
    as_batch_current,
    as_point,
    limit_error,
    not_finite,
    parse_lengths,
    parse_limits,
    unreachable,
    worst_violation,
    wrap_vec,
)
from armctl.kinematics.two_link import check_elbow, solve2_scalar, solve2_vec

log = logging.getLogger(__name__)

BoolArray = NDArray[np.bool_]
METHODS = ("exact", "pitch", "blend", "numeric", "ccd")


class PlanarChain:
    """A planar serial chain: lengths in metres, optional per-joint limits in radians."""

    def __init__(
        self,
        lengths: Sequence[float] | FloatArray,
        limits: Sequence[tuple[float, float] | None] | FloatArray | None = None,
    ) -> None:
        self.lengths: FloatArray = parse_lengths(lengths)
        self.n: int = int(self.lengths.shape[0])
        self.limits: FloatArray = parse_limits(limits, self.n)
        # plain-float copies for the scalar solvers, public for the arms built on this chain
        # (``YawArm`` solves its pitch plane with them)
        self.lo = tuple(float(v) for v in self.limits[:, 0])
        self.hi = tuple(float(v) for v in self.limits[:, 1])
        self.lens = tuple(float(v) for v in self.lengths)
        total = float(self.lengths.sum())
        self._outer = total
        self._inner = max(0.0, 2.0 * float(self.lengths.max()) - total)
        self.reach_tol = REACH_RTOL * total
        self._seeds: FloatArray | None = None

    def __repr__(self) -> str:
        return f"PlanarChain(lengths={self.lengths.tolist()}, limits={self.limits.tolist()})"

    # --- geometry ------------------------------------------------------------------------------

    def reach(self) -> tuple[float, float]:
        """(inner dead-zone radius, outer radius) in metres, ignoring joint limits."""
        return self._inner, self._outer

    def within_limits(self, angles: Any) -> bool:
        q = as_angles(angles, self.n)
        return bool(np.all((q >= self.limits[:, 0]) & (q <= self.limits[:, 1])))

    def check_limits(self, angles: Any) -> None:
        """Raise JointLimitError naming the first joint outside its range (angles as given)."""
        q = as_angles(angles, self.n)
        for j in range(self.n):
            lo, hi = self.lo[j], self.hi[j]
            if not lo <= q[j] <= hi:
                raise limit_error(j, float(q[j]), lo, hi, "the posture")

    def fk(self, angles: Any, *, all_joints: bool = False) -> FloatArray:
        """Tip (2,), or every joint position root..tip (n + 1, 2) with ``all_joints``."""
        q = as_angles(angles, self.n)
        phi = 0.0
        x = y = 0.0
        pts = [(0.0, 0.0)]
        for li, qi in zip(self.lens, q.tolist(), strict=True):
            phi += qi
            x += li * math.cos(phi)
            y += li * math.sin(phi)
            pts.append((x, y))
        if all_joints:
            return np.array(pts)
        return np.array((x, y))

    def fk_batch(self, angles: Any) -> FloatArray:
        """Tips (N, 2) for postures (N, n); NaN rows (unsolved batch rows) give NaN tips."""
        q = np.asarray(angles, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.n:
            raise KinematicsError(f"angles must have shape (N, {self.n}), got {q.shape}")
        phi = np.cumsum(q, axis=1)
        return np.stack(
            ((self.lengths * np.cos(phi)).sum(axis=1), (self.lengths * np.sin(phi)).sum(axis=1)),
            axis=1,
        )

    def fk_frames_batch(self, angles: Any) -> FloatArray:
        """Every joint position root..tip for postures (N, n): (N, n + 1, 2).

        What a workspace check needs: not only where the tip goes but where each joint between
        goes, for every sample of a path at once.
        """
        q = np.asarray(angles, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.n:
            raise KinematicsError(f"angles must have shape (N, {self.n}), got {q.shape}")
        phi = np.cumsum(q, axis=1)
        steps = np.stack((self.lengths * np.cos(phi), self.lengths * np.sin(phi)), axis=2)
        out = np.zeros((q.shape[0], self.n + 1, 2))
        out[:, 1:, :] = np.cumsum(steps, axis=1)
        return out

    # --- inverse kinematics --------------------------------------------------------------------

    def pick_method(self, method: str | None, pitch: Any) -> str:
        if method is not None and method not in METHODS:
            raise KinematicsError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        n = self.n
        if pitch is not None:
            if n < 3:
                raise KinematicsError(
                    f"pitch needs a chain of 3 or more segments (this one has {n}): with fewer, "
                    "the "
                    "position fixes the last segment's angle"
                )
            if method not in (None, "exact", "pitch"):
                raise KinematicsError(
                    f"method {method!r} does not take a pitch; use method='pitch'"
                )
            return "pitch"
        if method == "pitch":
            raise KinematicsError("method 'pitch' needs pitch= (the last segment's absolute angle)")
        if method == "blend" and n != 3:
            raise KinematicsError(f"method 'blend' is for 3 segments, this chain has {n}")
        if method in ("numeric", "ccd", "blend"):
            return method
        if n <= 3:
            return "exact"
        if method == "exact":
            raise KinematicsError(
                f"no closed form for {n} segments; use method='numeric' (the default) "
                "or give a pitch"
            )
        return "numeric"

    def _band_check(self, x: float, y: float) -> None:
        if not (math.isfinite(x) and math.isfinite(y)):
            raise not_finite((x, y))
        r = math.hypot(x, y)
        if r > self._outer + self.reach_tol or r < self._inner - self.reach_tol:
            raise unreachable(r, self._inner, self._outer, "root", (x, y))

    def ik(
        self,
        target: Any,
        current: Any = None,
        *,
        elbow: str = "nearest",
        pitch: float | None = None,
        method: str | None = None,
    ) -> FloatArray:
        """Joint angles (n,) putting the tip on ``target`` (metres).

        ``elbow``: "nearest" (the posture nearest ``current``; with no current, elbow up if the
        limits allow it, else elbow down), "up" or "down" (joint 1 <= 0 or >= 0; for 2 and 3
        segments). ``pitch``: absolute angle of the last segment (3+ segments). ``method``: see the
        module doc. Angles come back inside the limits, each moved by whole turns to the equivalent
        nearest ``current`` (or 0). Raises UnreachableError (outside the band, or not finite) or
        JointLimitError (reachable only outside the limits; ``.joint`` is the blocking joint's
        index).
        """
        x, y = as_point(target, 2)
        check_elbow(elbow)
        self._band_check(x, y)
        m = self.pick_method(method, pitch)
        if self.n == 2 and m == "exact":
            ref: tuple[float, float] | None = None
            if current is not None:
                c = as_angles(current, 2, "current")
                ref = (float(c[0]), float(c[1]))
            q1, q2 = solve2_scalar(self.lens[0], self.lens[1], self.lo, self.hi, x, y, ref, elbow)
            return np.array((q1, q2))
        if self.n == 3 and m == "exact":
            have = current is not None
            r3 = (0.0, 0.0, 0.0)
            if have:
                c3 = as_angles(current, 3, "current")
                r3 = (float(c3[0]), float(c3[1]), float(c3[2]))
            res = free3.solve_free_scalar_dense(self.lens, self.lo, self.hi, x, y, r3, have, elbow)
            if res is not None:
                return np.array(res[1])
            # else the batch path below: the same two searches, then DLS (and a diagnosis)
        cur = None if current is None else as_angles(current, self.n, "current")[None, :]
        pts = np.array([[x, y]])
        psi = None if pitch is None else np.array([float(pitch)])
        if psi is not None and not math.isfinite(psi[0]):
            raise KinematicsError(f"pitch must be finite (radians), got {pitch}")
        q, ok = self.solve_rows(pts, cur, elbow, psi, m)
        if ok[0]:
            row: FloatArray = q[0]
            return row
        raise self.diagnose(pts, cur, elbow, psi, m)

    def ik_track(
        self, target: Any, seed: Any, *, elbow: str = "nearest", pitch: float | None = None
    ) -> FloatArray:
        """``ik`` for a stream of nearby targets, from ``seed`` (the last solution). A planar
        chain's closed forms are already as fast as a tracking step would be, so this is
        ``ik`` nearest the seed; it exists so that every model answers the same calls
        (``armctl.kinematics.protocol.KinematicModel``)."""
        return self.ik(target, seed, elbow=elbow, pitch=pitch)

    def ik_batch(
        self,
        targets: Any,
        current: Any = None,
        *,
        elbow: str = "nearest",
        pitch: Any = None,
        method: str | None = None,
    ) -> tuple[FloatArray, BoolArray]:
        """Vectorised ``ik``: (angles (N, n), ok (N,)). Rows not reachable within limits are
        NaN/False.

        ``current``: None, one posture (n,) for all rows, or (N, n). ``pitch``: None, one value or
        (N,). Never raises for an unreachable row; raises KinematicsError for malformed shapes or
        options.
        """
        pts = as_batch(targets, 2)
        nb = pts.shape[0]
        check_elbow(elbow)
        m = self.pick_method(method, pitch)
        cur = as_batch_current(current, nb, self.n)
        psi = None
        if pitch is not None:
            psi = np.broadcast_to(np.asarray(pitch, dtype=np.float64), (nb,)).copy()
        return self.solve_rows(pts, cur, elbow, psi, m)

    def _band_rows(self, pts: FloatArray) -> BoolArray:
        x, y = pts[:, 0], pts[:, 1]
        with np.errstate(invalid="ignore"):
            r = np.sqrt(x * x + y * y)
            tol = self.reach_tol
            band: BoolArray = (r <= self._outer + tol) & (r >= self._inner - tol)
        return band

    def solve_rows(
        self,
        pts: FloatArray,
        cur: FloatArray | None,
        elbow: str,
        psi: FloatArray | None,
        m: str,
        fallback: bool = True,
    ) -> tuple[FloatArray, BoolArray]:
        """Never raises for a row; rows outside the band or blocked come back NaN with ok False.

        ``fallback=False`` skips the (slow) DLS retry of 3-segment rows the sampled search left
        unsolved; the yaw arm uses it to try both yaws cheaply first.
        """
        nb = pts.shape[0]
        n = self.n
        band = self._band_rows(pts)
        if psi is not None:
            band &= np.isfinite(psi)
        out = np.full((nb, n), np.nan)
        ok = np.zeros(nb, dtype=np.bool_)
        if not band.any():
            return out, ok
        if not band.all():
            idx = np.nonzero(band)[0]
            sub_q, sub_ok = self.solve_rows(
                pts[idx],
                None if cur is None else cur[idx],
                elbow,
                None if psi is None else psi[idx],
                m,
                fallback,
            )
            out[idx] = sub_q
            ok[idx] = sub_ok
            return out, ok
        have_ref = cur is not None
        ref = np.zeros((nb, n)) if cur is None else cur
        if n == 1:
            q = np.arctan2(pts[:, 1], pts[:, 0])
            w, good = wrap_vec(q, ref[:, 0], self.lo[0], self.hi[0])
            out[good, 0] = w[good]
            return out, good
        if m == "exact" and n == 2:
            return solve2_vec(
                self.lens[0], self.lens[1], self.limits, pts[:, 0], pts[:, 1], cur, elbow, band
            )
        if m == "pitch":
            assert psi is not None
            if n == 3:
                return three_link.solve_pitch(
                    self.lengths, self.limits, pts, psi, ref, have_ref, elbow
                )
            return self._solve_pitch_long(pts, cur, elbow, psi)
        if m == "exact" and n == 3:
            q, good = free3_vec.solve_free_rows(
                self.lengths, self.limits, pts, ref, have_ref, elbow
            )
            if fallback and not good.all():
                # limits can leave a window too narrow for the sampled search: ask DLS
                idx = np.nonzero(~good)[0]
                qn, okn = self._numeric(pts[idx], ref[idx], elbow, "numeric")
                q[idx] = qn
                good[idx] = okn
            return q, good
        if m == "blend":
            q = three_link.solve_blend(self.lengths, pts, ref, elbow)
            return self._wrap_rows(q, ref)
        return self._numeric(pts, ref, elbow, m)

    def _wrap_rows(self, q: FloatArray, ref: FloatArray) -> tuple[FloatArray, BoolArray]:
        ok = np.ones(q.shape[0], dtype=np.bool_)
        out = np.empty_like(q)
        for j in range(self.n):
            out[:, j], okj = wrap_vec(q[:, j], ref[:, j], self.lo[j], self.hi[j])
            ok &= okj
        out[~ok] = np.nan
        return out, ok

    def _numeric(
        self, pts: FloatArray, ref: FloatArray, elbow: str, m: str
    ) -> tuple[FloatArray, BoolArray]:
        if self._seeds is None:
            self._seeds = numeric.seeds_for(self.limits)
        q, good = numeric.solve_numeric(self.lengths, self.limits, pts, ref, self._seeds, m)
        if elbow != "nearest" and self.n >= 2:
            # the elbow sign of joint 1, as for the closed forms; DLS cannot be steered, so filter
            sign_ok = (q[:, 1] <= 0.0) if elbow == "up" else (q[:, 1] >= 0.0)
            good &= sign_ok
        out, ok = self._wrap_rows(q, ref)
        ok &= good
        out[~ok] = np.nan
        return out, ok

    def _solve_pitch_long(
        self, pts: FloatArray, cur: FloatArray | None, elbow: str, psi: FloatArray
    ) -> tuple[FloatArray, BoolArray]:
        """4+ segments with a pitch: the first n-1 reach the wrist, the last sets the pitch."""
        ll = float(self.lengths[-1])
        wrist = pts - ll * np.stack((np.cos(psi), np.sin(psi)), axis=1)
        sub = PlanarChain(self.lengths[:-1], self.limits[:-1])
        sub._seeds = None
        q_sub, ok = sub.solve_rows(
            wrist,
            None if cur is None else cur[:, :-1],
            elbow,
            None,
            "exact" if sub.n <= 3 else "numeric",
        )
        last = psi - q_sub.sum(axis=1)
        ref_last = np.zeros(pts.shape[0]) if cur is None else cur[:, -1]
        w, okl = wrap_vec(last, ref_last, self.lo[-1], self.hi[-1])
        ok = ok & okl
        out = np.concatenate((q_sub, w[:, None]), axis=1)
        out[~ok] = np.nan
        return out, ok

    # --- diagnosis of a blocked target ---------------------------------------------------------

    def diagnose(
        self,
        pts: FloatArray,
        cur: FloatArray | None,
        elbow: str,
        psi: FloatArray | None,
        m: str,
        offset: int = 0,
        origin: str = "root",
    ) -> Exception:
        """Which joint blocks: the least-violating posture reaching the target without limits."""
        free = PlanarChain(self.lengths)
        free._seeds = self._seeds
        cands: list[FloatArray] = []
        if m == "pitch" and psi is not None:
            ref = np.zeros((1, self.n)) if cur is None else cur
            for e in ("up", "down"):
                if elbow in ("nearest", e):
                    q, ok = free.solve_rows(pts, ref, e, psi, "pitch")
                    if ok[0]:
                        cands.append(q[0])
        elif m in ("exact", "blend") and self.n == 3:
            l1, l2, l3 = self.lens[:3]
            arc = free3_setup.arcs(l1, l2, l3, float(pts[0, 0]), float(pts[0, 1]))
            thp, alpha, beta = (0.0, 0.0, math.pi) if arc is None else arc
            d = np.linspace(alpha, beta, 181)
            grid = np.concatenate((thp + d, thp - d))[None, :]
            ref = np.zeros((1, 3)) if cur is None else cur
            q, ok, _ = three_link.eval_pitch(
                self.lengths, free.limits, pts[:, 0:1], pts[:, 1:2], grid, ref
            )
            for b, e in ((0, "up"), (1, "down")):
                if elbow in ("nearest", e):
                    cands.extend(q[0, ok[0, :, b], b])
        else:
            ref = np.zeros((1, self.n)) if cur is None else cur
            if free._seeds is None:
                free._seeds = numeric.seeds_for(self.limits)
            seeds = np.concatenate((ref, free._seeds))
            q, err = numeric.dls(
                self.lengths,
                free.limits,
                np.repeat(pts, seeds.shape[0], axis=0),
                seeds.copy(),
                numeric.tip_error_tol(self.lengths),
            )
            cands.extend(q[err <= 1e-9])
        if not cands:
            x, y = float(pts[0, 0]), float(pts[0, 1])
            if psi is not None:
                # with the pitch fixed, the wrist must be in the band of the segments before it
                ll = float(self.lengths[-1])
                wx, wy = x - ll * math.cos(psi[0]), y - ll * math.sin(psi[0])
                inner, outer = PlanarChain(self.lengths[:-1]).reach()
                werr = unreachable(
                    math.hypot(wx, wy), inner, outer, f"{origin} (wrist point)", (wx, wy)
                )
                return UnreachableError(
                    f"with pitch {math.degrees(float(psi[0])):.1f} deg: {werr.message}",
                    hint="pick another pitch or leave it free",
                )
            return UnreachableError(
                f"no posture of this chain reaches ({x:.4g}, {y:.4g}) m with elbow={elbow!r}",
                hint="try elbow='nearest'",
            )
        best: tuple[float, int, float] | None = None
        for q in cands:
            j, v, a = worst_violation(np.asarray(q), self.limits)
            if best is None or v < best[0]:
                best = (v, j, a)
        assert best is not None
        _, j, a = best
        return limit_error(j + offset, a, self.lo[j], self.hi[j], "every posture that reaches it")
