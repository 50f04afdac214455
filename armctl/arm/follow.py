"""Following a stream of targets: the arm goes where it is told, as often as it is told, but never
faster than its limits, and (for tip targets) never changing posture mid-stream.

A planned move (``Arm.execute``) knows its whole path before the first byte. A stream does not: a
gamepad, a policy or a leader arm (``armctl.teleop.loop``) produces the next target only when it
comes. So every control step is bounded on its own instead: each joint moves from its last
commanded angle toward the newest target at most as fast as its speed limit allows, speeding up
and slowing down within its acceleration limit, and never by more than the per-step cap
(``Ramp``). A target far away is therefore reached along a ramp, not in one jump, whatever rate
the targets come at.

Targets are checked like any move: a joint target outside its range, or a tip target no posture
of the present branch reaches, or one outside the workspace, is refused (``set_joints`` /
``set_tip`` raise) and the arm keeps following the previous one. Teleoperation
(``saturate=True``) is the one exception: there a leader arm beyond the follower's range holds
the follower at the edge (less the margin), and ``held`` says which joint and why; refusing
would stop a person mid-gesture.

Every goal is checked, not only the targets (issue 19): the ramp's steps between two poses that
are both inside the workspace are joint-space steps, and the tip between them can dip below the
floor or a link sweep through a keep-out. So each step's goal is checked against the workspace
on the planner's points (``armctl.plan.guard``) before it is written (``advance``, the one
per-step path of teleop, ``arm.follow()`` and ``jog --cartesian``). A goal outside is not
written: the stream holds at its last safe goal, ``workspace_hold`` says why and
``workspace_holds`` counts the refused steps. Teleop goes on trying each cycle (the follower
stays at the edge, and follows again once the leader's path is clear); any other stream drops
its target there (it holds, settled) and ``wait`` raises the reason, so ``jog --cartesian``
says it and the next key starts from where the tip is held.

Posture continuity for tip targets: IK is seeded from the last solution, the elbow branch is
fixed to the one the stream started in, and a solution that would turn the base round to reach
backwards (the "wrist flip" of a yaw arm) is refused, so the tip never "jumps around".
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import TYPE_CHECKING

import numpy as np

from armctl.clock import VirtualClock
from armctl.errors import ArmError, JointLimitError, UnreachableError, WorkspaceError
from armctl.kinematics import YawArm
from armctl.plan.guard import WorkspaceGuard

if TYPE_CHECKING:
    from armctl.arm.face import Controlled
    from armctl.choices import Elbow

#: how far inside the usable range (the recorded stops less ``motion.range_margin_deg``) a
#: saturated joint is held, on top (rad); the range margin itself is already the safety gap
DEFAULT_MARGIN = 0.0


class Ramp:
    """Per-joint speed- and acceleration-limited steps toward a moving target.

    The classic "can I still stop in time" rule: each joint's speed toward its target is at most
    ``sqrt(2 a |error|)`` (so it arrives without overshoot) and at most its speed limit; the
    speed changes by at most ``a dt`` per step; the step is then capped by ``cap`` and never
    passes the target.

    Plain floats, not numpy: for six joints a loop over floats costs a few microseconds, where
    twenty numpy calls on 6-element arrays cost tens (``scripts/bench_teleop.py``). The step
    itself is ``Follow.advance``, in one pass with the band clamp and the tick conversion.
    """

    def __init__(self, vmax: np.ndarray, amax: np.ndarray, cap: float, dt_max: float) -> None:
        self.vmax = [float(v) for v in vmax]
        self.amax = [float(a) for a in amax]
        self.cap = float(cap)
        self.dt_max = float(dt_max)
        self.v = [0.0] * len(self.vmax)

    def stop(self) -> None:
        """The joints stand still (after a hold): the next motion starts from rest."""
        self.v = [0.0] * len(self.vmax)


@dataclass(frozen=True)
class Held:
    """A joint held at a range edge instead of following (teleop saturation)."""

    joint: str
    edge_deg: float
    asked_deg: float
    why: str

    def __str__(self) -> str:
        return f"{self.joint} held at {self.edge_deg:.1f} deg ({self.why})"

    def short(self) -> str:
        """For a status line: the joint, where it is held, and why, in few characters."""
        side = "max" if self.asked_deg > self.edge_deg else "min"
        return (f"{self.joint} held at {self.edge_deg:.1f} deg ({side} edge; leader "
                f"{self.asked_deg:.1f})")


class Follow:
    """A stream of targets for one arm. Use as ``with arm.follow() as f:``.

    With ``thread=True`` (the default) a background thread steps the arm at the config's control
    rate toward the newest target, so ``set_tip`` / ``set_joints`` may be called at any rate;
    with ``thread=False`` the caller steps it (``step()``), as teleop and the tests do.
    """

    def __init__(
        self,
        arm: Controlled,
        *,
        thread: bool = True,
        saturate: bool = False,
        margin: float | None = None,
        hz: float | None = None,
    ) -> None:
        self.arm = arm
        self.names = arm.names
        self.joints = arm.joints
        m = arm.config.motion
        self.hz = float(hz or m.control_hz)
        self.period = 1.0 / self.hz
        self.saturate = saturate
        self.margin = DEFAULT_MARGIN if margin is None else float(margin)
        self.lo = self.joints.lower + (self.margin if saturate else 0.0)
        self.hi = self.joints.upper - (self.margin if saturate else 0.0)
        self.ramp = Ramp(arm.vmax, arm.amax, m.max_step, arm.dt)
        self.ids = list(self.joints.ids)
        jm = self.joints
        self._band_lo, self._band_hi = self.lo.tolist(), self.hi.tolist()
        self._zero, self._k = jm.gains()
        self._tlo, self._thi = jm.tick_lo.tolist(), jm.tick_hi.tolist()
        self._tol = (0.5 * jm.tick_step()).tolist()
        self._q_list: list[float] = [0.0] * len(self.names)
        self.last_goals: dict[int, int] = {}  # the goals of the last step, servo id -> ticks
        self.present: dict[int, int] | None = None  # the last step's read-back (``step``)
        self._t: list[float] = [0.0] * len(self.names)  # the target, as floats (the hot path)
        self._lo_m, self._hi_m = self.lo.tolist(), self.hi.tolist()
        self._held: list[tuple[int, float]] = []  # (joint index, angle asked) while saturated
        # the arm's workspace (floor, keep-outs), where it has one, checked on the planner's
        # points for every goal, and for every target of a stream (not teleop's: see
        # ``set_list``): a target outside is refused; a goal outside is not written (the stream
        # holds at its last safe goal); ``workspace_hold`` says why
        self._guard = WorkspaceGuard.for_model(arm.model)
        # in the loop only poses are kept; the words (~100 us) are made when read
        self._step_refused: list[float] | None = None  # the last goal, not written
        self._step_target: list[float] | None = None  # ... and the target it was on the way to
        self._worded: tuple[object, str] | None = None  # (the pose, its words): the last said
        self.workspace_holds = 0  # goals not written because they were outside the workspace
        self._t_lock = threading.Lock()  # a held step drops the target it aimed at, not a newer
        self.steps_written = 0
        self._threaded = thread
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._last_t: float | None = None
        self._posture: tuple[float, float] | None = None  # (elbow sign, reach sign)
        self._ik_seed: np.ndarray | None = None
        self._started = False

    # ------------------------------------------------------------------ lifecycle
    def start(self, present: np.ndarray | None = None) -> Follow:
        """Read where the servos are, switch torque on holding exactly there, start following
        (the first target is the present pose: nothing moves until one is set)."""
        arm = self.arm
        q = arm.read_vector() if present is None else np.asarray(present, float)
        hold = self.joints.hold_ticks(q)  # refuses a servo resting outside its range
        arm.take_control(hold)
        q = self.joints.to_angles([hold[sid] for sid in self.joints.ids])  # what it holds
        self.last_goals = dict(hold)  # the goals standing (a first step held writes none)
        arm.watch.reset(None)  # a stream: watched like a move (``step``)
        # a joint resting a hair outside its range (holding it moved nothing) may stay there or
        # be moved back in by the ramp, never pulled in by a jump (see ``advance``)
        self._q_list = q.tolist()
        self.target = np.clip(q, self.lo, self.hi)
        self.ramp.stop()
        if self._guard is not None:
            self._guard.start(self._q_list)  # a point resting past a limit may go no deeper
        self._step_refused = self._step_target = None
        self._last_t = None
        self._started = True
        if self._threaded:
            self._thread = threading.Thread(target=self._run, name="armctl-follow", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def __enter__(self) -> Follow:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
        if exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
            self.arm.mark_interrupted()  # Ctrl-C: the arm holds its last goal, no exit move
        if exc_type is None and self._error is not None:
            raise self._error

    def _run(self) -> None:
        clock = self.arm.clock
        # A simulated arm's virtual clock moves only when somebody sleeps on it, so a thread
        # sleeping on it would not wait at all: it would step thousands of times a second of
        # real time, starving the producer, and ``wait`` would time out in virtual seconds
        # before the arm got there. The stream is paced in real time instead (the producer's),
        # each step moving the virtual time on by one period, as the arm's own time.
        virtual = isinstance(clock, VirtualClock)
        next_t = time.monotonic() if virtual else clock.now()
        try:
            while not self._stop.is_set():
                self.step()
                next_t += self.period
                if virtual:
                    clock.sleep(self.period)
                    time.sleep(max(0.0, next_t - time.monotonic()))
                else:
                    clock.sleep(next_t - clock.now())
        except BaseException as exc:  # reported to the caller at the next set_* or at exit
            self._error = exc

    def _raise_pending(self) -> None:
        if self._error is not None:
            err, self._error = self._error, None
            raise err

    # ------------------------------------------------------------------ targets
    def set_joints(self, targets: Mapping[str, float]) -> None:
        """New joint targets (radians); joints not named keep their target.

        Out of range: refused (``JointLimitError``), the previous target stays; with
        ``saturate`` the joint is held at the edge instead and ``held`` says so.
        """
        self._raise_pending()
        q = self.target
        for name, value in targets.items():
            v = float(value)
            if not math.isfinite(v):
                raise JointLimitError(f"joint {name!r}: angle is not a finite number", joint=name)
            q[self.joints.index(name)] = v
        self.set_vector(q)

    @property
    def target(self) -> np.ndarray:
        """The joint targets being followed (rad, ``arm.names`` order)."""
        return np.array(self._t)

    @target.setter
    def target(self, q: np.ndarray) -> None:
        self._t = np.asarray(q, dtype=float).tolist()

    @property
    def saturation(self) -> Sequence[tuple[int, float]]:
        """(joint index, angle asked) of each joint held at a range edge by the last step: the
        cheap form of ``held`` for a loop that only counts (teleop's summary), read-only."""
        return self._held

    @property
    def held(self) -> list[Held]:
        """The joints held at a range edge now (saturate mode), and why."""
        out = []
        jm = self.joints
        for i, asked in self._held:
            upper = asked > self._hi_m[i]
            edge = self._hi_m[i] if upper else self._lo_m[i]
            stop = float(getattr(jm, "stop_hi" if upper else "stop_lo",
                                 jm.upper if upper else jm.lower)[i])
            gap = abs(math.degrees(stop - edge))
            out.append(Held(
                self.names[i], math.degrees(edge), math.degrees(asked),
                f"{'above its max' if upper else 'below its min'}: its end stop "
                f"{math.degrees(stop):.1f} deg less a {gap:.1f} deg margin; asked "
                f"{math.degrees(asked):.1f}",
            ))
        return out

    @property
    def at_workspace_edge(self) -> bool:
        """The stream stands at the workspace's edge now: its last goal was not written
        (``workspace_hold`` says why; this costs nothing, for the loop)."""
        return self._step_refused is not None

    @property
    def workspace_hold(self) -> str | None:
        """Why the stream stands at the workspace's edge now, or None: the last goal was not
        written, it was outside; in teleop, because the leader's pose itself is (then that is
        what is said) or because the way to it leaves the workspace."""
        step, target, guard = self._step_refused, self._step_target, self._guard
        if step is None or guard is None:
            return None
        said = self._worded
        if said is not None and said[0] is step:
            return said[1]
        next_goal = "at the stream's next goal"
        if not self.saturate:
            text = (f"{guard.reason(step, next_goal, from_start=True)}, on the way to the "
                    "stream's target; the stream holds at its last goal inside")
        elif target is not None and not guard.posture_ok(target):
            why = guard.reason(target, "at the leader's pose", from_start=False)
            text = f"{why}; held at the last goal inside"
        else:
            text = f"{guard.reason(step, next_goal, from_start=True)}; held at the last goal inside"
        self._worded = (step, text)
        return text

    def set_vector(self, q: np.ndarray) -> None:
        """All joint targets at once, in ``arm.names`` order (radians)."""
        q = np.asarray(q, dtype=float)
        if self.saturate:
            self.set_list(q.tolist())
            return
        self.joints.check(q)
        if self._guard is not None:
            why = self._guard.posture_problem(q, "at the stream's target")
            if why is not None:  # refused: the old target stays
                raise WorkspaceError(why, hint="stream targets inside the arm's workspace")
        with self._t_lock:
            self._t = q.tolist()
            self._step_refused = None  # a new target: the stream tries again from where it holds

    def set_list(self, q: list[float]) -> None:
        """Saturate mode: targets as floats; a joint beyond its range (less the margin) is
        held at the edge and listed in ``held``. Non-finite values are refused. The stream
        takes ``q`` over (it is clamped in place, and kept).

        A pose outside the workspace is taken like any other: the goals toward it are checked
        (``advance``), so the follower goes as far toward it as the workspace allows, holds
        at the edge, and ``workspace_hold`` says that the leader's pose is outside. (Checking
        the target here too, as this once did, cost a second FK a cycle for nothing the goals'
        check does not already guarantee.)"""
        if len(q) != len(self.names):
            raise ValueError(f"{len(q)} targets for {len(self.names)} joints")
        held = []
        out = q
        lo_m, hi_m = self._lo_m, self._hi_m
        for i in range(len(out)):
            v = out[i]
            if not lo_m[i] <= v <= hi_m[i]:
                if v != v or v in (math.inf, -math.inf):
                    raise JointLimitError(f"joint {self.names[i]!r}: angle is not a finite "
                                          "number", joint=self.names[i])
                held.append((i, v))
                out[i] = lo_m[i] if v < lo_m[i] else hi_m[i]
        self._t = out  # one assignment: a stepping thread sees the old list or the new one
        self._held = held

    def set_tip(self, xyz: Sequence[float] | np.ndarray, pitch: float | None = None) -> None:
        """A tip target (m), with the tool pitch (rad) for arms that have one.

        Solved from the last solution in the stream's elbow branch; a target that only the
        other branch, or a base turned round to reach backwards, could reach is refused.
        """
        self._raise_pending()
        arm = self.arm
        seed = self._ik_seed if self._ik_seed is not None else self.target
        if self._posture is None:
            q = arm.solve(xyz, seed, pitch=pitch, elbow="nearest")
            posture = _posture(arm, q)  # the stream's posture: its first solution's
        else:
            elbow_sign, reach_sign = self._posture
            elbow: Elbow = "up" if elbow_sign < 0 else "down" if elbow_sign > 0 else "nearest"
            q = arm.solve(xyz, seed, pitch=pitch, elbow=elbow, track=True)
            e2, r2 = _posture(arm, q)
            if reach_sign != 0 and r2 != 0 and r2 != reach_sign:
                raise UnreachableError(
                    "the target is reachable only by turning the base round and reaching "
                    "backwards (a posture flip mid-stream)",
                    hint="stream targets on the arm's side, or start a new stream there",
                )
            if elbow_sign != 0 and e2 != 0 and e2 != elbow_sign:
                raise UnreachableError(
                    "the target is reachable only in the other elbow posture",
                    hint="stream targets that keep the elbow on its side",
                )
            # a stream that started at a pose of neither side (the arm straight, the SO-101's
            # zero pose; the tip on the base axis) keeps the side it first leaves that pose to,
            # once that target is taken (else, back through straight, it could go on in the
            # other elbow posture)
            posture = (elbow_sign or e2, reach_sign or r2)
        self.set_vector(q)
        self._ik_seed = q
        self._posture = posture

    # ------------------------------------------------------------------ stepping
    def step(self, now: float | None = None) -> np.ndarray:
        """One control step toward the target: the goals are written, and returned (rad).

        Then, as in a planned move (``Arm.execute``), the servos are read back (a servo that
        stopped answering stops the stream here) and watched (``armctl.arm.watch``: a stall, the
        torque check every few steps, or a health read, at most one periodic read a step).

        The read-back is kept as ``present`` (servo id -> ticks, read in this step): a caller
        that reports where the arm is (``armctl serve``'s state) takes it from there instead of
        reading the servos a second time in the same control period."""
        self.present = None  # never a reading of an earlier step
        goals = self.advance(self.arm.clock.now() if now is None else now)
        present = self.arm.bus.read_positions(self.ids)
        self.present = present
        self.arm.watch.cycle(goals, present)
        return self.q_cmd

    def advance(self, t: float) -> dict[int, int]:
        """``step`` without building arrays (the teleop loop's hot path): the goals written, or
        (a goal outside the workspace: nothing written) the goals standing, ``last_goals``.

        One pass over the joints, on plain floats, with every list precomputed in ``__init__``:

        * the ramp (``Ramp``): each joint's speed toward its target at most
          ``sqrt(2 a |error|)`` and its speed limit, changed by at most ``a dt`` per step, the
          step never past the target and never beyond the per-step cap; ``dt`` is clamped to
          one control period, so after a stall the arm does not make up for lost time;
        * the band: the range (less the margin when saturating); the ramp stays inside it by
          construction, short of a fraction of a step when a target jumps back, and a joint that
          starts outside it (in the margin) may only move inward, never pulled in by a jump;
        * the tick, checked against the servo's own position range once more (the net under
          everything else);
        * the whole pose, against the workspace (``armctl.plan.guard``), when it moved: a goal
          outside is not written, the ramp stops (the next step starts from rest) and
          ``workspace_hold`` says why (see the module docstring).

        All goals are computed and checked before the one sync write."""
        dt = self.period if self._last_t is None else t - self._last_t
        r = self.ramp
        dt = r.dt_max if dt > r.dt_max else 1e-6 if dt < 1e-6 else dt
        cap, sqrt = r.cap, math.sqrt
        v, vmax, amax = r.v, r.vmax, r.amax
        prev, target = self._q_list, self._t  # _t is replaced whole, never mutated
        ids, band_lo, band_hi = self.ids, self._band_lo, self._band_hi
        zero, kk, tlo, thi = self._zero, self._k, self._tlo, self._thi
        q: list[float] = []
        goals: dict[int, int] = {}
        for i in range(len(ids)):
            p = prev[i]
            err = target[i] - p
            mag = err if err >= 0.0 else -err
            am = amax[i]
            want = sqrt(2.0 * am * mag)
            if want > vmax[i]:
                want = vmax[i]
            if err < 0.0:
                want = -want
            dvmax = am * dt
            vi = v[i]
            dv = want - vi
            dv = dvmax if dv > dvmax else -dvmax if dv < -dvmax else dv
            step = (vi + dv) * dt
            if (step >= mag) if err > 0.0 else (-step >= mag) if err < 0.0 else False:
                step = err  # never past the target
            step = cap if step > cap else -cap if step < -cap else step
            vi = step / dt
            qi = p + step
            lo = band_lo[i]
            hi = band_hi[i]
            if p < lo:
                lo = p
            if p > hi:
                hi = p
            if qi < lo or qi > hi:
                qi = lo if qi < lo else hi
                vi = 0.0
            v[i] = vi
            tick = round(zero[i] + kk[i] * qi)
            if not tlo[i] <= tick <= thi[i]:
                raise JointLimitError(
                    f"joint {self.names[i]!r}: goal outside the servo's position range",
                    joint=self.names[i])
            q.append(qi)
            goals[ids[i]] = tick
        guard = self._guard
        if guard is not None:
            if q != prev:
                # the pose the servos are sent, whole ticks (a tick's rounding moves a point a
                # fraction of a millimetre: at the floor that is the difference)
                sent = [(goals[ids[i]] - zero[i]) / kk[i] for i in range(len(ids))]
                if not guard.step_ok(sent):
                    return self._hold_at_edge(t, sent, target)
                self._step_refused = None
            elif self.saturate and q == target:
                self._step_refused = None  # arrived: a target is only taken inside
        self.arm.bus.write_goals(goals)
        self._q_list = q
        self._last_t = t
        self.steps_written += 1
        self.last_goals = goals
        return goals

    def _hold_at_edge(self, t: float, sent: list[float], target: list[float]) -> dict[int, int]:
        """A goal (``sent``) outside the workspace: nothing written, the servos keep the last
        safe goal, the ramp stops. Teleop tries again next cycle (toward the leader's newest
        pose); any other stream drops its target here (it stands, settled, and ``wait`` raises
        why)."""
        self.workspace_holds += 1
        self.ramp.stop()
        self._last_t = t
        if self.saturate:
            self._step_refused, self._step_target = sent, target
        else:
            with self._t_lock:  # unless a new target came meanwhile (threaded: the producer)
                if self._t is target:
                    self._step_refused = sent
                    self._t = list(self._q_list)
        return self.last_goals

    @property
    def q_cmd(self) -> np.ndarray:
        """The last commanded angles (rad, ``arm.names`` order)."""
        return np.array(self._q_list)

    def hold(self) -> None:
        """Stop stepping for now (the servos keep their last goal); the next step starts from
        rest, so resuming ramps up again instead of continuing at the old speed."""
        self.ramp.stop()
        self._last_t = None

    @property
    def settled(self) -> bool:
        return all(abs(t - q) <= tol for t, q, tol in zip(self._t, self._q_list, self._tol,
                                                          strict=True))

    def wait(self, timeout: float = 10.0) -> None:
        """Until the commanded pose has reached the target (threaded streams)."""
        clock = self.arm.clock
        if self._threaded:
            # the stepping thread owns the arm's time (``_run``): wait in real time, and never
            # sleep on a virtual clock, which would move the stream's time on under it
            end = time.monotonic() + timeout
            while not self.settled:
                self._raise_pending()
                if time.monotonic() > end:
                    raise ArmError("the stream did not reach its target in time")
                time.sleep(self.period)
            self._raise_pending()
            self._raise_workspace_hold()
            return
        end = clock.now() + timeout
        while not self.settled:
            self._raise_pending()
            if clock.now() > end:
                raise ArmError("the stream did not reach its target in time")
            self.step()
            clock.sleep(self.period)
        self._raise_workspace_hold()

    def _raise_workspace_hold(self) -> None:
        """``wait`` ended because a goal on the way was outside the workspace: say so."""
        if self._step_refused is None or self.saturate:
            return
        why = self.workspace_hold
        if why is not None:
            raise WorkspaceError(why, hint="the path there leaves the workspace: go round "
                                           "(an intermediate target) or choose another")


def _posture(arm: Controlled, q: np.ndarray) -> tuple[float, float]:
    """(elbow sign, reach sign) of a full joint vector: the elbow joint's side, and whether the
    planar chain reaches forward (+1) or back over the base (-1) for a yaw arm (0: planar)."""
    planar = list(arm.model.planar_idx)
    elbow = float(np.sign(q[planar[1]])) if len(planar) >= 2 else 0.0
    reach = 0.0
    kin_signs = getattr(arm.kinematics, "posture_signs", None)
    if kin_signs is not None:  # a URDF chain knows its own planar convention
        signs: tuple[float, float] = kin_signs(arm.chain_angles(q))
        return signs
    if arm.config.kind == "yaw":
        kin = arm.kinematics
        assert isinstance(kin, YawArm)  # what a yaw arm's config builds
        chain = arm.chain_angles(q)
        uv = kin.planar.fk(chain[1 : 1 + len(planar)])
        reach = float(np.sign(uv[0])) if abs(uv[0]) > 1e-6 else 0.0
    return elbow, reach
