"""Planning an arm's moves: IK for the tip, time-parameterised paths, and the checks that make a
plan safe to send (every sample in range, every step under the cap), all before any byte is
written. ``Planner`` works on numbers only (an ``ArmModel``) and on the start pose it is given;
``Arm`` (``armctl.arm.core``) reads that pose from the servos and executes what is planned here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from armctl.choices import ELBOWS, PATHS, Elbow, PathShape, PlanKind
from armctl.errors import (
    ConfigError,
    JointLimitError,
    KinematicsError,
    MotionError,
    UnreachableError,
    WorkspaceError,
    rephrased,
)
from armctl.plan import motion as motion
from armctl.plan.pitch import pitch_within_limits
from armctl.plan.workspace import check

if TYPE_CHECKING:
    from armctl.plan.model import ArmModel


@dataclass(frozen=True)
class Plan:
    """A fully checked move: what will be sent, step by step, before anything is sent."""

    names: tuple[str, ...]
    ids: tuple[int, ...]
    path: motion.Path  # all joints, in ``names`` order
    ticks: np.ndarray  # (steps, n) int goals; row 0 = the start
    kind: PlanKind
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


class Planner:
    """Plans an arm's moves from its numbers (``ArmModel``) and a start pose; sends nothing,
    reads nothing. ``Arm`` has one (``arm.planner``) and gives it the pose it reads."""

    def __init__(self, model: ArmModel) -> None:
        self.model = model
        self.joints = model.joints
        self.names = model.names
        self.kinematics = model.kinematics

    @property
    def dims(self) -> int:
        return self.model.dims

    def tip(self, q: np.ndarray) -> np.ndarray:
        """Tip position (m) for the full joint vector ``q``."""
        return np.asarray(self.kinematics.fk(self.model.chain_angles(q)), dtype=float)

    # ------------------------------------------------------------------ IK
    def solve(
        self,
        target: Sequence[float] | np.ndarray,
        current: np.ndarray | None = None,
        *,
        pitch: float | None = None,
        elbow: Elbow = "nearest",
        track: bool = False,
    ) -> np.ndarray:
        """IK for the tip, as a full joint vector (non-chain joints keep ``current``).
        ``track``: ``current`` is the last solution of a stream of nearby targets; the model's
        tracking solver (``ik_track``) is used for it."""
        p = self._target(target)
        base = np.zeros(len(self.names)) if current is None else np.asarray(current, float)
        chain_cur = self.model.chain_angles(base) if current is not None else None
        q_chain = self._ik(p, chain_cur, pitch=pitch, elbow=elbow, track=track)
        out = base.copy()
        out[self.model.chain_idx] = q_chain
        return out

    def _ik(
        self, p: np.ndarray, current: np.ndarray | None, *, pitch: float | None, elbow: Elbow,
        track: bool = False,
    ) -> np.ndarray:
        try:
            if track and current is not None:
                q = self.kinematics.ik_track(p, current, pitch=pitch, elbow=elbow)
            else:
                q = self.kinematics.ik(p, current, pitch=pitch, elbow=elbow)
        except JointLimitError as exc:
            raise name_the_joint(exc, self.model.chain_names) from None
        return np.asarray(q, dtype=float)

    def _target(self, target: Sequence[float] | np.ndarray) -> np.ndarray:
        p = np.asarray(target, dtype=float).reshape(-1)
        if p.shape != (self.dims,):
            raise UnreachableError(
                f"target needs {self.dims} coordinates for this {self.model.kind} arm, "
                f"got {p.shape[0]}",
                hint="give x y for a planar arm, x y z for a yaw arm",
            )
        if not np.all(np.isfinite(p)):
            raise UnreachableError("target is not a finite number", hint="give real coordinates")
        return p

    # ------------------------------------------------------------------ tip moves
    def plan_move_to(
        self,
        target: Sequence[float] | np.ndarray,
        *,
        start: np.ndarray,
        pitch: float | None = None,
        elbow: Elbow = "nearest",
        path: PathShape = "line",
        speed: float | None = None,
        duration: float | None = None,
    ) -> Plan:
        """Plan a tip move from ``start`` (every joint, rad) to ``target`` (m); ``speed`` is the
        tip's top speed (m/s)."""
        m = self.model
        p1 = self.move_target(target, elbow=elbow, path=path, speed=speed, duration=duration)
        q0 = np.asarray(start, float)
        self.joints.check_present(q0)  # before any planning
        q_goal = self.solve(p1, q0, pitch=pitch, elbow=elbow)
        self.check_posture_workspace(q_goal, "at the target")
        notes: list[str] = []
        kind: PathShape = path
        if path == "line" and elbow != "nearest":
            q_near = self.solve(p1, q0, pitch=pitch, elbow="nearest")
            if not np.allclose(q_near, q_goal, atol=1e-6):
                notes.append(f"elbow {elbow} differs from the present posture: joint-space path")
                kind = "joint"
        if kind == "line":
            idx = m.chain_idx
            p0 = self.tip(q0)
            pitch_at = self._pitch_schedule(q0, q_goal, p0, p1, pitch)

            def line(at: Callable[[np.ndarray], float | None]) -> motion.Path:
                def solve_step(p: np.ndarray, prev: np.ndarray) -> np.ndarray:
                    full = q0.copy()
                    full[idx] = self._ik(p, prev[idx], pitch=at(p), elbow="nearest")
                    return full

                return motion.plan_line_move(
                    q0, p0, p1, solve_step, m.vmax, m.amax, m.dt,
                    tip_speed=speed or m.motion.tip_speed, duration=duration,
                    solve_many=self._line_solver(q0, q_goal, p0, p1, at),
                    max_duration=m.motion.max_move_s,
                )

            try:
                mp = line(pitch_at)
            except KinematicsError:
                # a start on a stop (the rest pose): the linear pitch schedule can ask a joint
                # to go past it; the tool pitch is free along the way, so take the pitch
                # nearest the schedule that every joint can hold (the tip line is unchanged)
                held = pitch_within_limits(self.kinematics, self.model.chain_angles(q0), p0,
                                           p1, pitch_at)
                if held is None:
                    raise
                mp = line(held)
        else:
            mp = motion.plan_joint_move(q0, q_goal, m.vmax, m.amax, m.dt, duration,
                                        m.motion.max_move_s)
            mp = motion.Path(
                times=mp.times,
                angles=mp.angles,
                tips=np.array([self.tip(q) for q in mp.angles]),
            )
        return self.finish_plan(mp, kind, p1, notes)

    def move_target(
        self,
        target: Sequence[float] | np.ndarray,
        *,
        elbow: Elbow = "nearest",
        path: PathShape = "line",
        speed: float | None = None,
        duration: float | None = None,
    ) -> np.ndarray:
        """A tip move's arguments checked (before the start pose is even read: a bad argument
        costs no bus time), and its target as a point (m)."""
        if path not in PATHS:
            raise ConfigError(f"unknown path shape {path!r}", hint="use 'line' or 'joint'")
        if elbow not in ELBOWS:
            raise ConfigError(f"unknown elbow choice {elbow!r}", hint="use up, down or nearest")
        if speed is not None and not (math.isfinite(speed) and speed > 0):
            raise MotionError("speed must be a positive number")
        if duration is not None and not (math.isfinite(duration) and duration > 0):
            raise MotionError("duration must be a positive number of seconds")
        return self._target(target)

    def _line_solver(
        self,
        q0: np.ndarray,
        q_goal: np.ndarray,
        p0: np.ndarray,
        p1: np.ndarray,
        pitch_at: Callable[[np.ndarray], float | None],
    ) -> Callable[[np.ndarray], np.ndarray] | None:
        """The whole line in one vectorised IK call, for arms of 2 or 3 planar joints.

        Along a straight line inside the workspace the elbow cannot change side (it would have
        to pass full extension), and with the pitch scheduled the answer in that branch is
        unique: so every sample can be solved at once, in the branch of the goal (or of the
        start, if the goal is straight). The per-step cap still checks the result.
        """
        planar = self.model.planar_idx
        if len(planar) not in (2, 3):
            return None
        elbow_q = float(q_goal[planar[1]]) or float(q0[planar[1]])
        signs = getattr(self.kinematics, "posture_signs", None)
        if signs is not None:  # a URDF chain: its elbow sign in the planar convention
            elbow_q = (signs(self.model.chain_angles(q_goal))[0]
                       or signs(self.model.chain_angles(q0))[0])
        branch: Elbow = "up" if elbow_q < 0 else "down" if elbow_q > 0 else "nearest"
        idx = self.model.chain_idx
        start = self.model.chain_angles(q0)
        redundant = len(planar) == 3

        def solve_many(points: np.ndarray) -> np.ndarray:
            pitches = np.array([pitch_at(p) for p in points]) if redundant else None
            q, ok = self.kinematics.ik_batch(points, start, elbow=branch, pitch=pitches)
            if not np.all(ok):
                k = int(np.argmin(ok))
                p = points[k]
                # the single solve raises the precise error for the first failing sample
                self._ik(p, start, pitch=None if pitches is None else float(pitches[k]),
                         elbow=branch)
                raise UnreachableError(
                    f"no posture reaches ({', '.join(f'{v * 1000:.1f}' for v in p)}) mm in "
                    "this elbow posture"
                )
            out = np.tile(q0, (len(points), 1))
            out[:, idx] = q
            return out

        return solve_many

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
        planar = list(self.model.planar_idx)
        if len(planar) < 3:
            return lambda p: pitch
        start = float(np.sum(q0[planar]))
        end = float(np.sum(q_goal[planar])) if pitch is None else pitch
        tool = getattr(self.kinematics, "tool_pitch", None)
        if tool is not None:  # a URDF chain: the tool pitch is not the sum of its angles
            start = float(tool(self.model.chain_angles(q0)))
            end = float(tool(self.model.chain_angles(q_goal))) if pitch is None else pitch
        # the shorter way round
        end = start + math.remainder(end - start, math.tau)
        span = float(np.linalg.norm(p1 - p0))

        def at(p: np.ndarray) -> float:
            s = 1.0 if span < 1e-12 else min(1.0, float(np.linalg.norm(p - p0)) / span)
            return start + s * (end - start)

        return at

    # ------------------------------------------------------------------ joint moves
    def plan_move_joints(
        self,
        targets: Mapping[str, float],
        *,
        start: np.ndarray,
        duration: float | None = None,
    ) -> Plan:
        """Plan a joint-space move from ``start``; joints not named stay where they are."""
        m = self.model
        q0 = np.asarray(start, float)
        self.joints.check_present(q0)  # before any planning
        q1 = q0.copy()
        for name, value in targets.items():
            v = float(value)
            if not math.isfinite(v):
                raise JointLimitError(f"joint {name!r}: angle is not a finite number", joint=name)
            q1[self.joints.index(name)] = v
        # a joint not named that rests a hair outside its range stays where it is
        self.joints.check(q1[None, :], start=q0)
        mp = motion.plan_joint_move(q0, q1, m.vmax, m.amax, m.dt, duration, m.motion.max_move_s)
        tips = np.array([self.tip(q) for q in mp.angles])
        return self.finish_plan(motion.Path(mp.times, mp.angles, tips), "joint", None, [])

    def plan_jog(self, joint: str, delta: float, *, start: np.ndarray,
                 last_goal: np.ndarray | None = None) -> Plan:
        """Turn one joint by ``delta`` from where it is.

        "Where it is" is ``last_goal`` (the goal of the previous move, if it arrived) when the
        servo sits within the arrival tolerance of it (a servo settles a tick or two short), so
        repeated jogs add up exactly instead of accumulating that shortfall; otherwise (moved by
        hand, never commanded) it is ``start``, the present reading, where the path always
        starts.
        """
        q0 = np.asarray(start, float)
        self.joints.check_present(q0)
        i = self.joints.index(joint)
        base = float(q0[i])
        if (
            last_goal is not None
            and abs(last_goal[i] - base) <= self.model.motion.arrival_tolerance
        ):
            base = float(last_goal[i])
        return self.plan_move_joints({joint: base + delta}, start=q0)

    def plan_home(self, *, start: np.ndarray) -> Plan:
        """To the rest pose (``motion.rest_pose_deg``; joints it does not name: 0)."""
        return self.plan_move_joints(self.model.rest_pose, start=start)

    def plan_gripper(self, fraction: float, *, start: np.ndarray) -> Plan:
        """The gripper to an opening ``fraction`` (0 closed .. 1 open)."""
        return self.plan_move_joints(self.gripper_target(fraction), start=start)

    def gripper_target(self, fraction: float) -> dict[str, float]:
        """The gripper joint's angle for an opening ``fraction``, checked (no pose needed)."""
        g = self.model.gripper
        if g is None:
            raise ConfigError(f"arm {self.model.config.name!r} has no gripper joint")
        if not (math.isfinite(fraction) and 0.0 <= fraction <= 1.0):
            raise JointLimitError("gripper opening must be 0..100 %", joint=g.name)
        return {g.name: g.angle(fraction)}

    # ------------------------------------------------------------------ checks
    def finish_plan(
        self, mp: motion.Path, kind: PlanKind, target: np.ndarray | None, notes: list[str]
    ) -> Plan:
        """A timed path checked and turned into the ``Plan`` to send: every sent sample inside
        its joint's range, every step under the cap, every sample inside the workspace."""
        # Rows after the first are what will be sent: each must be in range. Row 0 is where the
        # servos are: a joint resting a hair outside its usable range (inside the margin, or a
        # tick past a stop) may stay there or be moved back in, never further out.
        jm = self.joints
        jm.check_present(mp.angles[0])
        sent = mp.angles[1:]
        # to_ticks checks every sample against its joint's range before converting it
        sent_ticks = (jm.to_ticks(sent, start=mp.angles[0]) if len(sent)
                      else np.zeros((0, len(self.names)), int))
        motion.check_steps(mp, self.model.motion.max_step, names=self.names)
        self.check_workspace(mp)
        start_ticks = np.rint(jm.raw_ticks(mp.angles[:1]))
        ticks = np.vstack([start_ticks.astype(np.int64), sent_ticks])
        return Plan(
            names=self.names,
            ids=jm.ids,
            path=mp,
            ticks=ticks,
            kind=kind,
            target=target,
            notes=tuple(notes),
        )

    def check_workspace(self, mp: motion.Path) -> None:
        """Every sample of the path keeps the tip and every joint and link between inside the
        workspace (``WorkspaceError`` naming the point, the time and the limit otherwise)."""
        ws = self.model.workspace
        if ws is None or ws.empty:
            return
        check(ws, self.model.workspace_points(self.model.chain_angles_batch(mp.angles)),
              mp.times)

    def check_posture_workspace(self, q: np.ndarray, where: str) -> None:
        """One posture (a goal) inside the workspace; refused first, before a path to it is
        planned, so the message is about the target, not about a line that cannot get there."""
        ws = self.model.workspace
        if ws is None or ws.empty:
            return
        pts = self.model.workspace_points(self.model.chain_angles_batch(q))
        try:
            check(ws, pts, None, from_start=False)
        except WorkspaceError as exc:
            raise rephrased(exc, exc.message.replace(" mm, ", f" mm {where}, ", 1)) from None


__all__ = ["MoveResult", "Plan", "Planner", "name_the_joint"]
