"""The commands of a served arm, run by its loop (``ArmServer``): each one an ``Arm`` method.

Why a module of its own: ``armctl.remote.server`` is the door (Zenoh, the loop, the state, the
fail-safe of a stream); this is what happens behind it for one command: the lease checked, then
the very ``Arm`` call the CLI makes (plan, ``execute``, ``grasp``, ``follow``, ``set_torque``),
with a step hook on moves and grasps that ends them, holding, on a stop request from any client
or a silent controller (``RemoteStop``, a ``KeyboardInterrupt``: the arm answers it as Ctrl-C).
``Commands`` is a mixin of ``ArmServer``; the attributes it declares are the server's.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
import traceback
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

from armctl.arm.grasp import release
from armctl.errors import ArmError, MoveInterrupted, UsageError, rephrased
from armctl.remote import protocol as p
from armctl.remote import report

if TYPE_CHECKING:
    from armctl.arm.core import Arm, Plan
    from armctl.arm.follow import Follow
    from armctl.remote.lease import Lease


class RemoteStop(KeyboardInterrupt):
    """Raised from the step hook of a move or a grasp to stop it: the arm holds on it, as on
    Ctrl-C (``Arm.execute``, ``armctl.arm.grasp``)."""


class Commands:
    """Running one command on the arm (``ArmServer``'s loop calls ``_run_job``)."""

    # the server's (``ArmServer.__init__``)
    arm: Arm
    name: str
    lease: Lease
    clock: Callable[[], float]
    hold_after: float
    period: float
    holds: list[dict[str, Any]]
    say: Callable[[str], None]
    _lock: threading.Lock
    _stops: int
    _target: p.Target | None
    _last_cmd: tuple[str, int, int]
    _follow: Follow | None
    _follow_owner: tuple[str, int]
    _follow_stops: int
    _stream: dict[str, Any] | None
    _moving: dict[str, Any] | None
    _goals: dict[int, int]
    _q: list[float] | None
    _read_t: float

    def _reply(self, query: Any, data: dict[str, Any]) -> None: ...
    def _reply_error(self, query: Any, exc: ArmError) -> None: ...
    def _read(self) -> None: ...
    def _q_array(self) -> Any: ...
    def _end_follow(self, why: str) -> None: ...
    def publish(self) -> None: ...

    def _run_job(self, query: Any, msg: p.CmdMsg) -> None:
        try:
            if isinstance(msg, p.CONTROLLED):
                self.lease.check(msg.client, msg.epoch)
                c, e, s = self._last_cmd
                if (c, e) == (msg.client, msg.epoch) and msg.seq <= s:
                    raise p.LeaseLostError(f"{self.name}: command {msg.seq} arrived after "
                                           f"command {s}: refused (never replayed)")
                self._last_cmd = (msg.client, msg.epoch, msg.seq)
            result = self._command(msg)
            self._reply(query, {"ok": True, "result": result})
        except ArmError as exc:
            self._reply_error(query, exc)
        except KeyboardInterrupt:  # Ctrl-C or SIGTERM on the server: tell the client, then stop
            self._reply_error(query, MoveInterrupted(f"{self.name}: the server is stopping",
                                                     hint=""))
            raise
        except Exception as exc:  # a bug: the client gets a line, the server keeps serving
            self.say("internal error:\n" + traceback.format_exc())
            self._reply_error(query, p.RemoteError(f"{self.name}: internal server error: "
                                                   f"{type(exc).__name__}: {exc}"))

    def _command(self, msg: p.CmdMsg) -> dict[str, Any]:
        arm = self.arm
        if isinstance(msg, p.Read):
            self._read()
            return {"joints": dict(zip(arm.names, self._q or [], strict=True)),
                    "tip": [float(v) for v in arm.tip(self._q_array())],
                    "read_t": self._read_t}
        if isinstance(msg, p.FollowStart):
            return self._follow_start(msg)
        if isinstance(msg, p.FollowEnd):
            if self._follow is not None and self._follow_owner == (msg.client, msg.epoch):
                self._end_follow("ended by its client")
            return {"ended": True}
        if self._follow is not None:
            raise UsageError(f"{self.name} is following a stream: end it before other moves",
                             hint="leave the follow() block, or stop")
        if isinstance(msg, p.Torque):
            arm.set_torque(msg.on)
            return {"torque": msg.on}
        arm.require_calibrated()  # before planning, as the CLI does; nothing written
        if isinstance(msg, p.Grasp):
            return self._grasp(msg)
        if isinstance(msg, p.Gripper):
            plan = arm.plan_gripper(msg.fraction)

            release(arm)
            return self._execute(plan, msg)
        plan = self._plan(msg)
        if getattr(msg, "plan_only", False):
            return {"plan": self._plan_data(plan)}
        return self._execute(plan, msg)

    def _plan(self, msg: p.CmdMsg) -> Plan:
        arm = self.arm
        if isinstance(msg, p.MoveTo):
            return arm.plan_move_to(msg.target, pitch=msg.pitch, elbow=msg.elbow,
                                    path=msg.path, speed=msg.speed, duration=msg.duration)
        if isinstance(msg, p.MoveJoints):
            for n in msg.targets:
                arm.joints.index(n)
            return arm.plan_move_joints(msg.targets, duration=msg.duration)
        if isinstance(msg, p.Jog):
            arm.joints.index(msg.joint)
            return arm.plan_jog(msg.joint, msg.delta)
        assert isinstance(msg, p.Home)
        return arm.plan_home()

    def _plan_data(self, plan: Plan) -> dict[str, Any]:
        return report.plan_data(self.arm, plan)

    @contextlib.contextmanager
    def _stepping(self, on_step: Callable[[int, Any], None], why: list[str],
                  what: str) -> Iterator[None]:
        """Run a move or a grasp with ``on_step`` as the Arm's step hook: a stop that the hook
        raised (``why`` says why) is said and rephrased with its reason; after it, whatever
        happened, the hook is removed, the state read and published, and no move is in
        progress."""
        arm = self.arm
        arm.on_step = on_step
        try:
            yield
        except MoveInterrupted as exc:
            if not why:
                raise  # a signal on the server itself
            self.say(f"{what} held: {why[0]}")
            raise rephrased(exc, f"{why[0]}: {exc.message}") from None
        finally:
            arm.on_step = None
            self._moving = None
            with contextlib.suppress(ArmError):
                self._read()
            self.publish()

    def _execute(self, plan: Plan, msg: p.CmdMsg) -> dict[str, Any]:
        """``Arm.execute`` with a step hook that publishes the state and stops the move (the
        arm holding, as on Ctrl-C) on a stop request or a silent controller."""
        arm = self.arm
        why: list[str] = []
        check = self._stop_check(msg, why, "a move")
        total = max(plan.path.steps - 1, 1)
        self._moving = {"kind": plan.kind, "steps": total, "step": 0,
                        "duration_s": float(plan.path.duration), "client": msg.client,
                        "goal": dict(zip(arm.names, [float(v) for v in plan.goal],
                                         strict=True))}
        ids = list(plan.ids)

        def on_step(k: int, q: Any) -> None:
            assert self._moving is not None
            self._moving["step"] = k
            self._goals = {sid: int(t) for sid, t in zip(ids, plan.ticks[k], strict=True)}
            check()
            with contextlib.suppress(ArmError):
                self._read()
            self.publish()

        data = self._plan_data(plan)
        with self._stepping(on_step, why, "move"):
            result = arm.execute(plan)
        final_tip = arm.tip(result.final)
        data.update(arrived=result.arrived, sent=result.steps_sent,
                    final_deg={n: round(math.degrees(v), 3)
                               for n, v in zip(arm.names, result.final, strict=True)},
                    final_tip_mm=[round(v * 1000, 3) for v in final_tip])
        return data

    def _stop_check(self, msg: p.CmdMsg, why: list[str], what: str) -> Callable[[], None]:
        """For the step hook of a move or a grasp: raise ``RemoteStop`` (the arm holds, as on
        Ctrl-C) on a stop request since the command began, or when its client has been silent
        for longer than ``hold_after`` (its lease then ends); ``why`` gets the reason."""
        stops = self._stops

        def check() -> None:
            if self._stops != stops:
                why.append("stopped by a stop request")
                raise RemoteStop()
            silent = self.lease.silent_for(msg.client, msg.epoch)
            if silent > self.hold_after:
                why.append(f"{msg.client} went silent for {silent:.3f} s (limit "
                           f"{self.hold_after:.3f} s)" if math.isfinite(silent)
                           else f"the lease of {msg.client} ended")
                self.holds.append({"t": self.clock(), "silent_s": silent, "what": what})
                self.lease.end(f"{msg.client} went silent during {what}")
                raise RemoteStop()

        return check

    def _grasp(self, msg: p.Grasp) -> dict[str, Any]:
        """``Arm.grasp`` with the same step hook as a move: a stop request (from any client)
        or a silent controller ends the close at the next control step, the jaw holding where
        it was read (``armctl.arm.grasp``); the state goes out every step."""

        arm = self.arm
        why: list[str] = []
        check = self._stop_check(msg, why, "a grasp")
        g = arm.config.gripper
        gi = None if g is None else arm.names.index(g.name)

        def on_step(k: int, q: Any) -> None:
            if g is not None and gi is not None:
                with contextlib.suppress(ArmError):
                    tick = int(arm.joints.to_ticks(q)[gi])
                    self._goals = {**self._goals, g.servo_id: tick}
            check()
            with contextlib.suppress(ArmError):
                self._read()
            self.publish()

        with self._stepping(on_step, why, "grasp"):
            return {"grasp": dataclasses.asdict(arm.grasp(msg.force))}

    def _follow_start(self, msg: p.FollowStart) -> dict[str, Any]:
        if self._follow is not None:
            if self._follow_owner == (msg.client, msg.epoch):
                return {"following": True}
            raise p.ControlHeldError(f"{self.name} already follows another stream")
        f = self.arm.follow(thread=False, saturate=msg.saturate)
        f.start()
        self._follow = f
        self._follow_owner = (msg.client, msg.epoch)
        self._follow_stops = self._stops
        with self._lock:
            self._target = None
        self._stream = {"active": True, "client": msg.client, "epoch": msg.epoch, "seq": -1,
                        "error": None, "error_seq": -1, "ended": None, "held": [],
                        "workspace_hold": None}
        self._goals = dict(f.last_goals)
        return {"following": True, "hz": 1.0 / self.period, "hold_after_s": self.hold_after}
