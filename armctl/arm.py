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

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl import motion
from armctl.errors import (
    ArmError,
    BusError,
    ConfigError,
    JointLimitError,
    MotionError,
    MoveInterrupted,
    UnknownModelError,
)
from armctl.joints import JointMap

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.clock import Clock
    from armctl.config import ArmConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Plan:
    """A fully checked move: what will be sent, step by step, before anything is sent."""

    names: tuple[str, ...]
    ids: tuple[int, ...]
    path: motion.Path  # all joints, in ``names`` order
    ticks: np.ndarray  # (steps, n) int goals; row 0 = the start
    kind: str  # "line" | "joint"
    target: np.ndarray | None = None  # Cartesian target (m), for tip moves
    notes: tuple[str, ...] = ()

    @property
    def start(self) -> np.ndarray:
        return self.path.angles[0]

    @property
    def goal(self) -> np.ndarray:
        return self.path.angles[-1]

    @property
    def goal_ticks(self) -> dict[int, int]:
        return {sid: int(t) for sid, t in zip(self.ids, self.ticks[-1], strict=True)}


@dataclass
class MoveResult:
    plan: Plan
    final: np.ndarray  # angles read back after arrival
    steps_sent: int
    arrived: bool
    notes: list[str] = field(default_factory=list)


def _rephrased(exc: ArmError, message: str) -> ArmError:
    """The same error (type, servo id, flags, hint) with a message that says more."""
    import copy

    new = copy.copy(exc)
    new.message = message
    new.args = (message,)
    return new


def name_the_joint(exc: JointLimitError, names: Sequence[str]) -> JointLimitError:
    """The kinematics core numbers joints (it knows no names); say the config's name instead."""
    joint = exc.joint
    if not (isinstance(joint, int) and 0 <= joint < len(names)):
        return exc
    name = names[joint]
    message = exc.message.replace(f"joint {joint} ", f"joint {name!r} ", 1)
    if message == exc.message:
        message = f"{exc.message} (joint {name!r})"
    return JointLimitError(message, joint=name, hint=exc.hint)


def kinematic_joint_names(cfg: ArmConfig) -> tuple[str, ...]:
    """The joints that place the tip, in kinematic order: yaw, the planar chain, wrist roll."""
    yaw = [j.name for j in cfg.joints if j.role == "yaw"]
    planar = [j.name for j in cfg.joints if j.role == "planar"]
    roll = [j.name for j in cfg.joints if j.role == "roll"]
    return tuple(yaw + planar + roll)


def build_kinematics(cfg: ArmConfig) -> Any:
    """The kinematic model of ``cfg`` (a ``PlanarChain`` or a ``YawArm``), limits included."""
    from armctl.kinematics import PlanarChain, YawArm

    names = kinematic_joint_names(cfg)
    limits = [(cfg.joint(n).min_rad, cfg.joint(n).max_rad) for n in names]
    if cfg.kind == "yaw":
        has_roll = any(j.role == "roll" for j in cfg.joints)
        return YawArm(list(cfg.segments), cfg.shoulder_height, limits, wrist_roll=has_roll)
    return PlanarChain(list(cfg.segments), limits)


