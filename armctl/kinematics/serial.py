"""``ChainArm``: the ``KinematicModel`` of a real serial chain (a ``Chain``, e.g. from a URDF).

Forward kinematics are the chain's own (every offset kept). Inverse kinematics put the tip on a
3-D target:

- **closed form** where the structure allows it: a yaw joint about the vertical, then two or
  three revolute pitch joints whose axes are parallel and horizontal, anything after them (the
  wrist roll) held at its current value. The shoulder may be off the yaw axis forward and to the
  side and every link may be bent (the SO-101, the Koch). Such an arm is a planar chain in the
  vertical plane the yaw turns, with a *lateral* offset ``d`` (the tip's distance from that
  plane through the yaw axis, which includes the jaw tip's offset from the roll axis at the
  current roll): the yaw is the angle that puts the target at ``d`` to the side,
  ``atan2(y, x) - asin(d / rho)`` facing it, or the one reaching back over the top; the pitch
  joints then solve the planar problem with the existing solvers (``free3``: the tool pitch free,
  the posture nearest the current one; ``PlanarChain``: the tool pitch given), their angles
  mapped affinely (offset and sign) between the planar convention and the URDF's.
- **numeric** (``chain_ik``: damped least squares with limits, deterministic seeds) otherwise,
  and to polish a closed form on a chain only nearly of that structure (quarter turns written
  as 1.5708 in a URDF tilt an axis by 4e-6 rad: the polish takes the last micrometre out).

``pitch`` (closed form only) is the tool's angle in the arm's vertical plane, from the horizontal
pointing away from the yaw axis towards the target, positive up, as for ``YawArm``; the tool is the
first joint after the pitch joints (the wrist roll axis), or the line to the tip if none.
"""

from __future__ import annotations

import math
from operator import le as _le
from typing import Any, NamedTuple, SupportsFloat

import numpy as np
from numpy.typing import NDArray

from armctl.errors import JointLimitError, KinematicsError, UnreachableError
from armctl.kinematics import chain_ik, free3, native, serial_batch, three_link
from armctl.kinematics._common import (
    INV_2PI,
    TWO_PI,
    FloatArray,
    as_angles_tuple,
    as_batch,
    as_batch_current,
    as_point,
    clamp_free,
    limit_error,
    not_finite,
    unreachable,
    wrap_scalar,
)
from armctl.kinematics.chain import Chain
from armctl.kinematics.planar import PlanarChain
from armctl.kinematics.two_link import check_elbow, solve2_opt
from armctl.kinematics.yawpitch import YawPitch, band, structure_of, tip_link, virtual_chain

BoolArray = NDArray[np.bool_]
BACK_PENALTY = serial_batch.BACK_PENALTY  # with no current posture, prefer facing the target
AXIS_TOL = serial_batch.AXIS_TOL  # m
BATCH_MIN = 8  # rows: fewer are solved one by one (numpy's overhead would cost more)
# With the tool pitch free, the vectorised batch pays ~10 ms for its dense search and the rows it
# hands to the numeric solver: one by one is faster below ~200 rows, or ~1,000 where this
# module is compiled (``native``; measured on the SO-101, 2026-12-24: 200 rows 75 us a row
# batched against 30 us one by one, 1,500 rows 22 against 29)
BATCH_MIN_FREE = 1000 if native.decision()[0] else 200


