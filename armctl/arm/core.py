"""The arm: config + kinematics + joints + bus, moving where it is told, safely.

Every move follows the same four steps, and nothing reaches the wire before step 3:

1. read where the servos actually are (never start from a stale goal);
2. plan the whole time-parameterised path (straight tip line or joint space), bounded by every
   joint's speed and acceleration limits and sampled at the control rate;
3. check every sample against every joint's range and the per-step cap, and convert it to ticks;
4. stream it, one sync write per control period, reading positions back as it goes, then wait for
   the servos to report arrival within a tolerance.

Ctrl-C stops commanding at once and leaves the arm holding where it is; a servo that stops
answering stops the move and is named.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import signal
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path as FsPath
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np

# the connect module, not its names: the bus factory is looked up at each call, so a caller (a
# test, a tool) that puts its own ``connect.make_bus`` in place is used here too
from armctl.arm import connect
from armctl.arm import demo_state as demo_state
from armctl.arm.follow import Follow
from armctl.arm.grasp import grasp, release
from armctl.arm.watch import TORQUE_CHECK_EVERY, Watch, WatchStop  # noqa: F401 (re-exported)
from armctl.calibration.gate import require_calibrated
from armctl.config.loader import ArmConfig as _Cfg
from armctl.config.resolve import resolve_config
from armctl.errors import (
    ArmError,
    BusError,
    MotionError,
    MoveInterrupted,
    rephrased,
)
from armctl.interrupts import Interrupted, shielded
from armctl.plan import motion as motion
from armctl.plan.model import ArmModel
from armctl.plan.planner import MoveResult, Plan, Planner

if TYPE_CHECKING:
    from armctl.arm.connect import StartPose
    from armctl.arm.grasp import GraspResult
    from armctl.bus.base import Bus
    from armctl.choices import Elbow, PathShape
    from armctl.clock import Clock
    from armctl.config.loader import ArmConfig
    from armctl.kinematics.protocol import KinematicModel
    from armctl.plan.joints import JointMap

log = logging.getLogger(__name__)

__all__ = ["Arm", "MoveResult", "Plan"]


class Arm:
    """An arm on a bus. Use ``Arm.from_config(...)`` as a context manager.

    Its numbers are an ``ArmModel`` (``arm.model``), built once from the config; its moves are
    planned by a ``Planner`` (``arm.planner``) from the pose read off the servos, then streamed
    here. The planning methods below read that pose and hand it to the planner.
    """

    def __init__(
        self,
        config: ArmConfig,
        bus: Bus,
        *,
        clock: Clock | None = None,
        simulated: bool = False,
    ) -> None:
        self.config = config
        self.bus = bus
        self.simulated = simulated
        self._remember: Callable[[], None] | None = None  # the demo arm's pose, kept on close
        self.clock: Clock = clock or bus.clock
        self.model = ArmModel.from_config(config)
        self.planner = Planner(self.model)
        # the model's numbers, under the names every user of an arm knows (the same objects)
        self.joints: JointMap = self.model.joints
        self.names = self.model.names
        self.kinematics: KinematicModel = self.model.kinematics
        self.vmax, self.amax, self.dt = self.model.vmax, self.model.amax, self.model.dt
        self.on_step: Callable[[int, np.ndarray], None] | None = None
        self._moved = False
        self._last_goal: np.ndarray | None = None
        self._profiled = False
        self._interrupted = False
        self._open = False
        # the gripper's goal while it holds a grasp (armctl.arm.grasp): moves keep it, not the
        # plan's
        self.grasp_hold: dict[int, int] | None = None
        self.physics: Any = None  # the PhysicalWorld behind a simulated bus (--physics), if any
        self.watch = Watch(self)  # servo health, read in every move and hold (armctl.arm.watch)
        #: a dry run's starting pose and where it came from (the real arm, or assumed)
        self.start_pose: StartPose | None = None
        # the calibration gate: a config marked needs_calibration moves only with this set
        # (--allow-uncalibrated) or as a dry run (``preview``: nothing real moves)
        self.allow_uncalibrated = False
        self.preview = False

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_config(
        cls,
        config: ArmConfig | str | FsPath | None = None,
        *,
        port: str | None = None,
        dry_run: bool = False,
        clock: Clock | None = None,
        trace: Callable[[str, bytes], None] | None = None,
        start: StartPose | None = None,
    ) -> Arm:
        """The arm a config describes; ``None`` is the built-in simulated demo arm.

        ``dry_run`` swaps the configured hardware for the simulated bus: same servos, limits
        and packets. With a port (``port`` or the config's) the real arm's pose is first read
        through a read-only bus and the simulation starts there; nothing is written to the real
        port (``armctl.connect.dry_run_start``; ``start`` gives that pose instead).
        """

        cfg = config if isinstance(config, _Cfg) else resolve_config(config)
        if dry_run and start is None:
            start = connect.dry_run_start(cfg, port, trace=trace)
        bus = connect.make_bus(cfg, port=port, simulate=dry_run, clock=clock, trace=trace,
                               start=start)
        arm = cls(cfg, bus, clock=clock, simulated=connect.is_simulated(cfg, dry_run))
        arm.start_pose = start
        arm.preview = dry_run
        if cfg.builtin and not dry_run:  # the demo arm stays where it was put, between runs
            arm._remember = lambda: demo_state.save(bus, cfg)
        return arm

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> Arm:
        self.bus.open()
        self._open = True
        try:
            self.check_servos()
        except BaseException:
            self.bus.close()
            self._open = False
            raise
        return self

    def check_servos(self) -> None:
        """Every configured servo answers, with the model the config names."""

        for j in self.config.joints:
            connect.check_joint_servo(self.bus, j)

    def close(self) -> None:
        if not self._open:
            return
        try:
            if self._moved:
                self._apply_exit_policy()
        finally:
            self._open = False
            self.bus.close()
            if self._remember is not None:
                self._remember()

    def _apply_exit_policy(self) -> None:
        policy = self.config.motion.on_exit
        if policy == "hold":
            return
        if policy == "rest-then-limp":
            if self._interrupted:
                return  # after Ctrl-C or a fault, moving again is wrong and dropping is worse
            try:
                self.home()  # not shielded: Ctrl-C stops this move too (and it holds)
            except ArmError as exc:
                log.warning("could not reach the rest pose before going limp: %s", exc)
                return  # holding is safer than dropping from an unknown pose
        # all servos limp, or none: never a signal half-way through
        with shielded(discard=self._interrupted):
            self.bus.set_torque(self.joints.ids, False)

    def __enter__(self) -> Arm:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is not None and issubclass(exc_type, (KeyboardInterrupt, MoveInterrupted)):
            self._interrupted = True
        if exc_type is not None and issubclass(exc_type, BusError):
            # the bus may be gone; do not try to command it again, just release the port
            self._open = False
            self.bus.close()
            return
        self.close()

    # ------------------------------------------------------------------ planning (from here)
    @property
    def dims(self) -> int:
        return self.model.dims

    def chain_angles(self, q: np.ndarray) -> np.ndarray:
        return self.model.chain_angles(q)

    def _here(self, start: np.ndarray | None) -> np.ndarray:
        return self.read_vector() if start is None else np.asarray(start, float)

    def tip(self, q: np.ndarray | None = None) -> np.ndarray:
        """Tip position (m) for the full joint vector ``q`` (default: read the servos)."""
        return self.planner.tip(self._here(q))

    def solve(self, target: Sequence[float] | np.ndarray, current: np.ndarray | None = None,
              *, pitch: float | None = None, elbow: Elbow = "nearest",
              track: bool = False) -> np.ndarray:
        """IK for the tip (``Planner.solve``); nothing is read."""
        return self.planner.solve(target, current, pitch=pitch, elbow=elbow, track=track)

    def plan_move_to(self, target: Sequence[float] | np.ndarray, *, pitch: float | None = None,
                     elbow: Elbow = "nearest", path: PathShape = "line",
                     speed: float | None = None, duration: float | None = None,
                     start: np.ndarray | None = None) -> Plan:
        """A tip move from ``start`` (default: where the servos are, read once the arguments
        are checked); ``Planner.plan_move_to``."""
        self.planner.move_target(target, elbow=elbow, path=path, speed=speed, duration=duration)
        return self.planner.plan_move_to(target, start=self._here(start), pitch=pitch,
                                         elbow=elbow, path=path, speed=speed, duration=duration)

    def plan_move_joints(self, targets: Mapping[str, float], *, duration: float | None = None,
                         start: np.ndarray | None = None) -> Plan:
        return self.planner.plan_move_joints(targets, start=self._here(start), duration=duration)

    def plan_jog(self, joint: str, delta: float, *, start: np.ndarray | None = None) -> Plan:
        """One joint by ``delta``, from the last move's goal if the servo settled near it."""
        return self.planner.plan_jog(joint, delta, start=self._here(start),
                                     last_goal=self._last_goal)

    def plan_home(self) -> Plan:
        return self.home_plan_from(None)

    def home_plan_from(self, start: np.ndarray | None) -> Plan:
        return self.planner.plan_home(start=self._here(start))

    def plan_gripper(self, fraction: float) -> Plan:
        targets = self.planner.gripper_target(fraction)  # checked before anything is read
        return self.planner.plan_move_joints(targets, start=self.read_vector())

    def check_workspace(self, mp: motion.Path) -> None:
        self.planner.check_workspace(mp)

    def check_posture_workspace(self, q: np.ndarray, where: str) -> None:
        self.planner.check_posture_workspace(q, where)

    # ------------------------------------------------------------------ reading
    def read_vector(self) -> np.ndarray:
        ticks = self.bus.read_positions(list(self.joints.ids))
        return self.joints.angles_from_dict(ticks)

    def read_joints(self) -> dict[str, float]:
        """Present angle of every joint, radians."""
        q = self.read_vector()
        return {n: float(v) for n, v in zip(self.names, q, strict=True)}

    def read_pose(self) -> np.ndarray:
        return self.tip()

    # ------------------------------------------------------------------ executing
    def require_calibrated(self) -> None:
        """The calibration gate (``armctl.calibration.gate``): refuse to move an arm whose config
        says it needs calibrating.

        Its zero ticks, directions and ranges are nominal, so every angle (and every range
        check built on them) may be wrong: a move could go anywhere. A dry run (nothing real
        moves) and an explicit ``allow_uncalibrated`` pass; reading never needs this.
        """
        require_calibrated(self.config, "refusing to move it",
                           allowed=self.allow_uncalibrated or self.preview)

    def execute(self, plan: Plan, *, wait: bool = True) -> MoveResult:
        """Stream a checked plan. Starts only if the arm is still where the plan starts."""
        self.require_calibrated()
        self._last_goal = None  # until this move has arrived
        q_now = self.read_vector()
        hold = self.joints.hold_ticks(q_now)  # refuses a servo resting well outside its range
        drift = np.abs(q_now - plan.start)
        allowed = min(self.config.motion.arrival_tolerance, self.config.motion.max_step)
        if np.any(drift > allowed):
            j = int(np.argmax(drift))
            raise MotionError(
                f"joint {self.names[j]!r} moved {math.degrees(drift[j]):.1f} deg since the move "
                "was planned",
                hint="plan again from the present position",
            )
        # the first step is taken from where the servos are now, not where the plan began
        motion.check_steps(plan.path, self.config.motion.max_step, start=q_now,
                           names=self.names)
        if plan.path.steps < 2:
            return MoveResult(plan, q_now, 0, True, ["already there"])
        plan = self._keep_grasp(plan)
        hold.update(self.grasp_hold or {})
        ids = list(self.joints.ids)
        sent = 0
        try:
            self.bus.check_voltages(ids)  # a servo outside its rated supply range: no motion
            # Hold exactly where the servos are, then make sure torque is on: the first real
            # step is then at most one control period away from the present position.
            self.take_control(hold)
            self.watch.reset(plan.path.steps - 1)
            if self.bus.telemetry is not None:  # the path, for a view following this process
                self.bus.telemetry.note_plan(ids, plan.ticks)
            t0 = self.clock.now()
            for k in range(1, plan.path.steps):
                delay = t0 + float(plan.path.times[k]) - self.clock.now()
                self.clock.sleep(delay)
                goals = {sid: int(t) for sid, t in zip(ids, plan.ticks[k], strict=True)}
                self.bus.write_goals(goals)
                sent += 1
                if self.on_step is not None:
                    self.on_step(k, plan.path.angles[k])
                # read back every step: a servo that stopped answering stops the move here;
                # then the one periodic read (the torque check every TORQUE_CHECK_EVERY steps,
                # before the next goal, which on a Feetech servo would switch torque back on
                # and hide the loss; or a health read): armctl.arm.watch
                self.watch.cycle(goals, self.bus.read_positions(ids))
        except WatchStop:
            self._interrupted = True  # a stall or an overheating servo: the arm holds
            raise
        except KeyboardInterrupt as stop:
            self._interrupted = True
            with shielded():  # a second Ctrl-C (or a SIGTERM) must not skip the hold
                held = self.hold_here()
            why = f" by {stop.args[0]}" if isinstance(stop, Interrupted) and \
                stop.signum != signal.SIGINT else ""
            raise MoveInterrupted(
                f"interrupted{why} after {sent} of {plan.path.steps - 1} steps; "
                f"the arm is holding at {held}",
                hint="",
            ) from None
        except BusError as exc:
            self._interrupted = True
            raise rephrased(
                exc,
                f"move stopped after {sent} of {plan.path.steps - 1} steps: {exc.message}; "
                "no further goals were sent",
            ) from None
        final, arrived = (self._wait_arrival(plan) if wait else (self.read_vector(), False))
        return MoveResult(plan, final, sent, arrived, list(plan.notes))

    def _keep_grasp(self, plan: Plan) -> Plan:
        """A held grasp keeps its goal (and so its force) through other joints' moves."""
        if not self.grasp_hold:
            return plan

        ticks = plan.ticks.copy()
        for sid, goal in self.grasp_hold.items():
            ticks[1:, plan.ids.index(sid)] = goal
        return dataclasses.replace(plan, ticks=ticks)

    def check_torque(self, ids: list[int], sent: int, total: int) -> None:
        """A servo whose torque went off behind our back (brown-out, reboot, the firmware's own
        protection) would keep receiving goals it ignores, and lunge towards the latest one
        if torque came back: stop the move, naming the joint."""
        limp = [sid for sid, on in self.bus.torque_states(ids).items() if not on]
        if limp:
            self._interrupted = True
            names = ", ".join(f"{self.names[ids.index(sid)]!r} (servo {sid})" for sid in limp)
            raise MotionError(
                f"move stopped after {sent} of {total} steps: {names} went limp (its torque "
                "switched off: a brown-out, a reboot or the servo's own overload protection); "
                "no further goals were sent",
                hint="check the power supply and the load, then `armctl status`",
            )

    def take_control(self, hold: Mapping[int, int], *, speed_caps: bool = True) -> None:
        """The one way anything starts moving this arm (a move, a stream, a grasp): torque on
        holding ``hold`` (servo id -> ticks, normally where the servos are: nothing moves), in
        the vendor's safe order; the arm marked as moved, so closing it applies the exit policy
        (``motion.on_exit``); and, unless ``speed_caps`` is false, the firmware's speed caps set
        once as a second guard under the planner."""
        self.bus.engage(dict(hold))
        self._moved = True
        if speed_caps:
            self._apply_profile()

    def mark_interrupted(self) -> None:
        """Ctrl-C (or a fault) ended what the arm was doing: from now on it holds its last
        goal, and closing it makes no exit move (no lunge towards a rest pose)."""
        self._interrupted = True

    def _apply_profile(self) -> None:
        """Firmware speed caps as a second guard under the planner (once per session).

        Each servo's own profile velocity (Dynamixel) or goal speed (Feetech) is set to 1.5x its
        joint's speed limit: the streamed path stays well inside it, so it never shapes a normal
        move, but a wrong goal (a bug, a corrupted packet) cannot make the horn spin at full
        speed. Models without the register are skipped.
        """
        if self._profiled:
            return
        ticks_per_s = 1.5 * self.vmax * self.joints.scale
        self.bus.cap_speed({sid: float(v) for sid, v in zip(self.joints.ids, ticks_per_s,
                                                             strict=True)})
        self._profiled = True

    def hold_here(self) -> str:
        """Stop where the arm is: read every joint and write that as the goal, so a stopped
        stream or move never leaves an old goal for the servos to lunge towards. Returns the
        pose held, in words, for the caller's message (or why it could not be read back)."""
        try:
            q = self.read_vector()
            self.bus.write_goals(self.joints.hold_ticks(q))
            pose = ", ".join(
                f"{n} {math.degrees(v):.1f}" for n, v in zip(self.names, q, strict=True)
            )
            return pose + " deg"
        except ArmError as exc:
            return f"its last goal (could not read back: {exc.message})"

    def _wait_arrival(self, plan: Plan) -> tuple[np.ndarray, bool]:
        """Wait until every servo reports the goal within the arrival tolerance (else raise,
        holding), then give them a moment (a few control periods) to settle onto it, so the
        readings returned, and the next command's start, are as exact as the servos get."""
        tol = np.maximum(self.config.motion.arrival_tolerance, 1.5 * self.joints.tick_step())
        fine = 1.5 * self.joints.tick_step()
        deadline = self.clock.now() + self.config.motion.arrival_timeout
        while True:
            q = self.read_vector()
            self.watch.cycle(arriving=True)  # health, and torque every few periods
            err = np.abs(q - plan.goal)
            if np.all(err <= tol):
                settle_until = self.clock.now() + 5 * self.dt
                while not np.all(err <= fine) and self.clock.now() < settle_until:
                    self.clock.sleep(self.dt)
                    q = self.read_vector()
                    err = np.abs(q - plan.goal)
                self._last_goal = plan.goal.copy()
                return q, True
            if self.clock.now() >= deadline:
                j = int(np.argmax(err / tol))
                raise MotionError(
                    f"joint {self.names[j]!r} did not arrive: at {math.degrees(q[j]):.1f} deg, "
                    f"goal {math.degrees(plan.goal[j]):.1f} deg after "
                    f"{self.config.motion.arrival_timeout:.1f} s; the arm is holding",
                    hint="check for an obstruction or a load too heavy for the servo",
                )
            self.clock.sleep(self.dt)

    # ------------------------------------------------------------------ verbs
    def move_to(self, target: Sequence[float] | np.ndarray, **kwargs: Any) -> MoveResult:
        return self.execute(self.plan_move_to(target, **kwargs))

    def move_joints(self, targets: Mapping[str, float], **kwargs: Any) -> MoveResult:
        return self.execute(self.plan_move_joints(targets, **kwargs))

    def jog(self, joint: str, delta: float) -> MoveResult:
        return self.execute(self.plan_jog(joint, delta))

    def home(self) -> MoveResult:
        return self.execute(self.plan_home())

    def gripper(self, fraction: float) -> MoveResult:
        """Move the gripper to an opening (0..1) at full force: a grasp's limit is released."""
        plan = self.plan_gripper(fraction)

        release(self)
        return self.execute(plan)

    def set_torque(self, on: bool) -> None:
        """Every joint's torque on, holding exactly where it is (a servo would drive to its
        old goal register otherwise; one resting well outside its range is refused), or off:
        limp, all servos or none (``armctl torque`` on a configured arm; a served arm's
        ``torque`` command)."""
        if on:
            self.bus.engage(self.joints.hold_ticks(self.read_vector()))
            return
        with shielded(discard=self._interrupted):
            self.bus.set_torque(self.joints.ids, False)

    def hold(self, seconds: float) -> None:
        """Hold the present goals for ``seconds`` while the watch reads the servos' health (and
        acts on it: see armctl.arm.watch)."""
        end = self.clock.now() + seconds
        self.watch.reset()
        while (left := end - self.clock.now()) > 0:
            self.clock.sleep(min(left, self.watch.period))
            self.watch.cycle()

    def grasp(self, force: float | None = None) -> GraspResult:
        """Close the gripper until it touches something, then hold at ``force`` percent of the
        servo's stall torque (default: the config's [gripper] force_pct). See armctl.grasp."""

        return grasp(self, force)

    def follow(self, **kwargs: Any) -> Follow:
        """Follow a stream of targets at any rate, within the limits, without posture flips:
        ``with arm.follow() as f: f.set_tip(xyz, pitch=...)`` (see ``armctl.arm.follow``)."""

        self.require_calibrated()  # a stream moves the arm like any other command
        return Follow(self, **kwargs)