class Arm:
    """An arm on a bus. Use ``Arm.from_config(...)`` as a context manager."""

    def __init__(
        self,
        config: ArmConfig,
        bus: Bus,
        *,
        clock: Clock | None = None,
        simulated: bool = False,
    ) -> None:
        from armctl.clock import RealClock

        self.config = config
        self.bus = bus
        self.simulated = simulated
        sim = getattr(bus, "sim", None)
        self.clock: Clock = clock or getattr(sim, "clock", None) or RealClock()
        self.joints = JointMap.from_config(config.joints)
        self.names = self.joints.names
        m = config.motion
        self.dt = 1.0 / m.control_hz
        self.vmax = np.array([j.max_speed or m.max_speed for j in config.joints])
        self.amax = np.array([j.max_accel or m.max_accel for j in config.joints])
        self._chain_names = kinematic_joint_names(config)
        self._chain_idx = np.array([self.names.index(n) for n in self._chain_names], dtype=int)
        self.kinematics: Any = build_kinematics(config)
        self.on_step: Callable[[int, np.ndarray], None] | None = None
        self._moved = False
        self._last_goal: np.ndarray | None = None
        self._profiled = False
        self._interrupted = False
        self._open = False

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
    ) -> Arm:
        """The arm a config describes; ``None`` is the built-in simulated demo arm.

        ``dry_run`` swaps the configured hardware for the simulated bus: same servos, limits
        and packets, nothing opened on a real port.
        """
        from armctl.config import ArmConfig as _Cfg
        from armctl.connect import is_simulated, make_bus, resolve_config

        cfg = config if isinstance(config, _Cfg) else resolve_config(config)
        bus = make_bus(cfg, port=port, simulate=dry_run, clock=clock, trace=trace)
        return cls(cfg, bus, clock=clock, simulated=is_simulated(cfg, dry_run))

    @property
    def dims(self) -> int:
        return 3 if self.config.kind == "yaw" else 2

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
        from armctl.bus.models import model_by_name

        for j in self.config.joints:
            try:
                number = self.bus.ping(j.servo_id)
            except BusError as exc:
                raise _rephrased(
                    exc, f"joint {j.name!r} (servo id {j.servo_id}) does not answer: {exc.message}"
                ) from None
            expected = model_by_name(j.model)
            if number != expected.model_number:
                raise UnknownModelError(
                    f"joint {j.name!r}: servo id {j.servo_id} is model number {number}, "
                    f"the config says {expected.name} ({expected.model_number})",
                    servo_id=j.servo_id,
                    hint="fix the config's model, or the servo's id",
                )

    def close(self) -> None:
        if not self._open:
            return
        try:
            if self._moved:
                self._apply_exit_policy()
        finally:
            self._open = False
            self.bus.close()

    def _apply_exit_policy(self) -> None:
        policy = self.config.motion.on_exit
        if policy == "hold":
            return
        if policy == "rest-then-limp":
            if self._interrupted:
                return  # after Ctrl-C or a fault, moving again is wrong and dropping is worse
            try:
                self.home()
            except ArmError as exc:
                log.warning("could not reach the rest pose before going limp: %s", exc)
                return  # holding is safer than dropping from an unknown pose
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

    # ------------------------------------------------------------------ reading
    def read_vector(self) -> np.ndarray:
        ticks = self.bus.read_positions(list(self.joints.ids))
        return self.joints.angles_from_dict(ticks)

    def read_joints(self) -> dict[str, float]:
        """Present angle of every joint, radians."""
        q = self.read_vector()
        return {n: float(v) for n, v in zip(self.names, q, strict=True)}

    def chain_angles(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(q, dtype=float)[self._chain_idx]

    def tip(self, q: np.ndarray | None = None) -> np.ndarray:
        """Tip position (m) for the full joint vector ``q`` (default: read the servos)."""
        if q is None:
            q = self.read_vector()
        return np.asarray(self.kinematics.fk(self.chain_angles(q)), dtype=float)

    def read_pose(self) -> np.ndarray:
        return self.tip()

    # ------------------------------------------------------------------ planning
    def solve(
        self,
        target: Sequence[float] | np.ndarray,
        current: np.ndarray | None = None,
        *,
        pitch: float | None = None,
        elbow: str = "nearest",
    ) -> np.ndarray:
        """IK for the tip, as a full joint vector (non-chain joints keep ``current``)."""
        p = self._target(target)
        base = np.zeros(len(self.names)) if current is None else np.asarray(current, float)
        chain_cur = self.chain_angles(base) if current is not None else None
        q_chain = self._ik(p, chain_cur, pitch=pitch, elbow=elbow)
        out = base.copy()
        out[self._chain_idx] = q_chain
        return out

    def _ik(
        self, p: np.ndarray, current: np.ndarray | None, *, pitch: float | None, elbow: str
    ) -> np.ndarray:
        try:
            q = self.kinematics.ik(p, current, pitch=pitch, elbow=elbow)
        except JointLimitError as exc:
            raise name_the_joint(exc, self._chain_names) from None
        return np.asarray(q, dtype=float)

    def _target(self, target: Sequence[float] | np.ndarray) -> np.ndarray:
        from armctl.errors import UnreachableError

        p = np.asarray(target, dtype=float).reshape(-1)
        if p.shape != (self.dims,):
            raise UnreachableError(
                f"target needs {self.dims} coordinates for this {self.config.kind} arm, "
                f"got {p.shape[0]}",
                hint="give x y for a planar arm, x y z for a yaw arm",
            )
        if not np.all(np.isfinite(p)):
            raise UnreachableError("target is not a finite number", hint="give real coordinates")
        return p

    def plan_move_to(
        self,
        target: Sequence[float] | np.ndarray,
        *,
        pitch: float | None = None,
        elbow: str = "nearest",
        path: str = "line",
        speed: float | None = None,
        duration: float | None = None,
        start: np.ndarray | None = None,
    ) -> Plan:
        """Plan a tip move to ``target`` (m); ``speed`` is the tip's top speed (m/s)."""
        if path not in ("line", "joint"):
            raise ConfigError(f"unknown path shape {path!r}", hint="use 'line' or 'joint'")
        if elbow not in ("nearest", "up", "down"):
            raise ConfigError(f"unknown elbow choice {elbow!r}", hint="use up, down or nearest")
        if speed is not None and not (math.isfinite(speed) and speed > 0):
            raise MotionError("speed must be a positive number")
        if duration is not None and not (math.isfinite(duration) and duration > 0):
            raise MotionError("duration must be a positive number of seconds")
        p1 = self._target(target)
        q0 = self.read_vector() if start is None else np.asarray(start, float)
        q_goal = self.solve(p1, q0, pitch=pitch, elbow=elbow)
        notes: list[str] = []
        kind = path
        if path == "line":
            q_near = self.solve(p1, q0, pitch=pitch, elbow="nearest")
            if elbow != "nearest" and not np.allclose(q_near, q_goal, atol=1e-6):
                notes.append(f"elbow {elbow} differs from the present posture: joint-space path")
                kind = "joint"
        if kind == "line":
            idx = self._chain_idx
            p0 = self.tip(q0)
            pitch_at = self._pitch_schedule(q0, q_goal, p0, p1, pitch)

            def solve_step(p: np.ndarray, prev: np.ndarray) -> np.ndarray:
                full = q0.copy()
                full[idx] = self._ik(p, prev[idx], pitch=pitch_at(p), elbow="nearest")
                return full

            mp = motion.plan_line_move(
                q0,
                p0,
                p1,
                solve_step,
                self.vmax,
                self.amax,
                self.dt,
                tip_speed=speed or self.config.motion.tip_speed,
                duration=duration,
            )
        else:
            mp = motion.plan_joint_move(q0, q_goal, self.vmax, self.amax, self.dt, duration)
            mp = motion.Path(
                times=mp.times,
                angles=mp.angles,
                tips=np.array([self.tip(q) for q in mp.angles]),
            )
        return self._finish_plan(mp, kind, p1, notes)

    def _pitch_schedule(
        self,
        q0: np.ndarray,
        q_goal: np.ndarray,
        p0: np.ndarray,
        p1: np.ndarray,
        pitch: float | None,
    ) -> Callable[[np.ndarray], float | None]:
        """Tool pitch along a straight tip line, for arms with a redundant planar joint.

        The tool's orientation is interpolated with its position (the usual Cartesian move),
        from the present pitch to the goal's, and every sample is solved exactly for that
        pitch: the posture then changes smoothly, where a free "nearest" choice per sample can
        wobble. Arms without a redundant joint get ``None`` (no pitch).
        """
        planar = [self.names.index(j.name) for j in self.config.joints if j.role == "planar"]
        if len(planar) < 3:
            return lambda p: pitch
        start = float(np.sum(q0[planar]))
        end = float(np.sum(q_goal[planar])) if pitch is None else pitch
        # the shorter way round
        end = start + math.remainder(end - start, 2 * math.pi)
        span = float(np.linalg.norm(p1 - p0))

        def at(p: np.ndarray) -> float:
            s = 1.0 if span < 1e-12 else min(1.0, float(np.linalg.norm(p - p0)) / span)
            return start + s * (end - start)

        return at

    def plan_move_joints(
        self,
        targets: Mapping[str, float],
        *,
        duration: float | None = None,
        start: np.ndarray | None = None,
    ) -> Plan:
        """Plan a joint-space move; joints not named stay where they are."""
        q0 = self.read_vector() if start is None else np.asarray(start, float)
        q1 = q0.copy()
        for name, value in targets.items():
            v = float(value)
            if not math.isfinite(v):
                raise JointLimitError(f"joint {name!r}: angle is not a finite number", joint=name)
            q1[self.joints.index(name)] = v
        self.joints.check(q1[None, :])
        mp = motion.plan_joint_move(q0, q1, self.vmax, self.amax, self.dt, duration)
        tips = np.array([self.tip(q) for q in mp.angles])
        return self._finish_plan(motion.Path(mp.times, mp.angles, tips), "joint", None, [])

    def plan_jog(self, joint: str, delta: float, *, start: np.ndarray | None = None) -> Plan:
        """Turn one joint by ``delta`` from where it is.

        "Where it is" is the goal of the previous move when the servo sits within the arrival
        tolerance of it (a servo settles a tick or two short), so repeated jogs add up exactly
        instead of accumulating that shortfall; otherwise (moved by hand, never commanded) it is
        the present reading. The path itself always starts at the present reading.
        """
        q0 = self.read_vector() if start is None else np.asarray(start, float)
        i = self.joints.index(joint)
        base = float(q0[i])
        if (
            self._last_goal is not None
            and abs(self._last_goal[i] - base) <= self.config.motion.arrival_tolerance
        ):
            base = float(self._last_goal[i])
        return self.plan_move_joints({joint: base + delta}, start=q0)

    def _finish_plan(
        self, mp: motion.Path, kind: str, target: np.ndarray | None, notes: list[str]
    ) -> Plan:
        # Rows after the first are what will be sent: each must be in range. Row 0 is where the
        # servos are: a joint resting a tick or two outside its range may be moved back in.
        self.joints.hold_ticks(mp.angles[0])
        sent = mp.angles[1:] if mp.steps > 1 else mp.angles[:0]
        if len(sent):
            self.joints.check(sent)
        motion.check_steps(mp, self.config.motion.max_step, names=self.names)
        ticks = np.vstack(
            [
                np.rint(
                    self.joints.zero + self.joints.sign * self.joints.scale * mp.angles[:1]
                ).astype(np.int64),
                self.joints.to_ticks(sent) if len(sent) else np.zeros((0, len(self.names)), int),
            ]
        )
        return Plan(
            names=self.names,
            ids=self.joints.ids,
            path=mp,
            ticks=ticks,
            kind=kind,
            target=target,
            notes=tuple(notes),
        )

    # ------------------------------------------------------------------ executing
    def execute(self, plan: Plan, *, wait: bool = True) -> MoveResult:
        """Stream a checked plan. Starts only if the arm is still where the plan starts."""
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
        ids = list(self.joints.ids)
        sent = 0
        try:
            # Hold exactly where the servos are, then make sure torque is on: the first real
            # step is then at most one control period away from the present position.
            self._engage(hold)
            self._moved = True
            self._apply_profile()
            t0 = self.clock.now()
            for k in range(1, plan.path.steps):
                delay = t0 + float(plan.path.times[k]) - self.clock.now()
                self.clock.sleep(delay)
                goals = {sid: int(t) for sid, t in zip(ids, plan.ticks[k], strict=True)}
                self.bus.write_goals(goals)
                sent += 1
                if self.on_step is not None:
                    self.on_step(k, plan.path.angles[k])
                # read back every step: a servo that stopped answering stops the move here
                self.bus.read_positions(ids)
        except KeyboardInterrupt:
            self._interrupted = True
            held = self._hold_here()
            raise MoveInterrupted(
                f"interrupted after {sent} of {plan.path.steps - 1} steps; "
                f"the arm is holding at {held}",
                hint="",
            ) from None
        except BusError as exc:
            self._interrupted = True
            raise _rephrased(
                exc,
                f"move stopped after {sent} of {plan.path.steps - 1} steps: {exc.message}; "
                "no further goals were sent",
            ) from None
        final, arrived = (self._wait_arrival(plan) if wait else (self.read_vector(), False))
        return MoveResult(plan, final, sent, arrived, list(plan.notes))

    def _engage(self, hold: dict[int, int]) -> None:
        """Torque on, holding exactly ``hold``, in the order that never moves a horn (the
        order is the backend's: it differs between Dynamixel and Feetech firmware)."""
        self.bus.engage(hold)

    def _apply_profile(self) -> None:
        """Firmware speed caps as a second guard under the planner (once per session).

        Each servo's own profile velocity (Dynamixel) or goal speed (Feetech) is set to 1.5x its
        joint's speed limit: the streamed path stays well inside it, so it never shapes a normal
        move, but a wrong goal (a bug, a corrupted packet) cannot make the horn spin at full
        speed. Models without the register are skipped.
        """
        if self._profiled:
            return
        from armctl.bus.models import model_by_name

        for j, jc in enumerate(self.config.joints):
            model = model_by_name(jc.model)
            unit = model.velocity_unit
            reg = model.registers.get("profile_velocity")
            if not unit or reg is None:
                continue
            raw = math.ceil(1.5 * self.vmax[j] * float(self.joints.scale[j]) / unit)
            lo, hi = reg.bounds()
            self.bus.set_profile([jc.servo_id], int(min(max(raw, max(lo, 1)), hi)), None)
        self._profiled = True

    def _hold_here(self) -> str:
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

    def plan_home(self) -> Plan:
        rest = self.config.motion.rest_pose
        return self.plan_move_joints({n: rest.get(n, 0.0) for n in self.names})

    def home(self) -> MoveResult:
        return self.execute(self.plan_home())

    def plan_gripper(self, fraction: float) -> Plan:
        g = self.config.gripper
        if g is None:
            raise ConfigError(f"arm {self.config.name!r} has no gripper joint")
        if not (math.isfinite(fraction) and 0.0 <= fraction <= 1.0):
            raise JointLimitError("gripper opening must be 0..100 %", joint=g.name)
        assert g.open_rad is not None and g.closed_rad is not None
        angle = g.closed_rad + fraction * (g.open_rad - g.closed_rad)
        return self.plan_move_joints({g.name: angle})

    def gripper(self, fraction: float) -> MoveResult:
        return self.execute(self.plan_gripper(fraction))