class ChainArm:
    """A ``Chain`` as a ``KinematicModel``: joints in chain order, positions in the base frame."""

    def __init__(self, chain: Chain, limits: Any = None) -> None:
        self.chain = chain if limits is None else chain.with_limits(
            [tuple(r) for r in np.asarray(limits, dtype=float).tolist()])
        self.n: int = self.chain.n
        self.names = self.chain.names
        self.limits: FloatArray = self.chain.limits.copy()
        self._lo = tuple(float(v) for v in self.limits[:, 0])
        self._hi = tuple(float(v) for v in self.limits[:, 1])
        self.structure = structure_of(self.chain)
        self._virtual_last: tuple[float, tuple[tuple[float, ...], list[float], list[float],
                                               float]] | None = None
        self._plan_last: tuple[float, _Plan] | None = None
        self._plan_fixed: tuple[tuple[float, ...], list[float], list[float], tuple[float, ...],
                                tuple[float, ...]] | None = None
        self._zeros = (0.0,) * self.n
        self._fixed: serial_batch.Fixed | None = None
        # the frames reported: the base, each moving joint's, the tip
        self.frame_index = (0, *(i + 1 for i in self.chain.moving), len(self.chain.joints))
        self.frame_labels = ("base", *self.names, "tip")
        span = float(np.linalg.norm(np.diff(self.chain.link_positions(np.zeros(self.n))[0],
                                            axis=0), axis=1).sum())
        self.span = span  # the chain's length along its links (m)
        #: the fewest rows ``ik_batch`` solves vectorised with the pitch free (``BATCH_MIN_FREE``)
        self.batch_min_free: int = BATCH_MIN_FREE

    def _virtual(self, st: YawPitch, roll: float
                 ) -> tuple[tuple[float, ...], list[float], list[float], float]:
        """``virtual_chain`` at ``roll``, the last one kept: a stream rarely changes the roll."""
        last = self._virtual_last
        if last is not None and last[0] == roll:
            return last[1]
        out = virtual_chain(st, roll)
        self._virtual_last = (roll, out)
        return out

    def _plan(self, st: YawPitch, roll: float) -> _Plan:
        """The closed form's per-roll numbers, the last one kept: the virtual chain
        (``virtual_chain``), its planar limits under the joints' own limits
        (``_planar_limits``), its reach band and the tool's angle.

        Only the last virtual link (to the tip) turns with the roll: the links between the
        pitch axes and their limits are worked out once (``_plan_fixed``), and a solve whose
        roll changed (a target from scratch) computes just the last link (``tip_link``, as
        ``virtual_chain`` does; the tests hold the two equal bit for bit)."""
        last = self._plan_last
        if last is not None and last[0] == roll:
            return last[1]
        fixed = self._plan_fixed
        if fixed is None:
            lengths0, beta0, offs0, _ = virtual_chain(st, 0.0)
            plo0, phi0 = _planar_limits(st, offs0, self._lo, self._hi)
            fixed = self._plan_fixed = (lengths0[:-1], beta0[:-1], offs0[:-1], plo0[:-1],
                                        phi0[:-1])
        f_len, f_beta, f_offs, f_plo, f_phi = fixed
        tu, tv, d = tip_link(st.tip_rows, math.cos(roll), math.sin(roll))
        bl = math.atan2(tv, tu)
        lengths = (*f_len, math.hypot(tu, tv))
        beta = [*f_beta, bl]
        ol = bl - f_beta[-1] if f_beta else bl
        offs = [*f_offs, ol]
        k = st.k
        sg = st.signs[k - 1]
        a, b = ol + sg * self._lo[k], ol + sg * self._hi[k]
        # ``band`` and min/max inline (the same floats: max(a, b) is b only if b > a)
        outer = sum(lengths)
        longest = max(lengths)
        inner = 2 * longest - outer
        inner = inner if inner > 0.0 else 0.0
        # tuple.__new__: a NamedTuple's own constructor is interpreted Python (~1 us here)
        plan = _new_plan(_Plan, (lengths, beta, offs, d, (*f_plo, b if b < a else a),
                                 (*f_phi, b if b > a else a), inner, outer, 1e-12 * outer,
                                 st.tool_angle - bl))
        self._plan_last = (roll, plan)
        return plan

    def __repr__(self) -> str:
        return f"ChainArm({self.chain!r}, closed_form={self.structure is not None})"

    # ------------------------------------------------------------------------------ forward

    def fk(self, angles: Any, *, all_joints: bool = False) -> FloatArray:
        """The tip (3,), or every frame (``frame_labels``) with ``all_joints``: (F, 3)."""
        q = np.asarray(as_angles_tuple(angles, self.n))[None, :]
        if all_joints:
            out: FloatArray = self.chain.link_positions(q)[0][list(self.frame_index)]
            return out
        tip: FloatArray = self.chain.tip_positions(q)[0]
        return tip

    def fk_batch(self, angles: Any) -> FloatArray:
        return self.chain.tip_positions(self._batch(angles))

    def fk_frames_batch(self, angles: Any) -> FloatArray:
        """(N, F, 3): the base, each moving joint's frame, the tip, for postures (N, n)."""
        out: FloatArray = self.chain.link_positions(self._batch(angles))[:, list(self.frame_index)]
        return out

    def _batch(self, angles: Any) -> FloatArray:
        q = np.asarray(angles, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.n:
            raise KinematicsError(f"angles must have shape (N, {self.n}), got {q.shape}")
        return q

    # ------------------------------------------------------------------------------ inverse

    def ik(self, target: Any, current: Any = None, *, pitch: SupportsFloat | None = None,
           elbow: str = "nearest", method: str | None = None) -> FloatArray:
        """Angles (n,) putting the tip on ``target`` (x, y, z metres), nearest ``current``;
        joints after the pitch joints keep their current values. ``method``: None (closed
        form where the structure allows it, else numeric), "exact" or "numeric". ``pitch``
        is anything ``float()`` takes (a numpy float32 too: where this module is compiled, a
        parameter typed ``float`` would refuse one)."""
        x, y, z = as_point(target, 3)
        check_elbow(elbow)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            raise not_finite((x, y, z))
        pitch = None if pitch is None else float(pitch)
        if pitch is not None and not math.isfinite(pitch):
            raise KinematicsError(f"pitch must be finite (radians), got {pitch}")
        if method not in (None, "exact", "numeric"):
            raise KinematicsError(f"unknown IK method {method!r} for a chain: use exact or numeric")
        cur = None if current is None else as_angles_tuple(current, self.n, "current")
        st = self.structure
        if st is not None and method != "numeric":
            q = self._closed(st, x, y, z, cur, pitch, elbow)
            if not st.exact:
                q = self._polish(q, (x, y, z))
            return q
        if method == "exact":
            raise KinematicsError("this chain has no closed form (not a yaw joint then 2-3 "
                                  "parallel pitch joints); use the numeric solver")
        if pitch is not None:
            raise KinematicsError("a tool pitch needs the closed-form structure (a yaw joint "
                                  "then parallel pitch joints); this chain solves position only")
        if elbow != "nearest":
            raise KinematicsError("elbow up/down needs the closed-form structure; this chain "
                                  "takes the posture nearest the current one")
        sol = chain_ik.solve(self.chain, self.limits, np.array([x, y, z]),
                             None if cur is None else np.array(cur))
        if sol is None:
            raise UnreachableError(
                f"target ({x * 1e3:.2f}, {y * 1e3:.2f}, {z * 1e3:.2f}) mm: no posture inside "
                "the joint limits reaches it (numeric solver, every seed tried)")
        return sol

    def _polish(self, q: FloatArray, target: tuple[float, float, float]) -> FloatArray:
        """A few damped least-squares steps on the real chain from the closed form's answer."""
        t = np.array(target)
        out, err = chain_ik.dls(self.chain, self.limits, t, q, chain_ik.TOL, 8)
        if err <= chain_ik.TOL:
            return out
        sol = chain_ik.solve(self.chain, self.limits, t, q)
        if sol is None:  # pragma: no cover - the closed form was within micrometres
            raise UnreachableError("the closed-form answer could not be refined onto the "
                                   "target within the joint limits")
        return sol

    def _closed(self, st: YawPitch, x: float, y: float, z: float,
                cur: tuple[float, ...] | None, pitch: float | None, elbow: str) -> FloatArray:
        k = st.k
        lo, hi = self._lo, self._hi
        have = cur is not None
        ref = cur if cur is not None else self._zeros
        if cur is not None and not (all(map(_le, lo, cur)) and all(map(_le, cur, hi))):
            lo, hi = _with_start(lo, hi, cur)
        # the held joint (the roll) keeps its value, inside its limits (``clamp_free``'s
        # answer for a value inside them, without its calls)
        if st.held:
            r_ = ref[-1]
            roll = r_ + 0.0 if lo[-1] <= r_ <= hi[-1] else clamp_free(r_, lo[-1], hi[-1])
        else:
            roll = 0.0
        last = self._plan_last
        pl = last[1] if last is not None and last[0] == roll else self._plan(st, roll)
        lengths, _beta, offs, d, plo_, phi_, inner, outer, tol, delta = pl
        if lo is self._lo and hi is self._hi:
            tlo, thi = plo_, phi_
        else:  # the present posture rests a hair outside a limit: its own planar limits
            tlo, thi = _planar_limits(st, offs, lo, hi)
        signs = st.signs
        if k == 3:
            p3 = (offs[0] + signs[0] * ref[1], offs[1] + signs[1] * ref[2],
                  offs[2] + signs[2] * ref[3])
            pref: tuple[float, ...] = p3
        else:
            p3 = (0.0, 0.0, 0.0)
            pref = tuple(offs[i] + signs[i] * ref[1 + i] for i in range(k))
        # delta: the tool direction minus the last link's, in the plane
        # yaw candidates
        axis_x, axis_y = st.axis_xy
        xa, ya = x - axis_x, y - axis_y
        rho = math.hypot(xa, ya)
        v = z - st.root_uv[1]
        cands: list[tuple[float, float, float]] = []  # (yaw cost, yaw, planar u)
        if rho < abs(d) - 1e-9:
            raise UnreachableError(
                f"target ({x * 1e3:.2f}, {y * 1e3:.2f}, {z * 1e3:.2f}) mm is {rho * 1e3:.3f} mm "
                f"from the yaw axis, inside the {abs(d) * 1e3:.3f} mm the tip stays off it")
        if rho < AXIS_TOL and abs(d) < AXIS_TOL:
            w = clamp_free(ref[0], lo[0], hi[0])
            cands.append(((w - ref[0]) ** 2, w, -st.root_uv[0]))
        else:
            phi_t = math.atan2(ya, xa)
            # the clamps as comparisons (min(a, b) is b only if b < a: the same floats)
            sa = d / rho
            sa = sa if sa < 1.0 else 1.0
            a_s = math.asin(sa if sa > -1.0 else -1.0)
            f = rho * rho - d * d
            f = math.sqrt(0.0 if f < 0.0 else f)
            r0, lo0, hi0, s0, u0 = ref[0], lo[0], hi[0], st.s0, st.root_uv[0]
            phi_u0 = st.phi_u0
            # ``wrap_scalar``'s first step inline; the call only if that lands outside
            a = s0 * (phi_t - a_s - phi_u0)
            w0 = a + TWO_PI * round((r0 - a) * INV_2PI)
            wy = w0 if lo0 <= w0 <= hi0 else wrap_scalar(a, r0, lo0, hi0)
            if wy is not None:
                cands.append(((wy - r0) ** 2, wy, f - u0))
            a = s0 * (phi_t - math.pi + a_s - phi_u0)
            w0 = a + TWO_PI * round((r0 - a) * INV_2PI)
            wy = w0 if lo0 <= w0 <= hi0 else wrap_scalar(a, r0, lo0, hi0)
            if wy is not None:
                cands.append(((wy - r0) ** 2 + (0.0 if have else BACK_PENALTY), wy, -f - u0))
                if len(cands) == 2 and cands[1][0] < cands[0][0]:  # nearest yaw first (stable)
                    cands.reverse()
        best: tuple[float, float, tuple[float, ...]] | None = None
        first_err: Exception | None = None
        dense: list[tuple[float, float, float]] = []
        for ycost, yaw, u in cands:
            if best is not None and ycost >= best[0]:
                break
            dist = math.hypot(u, v)
            if dist > outer + tol or dist < inner - tol:
                continue
            res: tuple[float, tuple[float, ...]] | None
            if pitch is not None:
                back = u + st.root_uv[0] < 0
                ppsi = (math.pi - pitch if back else pitch) - delta
                res, err = _pitched(lengths, list(tlo), list(thi), u, v,
                                    pref if have else None, elbow, ppsi)
                if err is not None and first_err is None:
                    first_err = self._pitch_error(st, offs, lengths, u, v, pref, elbow, ppsi,
                                                  pitch, (x, y, z))
            elif k == 3:
                # the coarse pitch search first, for every yaw; the dense one below only where
                # it found nothing (as YawArm does: most targets never need it)
                res = free3.solve_free_scalar(lengths, tlo, thi, u, v, p3, have, elbow)
                if res is None:
                    dense.append((ycost, yaw, u))
            else:
                qp = solve2_opt(lengths[0], lengths[1], tlo, thi, u, v,
                                (pref[0], pref[1]) if have else None, elbow)
                res = None if qp is None else (
                    sum((qp[i] - pref[i]) ** 2 for i in range(2)), qp)
            if res is None:
                continue
            total = ycost + res[0]
            if best is None or total < best[0]:
                best = (total, yaw, res[1])
        for ycost, yaw, u in dense:
            if best is not None and ycost >= best[0]:
                continue
            res = free3.solve_free_scalar(lengths, tlo, thi, u, v, p3, have, elbow,
                                          free3.DENSE_SAMPLES)
            if res is not None and (best is None or ycost + res[0] < best[0]):
                best = (ycost + res[0], yaw, res[1])
        if best is None:
            # the pitch search samples the redundancy: a narrow window of in-limit postures
            # can fall between its samples, so the full chain's numeric solver has the last word
            if pitch is None and elbow == "nearest":
                sol = chain_ik.solve(self.chain, self.limits, np.array([x, y, z]),
                                     np.array(ref), held=st.held)
                if sol is not None:
                    return sol
            raise self._diagnose(st, cands, v, lengths, x, y, z, first_err, elbow)
        _, yaw, th = best
        out = [yaw]
        for i in range(k):
            qi = signs[i] * (th[i] - offs[i])
            # min(max(qi, lo), hi) without the calls: rounding only, th is in limits
            a_, b_ = lo[1 + i], hi[1 + i]
            qi = a_ if a_ > qi else qi
            out.append(b_ if b_ < qi else qi)
        if st.held:
            out.append(roll)
        return np.array(out)

    def _pitch_error(self, st: YawPitch, offs: list[float], lengths: tuple[float, ...],
                     u: float, v: float, pref: tuple[float, ...], elbow: str, ppsi: float,
                     pitch: float, target: tuple[float, float, float]) -> Exception:
        """Why a pitched target failed, in the URDF's angles (not the planar solver's)."""
        pt = ", ".join(f"{c * 1e3:.2f}" for c in target)
        try:
            th = PlanarChain(list(lengths)).ik((u, v), pref, pitch=ppsi, elbow=elbow)
        except KinematicsError:
            return UnreachableError(
                f"target ({pt}) mm cannot be reached with the tool pitch at "
                f"{math.degrees(pitch):.1f} deg: the wrist would be out of the arm's reach",
                hint="pick another pitch (or none), or a nearer target")
        worst: tuple[float, int, float] = (-math.inf, 0, 0.0)
        for i in range(st.k):
            qi = math.remainder(st.signs[i] * (float(th[i]) - offs[i]), math.tau)
            depth = max(self._lo[1 + i] - qi, qi - self._hi[1 + i])
            worst = max(worst, (depth, 1 + i, qi))
        _, j, qj = worst
        return JointLimitError(
            f"target ({pt}) mm with the tool pitch at {math.degrees(pitch):.1f} deg is reachable "
            f"only outside the joint limits: joint {j} would be at {math.degrees(qj):.1f} deg, "
            f"outside its range [{math.degrees(self._lo[j]):.1f}, "
            f"{math.degrees(self._hi[j]):.1f}] deg", joint=j)

    def _diagnose(self, st: YawPitch, cands: list[tuple[float, float, float]], v: float,
                  lengths: tuple[float, ...], x: float, y: float, z: float,
                  err: Exception | None, elbow: str = "nearest") -> Exception:
        if err is not None:
            return err
        if not cands:
            return limit_error(0, 0.0, self._lo[0], self._hi[0],
                               "neither facing the target nor reaching back over the top: the "
                               "yaw range allows neither yaw;")
        inner, outer = band(lengths)
        dists = [math.hypot(u, v) for _, _, u in cands]
        if all(dd > outer for dd in dists) or all(dd < inner for dd in dists):
            dd = min(dists, key=lambda t: abs(t - (inner + outer) / 2))
            return unreachable(dd, inner, outer, "shoulder", (x, y, z))
        # reachable ignoring limits: name the joint a free solve puts out of range
        free = ChainArm(self.chain.with_limits([(-math.inf, math.inf)] * self.n))
        q = free.ik((x, y, z), None, elbow=elbow)
        bad = [(max(self._lo[i] - q[i], q[i] - self._hi[i]), i) for i in range(self.n)]
        depth, i = max(bad)
        if depth > 0:
            return JointLimitError(
                f"target ({x * 1e3:.2f}, {y * 1e3:.2f}, {z * 1e3:.2f}) mm is reachable only "
                f"outside the joint limits: joint {i} would be at "
                f"{math.degrees(q[i]):.1f} deg, outside its range "
                f"[{math.degrees(self._lo[i]):.1f}, {math.degrees(self._hi[i]):.1f}] deg",
                joint=i)
        return JointLimitError("target reachable only outside the joint limits")

    def posture_signs(self, angles: Any) -> tuple[float, float]:
        """(elbow sign, reach sign) of chain angles (n,), in the planar convention of the
        closed form: the elbow's bend (the second pitch joint's planar angle) and whether the
        pitch joints reach forward (+1) or back over the base (-1); (0, 0) without the
        structure. For the follower, which refuses a stream that flips posture."""
        st = self.structure
        if st is None:
            return 0.0, 0.0
        q = as_angles_tuple(angles, self.n)
        lengths, _, offs, _ = self._virtual(st, q[-1] if st.held else 0.0)
        th = [offs[i] + st.signs[i] * q[1 + i] for i in range(st.k)]
        elbow = 0.0 if abs(th[1]) < 1e-9 else float(np.sign(th[1]))
        acc, u = 0.0, 0.0
        for ln, t in zip(lengths, th, strict=True):
            acc += t
            u += ln * math.cos(acc)
        u += st.root_uv[0]
        return elbow, (float(np.sign(u)) if abs(u) > 1e-6 else 0.0)

    def roll_axis_towards_tip(self) -> bool:
        """Whether the last joint's axis points from the wrist towards the tip (at zero): a
        positive roll then turns clockwise seen from behind the wrist (the right-hand rule)."""
        q0 = np.zeros(self.n)
        pts, dirs = self.chain.axes_at(q0)
        tip = self.chain.tip_positions(q0)[0]
        wrist = pts[-2] if self.n >= 2 else pts[-1]
        return bool(dirs[-1] @ (tip - wrist) > 0)

    def tool_pitch(self, angles: Any) -> float:
        """The tool pitch (``ik``'s ``pitch``) of chain angles (n,): the tool direction's angle
        in the arm's plane from the horizontal pointing away from the yaw axis towards the tip,
        positive up. NaN without the structure."""
        st = self.structure
        if st is None:
            return math.nan
        q = as_angles_tuple(angles, self.n)
        lengths, beta, offs, _ = self._virtual(st, q[-1] if st.held else 0.0)
        acc, u = 0.0, st.root_uv[0]
        for i in range(st.k):
            acc += offs[i] + st.signs[i] * q[1 + i]
            u += lengths[i] * math.cos(acc)
        tool = acc + st.tool_angle - beta[-1]
        return math.remainder(math.pi - tool if u < 0 else tool, math.tau)

    def ik_batch(self, targets: Any, current: Any = None, *, pitch: Any = None,
                 elbow: str = "nearest", method: str | None = None
                 ) -> tuple[FloatArray, BoolArray]:
        """``ik`` per row: (angles (N, n), ok (N,)); unreachable rows NaN/False, never raises.
        For the closed-form structure the rows are solved together (``serial_batch``), with the
        same answers to rounding."""
        pts = as_batch(targets, 3)
        nb = pts.shape[0]
        check_elbow(elbow)
        cur = as_batch_current(current, nb, self.n)
        psi = None
        if pitch is not None:
            psi = np.broadcast_to(np.asarray(pitch, dtype=np.float64), (nb,))
        out = np.full((nb, self.n), np.nan)
        ok = np.zeros(nb, dtype=bool)
        st = self.structure
        rows: Any = range(nb)
        if (st is not None and st.exact and st.k == 3 and method != "numeric"
                and nb >= (BATCH_MIN if psi is not None else self.batch_min_free)):
            # numpy over the rows (``serial_batch``); the rows it leaves, row by row below
            if self._fixed is None:
                self._fixed = serial_batch.fixed_part(st, self._lo, self._hi)
            out, ok, todo = serial_batch.closed_batch(st, self._fixed, self._lo, self._hi, pts,
                                                      cur, psi, elbow)
            rows = np.nonzero(todo)[0].tolist()
        for r in rows:
            try:
                out[r] = self.ik(pts[r], None if cur is None else cur[r],
                                 pitch=None if psi is None else float(psi[r]), elbow=elbow,
                                 method=method)
                ok[r] = True
            except KinematicsError:
                pass
        return out, ok

    def ik_track(self, target: Any, seed: Any, *, elbow: str = "nearest",
                 pitch: SupportsFloat | None = None) -> FloatArray:
        """``ik`` nearest ``seed`` (the closed form is as fast as a tracking step)."""
        return self.ik(target, seed, elbow=elbow, pitch=pitch)


#: a present angle this far (rad, about 4 ticks) past a limit still counts as "at" it
START_SLACK = 0.006


def _with_start(lo: tuple[float, ...], hi: tuple[float, ...], cur: tuple[float, ...]
                ) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The limits widened to include a present angle resting a hair outside them (a rest pose
    on an end of the usable range reads back rounded to a tick): the joint map's rule, a joint
    may stay where it rests or move back in, never further out (``plan.joints``). The same
    tuples when every angle is inside (the common case: the caller then reuses what it worked
    out for them)."""
    for a, c, b in zip(lo, cur, hi, strict=True):
        if not a <= c <= b:
            break
    else:
        return lo, hi
    nlo = tuple(min(a, c) if a - START_SLACK <= c else a for a, c in zip(lo, cur, strict=True))
    nhi = tuple(max(b, c) if c <= b + START_SLACK else b for b, c in zip(hi, cur, strict=True))
    return nlo, nhi


class _Plan(NamedTuple):
    """``ChainArm._plan``: the closed form's numbers at one wrist roll."""

    lengths: tuple[float, ...]
    beta: list[float]
    offs: list[float]
    d: float
    plo: tuple[float, ...]  # the pitch joints' limits in the planar convention
    phi: tuple[float, ...]
    inner: float  # the virtual chain's reach band
    outer: float
    tol: float
    delta: float  # the tool direction minus the last link's, in the plane


_planar_limits = serial_batch.planar_limits
_new_plan = tuple.__new__


def _pitched(lengths: tuple[float, ...], lo: list[float], hi: list[float], u: float, v: float,
             ref: tuple[float, ...] | None, elbow: str, ppsi: float
             ) -> tuple[tuple[float, tuple[float, ...]] | None, Exception | None]:
    """The planar solve with the last link's absolute angle given: ``solve_pitch_scalar``
    (floats), or where it has no answer ``PlanarChain.ik`` (the same solve on arrays, which
    also says why a target fails)."""
    if len(lengths) == 3:
        q3 = three_link.solve_pitch_scalar(
            (lengths[0], lengths[1], lengths[2]), lo, hi, u, v, ppsi, ref, elbow)
        if q3 is not None:
            r3 = ref if ref is not None else (0.0, 0.0, 0.0)
            return (sum((a - b) ** 2 for a, b in zip(q3, r3, strict=True)), q3), None
    pc = PlanarChain(list(lengths), list(zip(lo, hi, strict=True)))
    try:
        q = pc.ik((u, v), ref, pitch=ppsi, elbow=elbow)
    except KinematicsError as exc:
        return None, exc
    qt = tuple(float(a) for a in q)
    r = ref if ref is not None else (0.0,) * len(qt)
    return (sum((a - b) ** 2 for a, b in zip(qt, r, strict=True)), qt), None


__all__ = ["ChainArm"]
