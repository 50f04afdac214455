"""The arm as numbers, worked out once from its config.

An ``ArmConfig`` is what the file says (millimetres, degrees, model names); an ``ArmModel`` is what
planning, moving and simulating need: per joint the resolved servo resolution, zero, direction and
range in radians and ticks (a ``JointMap``), the speed and acceleration limits, the control
period, the kinematic chain (which joints, in which order, which frames), the kinematic model and
the workspace. It is built once (``ArmModel.from_config``) and never changes. This module reads
the description through ``armctl.plan.spec`` (``ArmSpec`` and friends, Protocols of exactly what
it reads), because the config room sits above plan and may not be named from here.

This is the one place that reads a servo model's table to resolve a joint's position numbers
(``resolution``: the config's ``ticks_per_turn`` or the model's, and the encoder's range); the
radians <-> ticks formula itself lives in ``armctl.plan.joints``, which this module feeds.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from armctl.errors import ConfigError, WorkspaceError
from armctl.kinematics.planar import PlanarChain
from armctl.kinematics.serial import ChainArm
from armctl.kinematics.yaw import YawArm
from armctl.plan.joints import Joint, JointMap, Resolution, resolution
from armctl.plan.spec import ArmSpec, GeometrySpec, JointSpec, MotionSpec
from armctl.plan.workspace import (
    DEFAULT_LINK_STEP,
    Points,
    Workspace,
    chain_points,
    check,
    first_problem,
)

if TYPE_CHECKING:
    from armctl.choices import ArmKind
    from armctl.kinematics.protocol import KinematicModel


# ------------------------------------------------------------------------------- one joint


def joint_of(jc: JointSpec) -> Joint:
    """One config joint, resolved: the numbers ``armctl.plan.joints`` converts with."""
    r = resolution(jc.model, jc.ticks_per_turn)
    return Joint(
        name=jc.name,
        servo_id=jc.servo_id,
        zero_ticks=jc.zero_ticks,
        direction=jc.direction,
        ticks_per_turn=r.ticks_per_turn,
        min_rad=jc.lo_rad,
        max_rad=jc.hi_rad,
        tick_min=r.tick_min,
        tick_max=r.tick_max,
        stop_min=jc.min_rad,
        stop_max=jc.max_rad,
    )


def joint_map(joints: Sequence[JointSpec]) -> JointMap:
    """The ``JointMap`` of some config joints (all of an arm's: ``ArmModel.joints``)."""
    return JointMap([joint_of(jc) for jc in joints])


# ------------------------------------------------------------------------------- the chain


def kinematic_joint_names(cfg: ArmSpec) -> tuple[str, ...]:
    """The joints that place the tip, in kinematic order: yaw, the planar chain, wrist roll;
    with a URDF, the moving joints from its base frame to its tip frame."""
    if cfg.geometry is not None:
        return cfg.geometry.joint_names
    yaw = [j.name for j in cfg.joints if j.role == "yaw"]
    planar = [j.name for j in cfg.joints if j.role == "planar"]
    roll = [j.name for j in cfg.joints if j.role == "roll"]
    return tuple(yaw + planar + roll)


def frame_labels(cfg: ArmSpec) -> tuple[tuple[str, ...], int]:
    """Names of the chain's frames (``fk_frames_batch`` order) and the index of the first that
    moves: a yaw arm's base and shoulder, a planar arm's root joint, never move. With a URDF:
    the base frame, each moving joint's frame, the tip; the base and the first joint's frame
    (on its own axis) never move."""
    if cfg.geometry is not None:
        ch = cfg.geometry.chain
        first = 2 if ch.n and ch.joints[ch.moving[0]].kind == "revolute" else 1
        return ("base", *ch.names, "tip"), first
    planar = [j.name for j in cfg.joints if j.role == "planar"]
    if cfg.kind == "yaw":
        return ("base", *planar, "tip"), 2
    return (*planar, "tip"), 1


def _points(kin: KinematicModel, chain_q: np.ndarray, labels: tuple[str, ...], first: int,
            step: float) -> Points:
    frames = kin.fk_frames_batch(np.atleast_2d(np.asarray(chain_q, dtype=float)))
    return chain_points(frames, labels, first, step)


def _link_step(cfg: ArmSpec) -> float:
    return cfg.workspace.link_step if cfg.workspace is not None else DEFAULT_LINK_STEP


def workspace_points(cfg: ArmSpec, kin: KinematicModel, chain_q: np.ndarray) -> Points:
    """The workspace's checked points (``armctl.workspace.Points``) for chain postures (N, n)."""
    labels, first = frame_labels(cfg)
    return _points(kin, chain_q, labels, first, _link_step(cfg))


def workspace_problem(cfg: ArmSpec, kin: KinematicModel, chain_q: np.ndarray) -> str | None:
    """What a move to chain posture ``chain_q`` would be refused for by the workspace, or None
    (for ``ik``, ``fk`` and ``pose``, which report it instead of refusing)."""
    if cfg.workspace is None:
        return None
    return first_problem(cfg.workspace, workspace_points(cfg, kin, chain_q))


def build_kinematics(cfg: ArmSpec) -> KinematicModel:
    """The kinematic model of ``cfg`` (a ``ChainArm`` from its URDF, else a ``PlanarChain`` or a
    ``YawArm`` from its segments), limits included.

    With a ``[workspace]``, the rest pose is checked against it here (a ``ConfigError``): a
    ``home`` that would be refused, or a limp arm dropped into the table, is a config mistake.
    """
    names = kinematic_joint_names(cfg)
    # the usable ranges (the recorded stops less the margin): what a move may command
    limits = [(cfg.joint(n).lo_rad, cfg.joint(n).hi_rad) for n in names]
    kin: KinematicModel
    if cfg.geometry is not None:
        # the one chain: planning, every workspace check, the follower and the view use it
        kin = ChainArm(cfg.geometry.chain, limits)
    elif cfg.kind == "yaw":
        has_roll = any(j.role == "roll" for j in cfg.joints)
        kin = YawArm(list(cfg.segments), cfg.shoulder_height, limits, wrist_roll=has_roll)
    else:
        kin = PlanarChain(list(cfg.segments), limits)
    if cfg.workspace is not None and cfg.motion.rest_pose:
        q = np.array([[cfg.motion.rest_pose.get(n, 0.0) for n in names]])
        try:
            check(cfg.workspace, workspace_points(cfg, kin, q), None, from_start=False)
        except WorkspaceError as exc:
            raise ConfigError(
                f"the rest pose is outside the workspace: {exc.message}",
                path=str(cfg.path) if cfg.path else None,
                key="motion.rest_pose_deg",
                hint="fold the rest pose clear of the floor and the keep-outs",
            ) from None
    return kin


@functools.lru_cache(maxsize=8)
def _chain_model(geo: GeometrySpec) -> ChainArm:
    return ChainArm(geo.chain)


def pose_numbers(cfg: ArmSpec, q: Sequence[float] | np.ndarray
                 ) -> tuple[float | None, float | None]:
    """(elbow sign, tool pitch in rad) of a full joint vector ``q``, in the convention of
    ``--elbow`` (negative is "up") and ``--pitch``; None where the arm has none. A segment arm's
    elbow is its second planar joint and its pitch the sum of the planar angles; a URDF chain's
    come from its own planar convention (``ChainArm.posture_signs``, ``tool_pitch``)."""
    planar = [i for i, j in enumerate(cfg.joints) if j.role == "planar"]
    if cfg.geometry is not None:
        kin = _chain_model(cfg.geometry)
        if kin.structure is None:
            return None, None
        names = [j.name for j in cfg.joints]
        cq = [float(q[names.index(n)]) for n in cfg.geometry.joint_names]
        return kin.posture_signs(cq)[0], kin.tool_pitch(cq)
    elbow = float(q[planar[1]]) if len(planar) >= 2 else None
    pitch = sum(float(q[i]) for i in planar) if len(planar) >= 3 else None
    return elbow, pitch


def direction_hint(cfg: ArmSpec, name: str) -> str | None:
    """How joint ``name`` moves when its angle grows, in words, from the arm's URDF (for the
    calibration's direction step, which must record the description's sign, not a habit); None
    without a URDF or outside the closed-form structure (the role's generic hint applies)."""
    if cfg.geometry is None or name not in cfg.geometry.joint_names:
        return None
    kin = _chain_model(cfg.geometry)
    st = kin.structure
    if st is None:
        return None
    i = cfg.geometry.joint_names.index(name)
    if i == 0:
        return ("counter-clockwise" if st.s0 > 0 else "clockwise") + " seen from above"
    if i <= st.k:
        return ("lifting" if st.signs[i - 1] > 0 else "lowering") + \
            " the tip when the arm points forward"
    if i == kin.n - 1 and st.held:
        toward = kin.roll_axis_towards_tip()
        return ("clockwise" if toward else "counter-clockwise") + \
            " seen from behind the wrist, looking towards the tip"
    return None


# ------------------------------------------------------------------------------- the arm


@dataclass(frozen=True)
class Gripper:
    """The gripper joint's name and its open and closed angles (rad)."""

    name: str
    open_rad: float
    closed_rad: float

    def angle(self, fraction: float) -> float:
        """The angle of an opening ``fraction`` (0 closed .. 1 open)."""
        return self.closed_rad + fraction * (self.open_rad - self.closed_rad)


@dataclass(frozen=True, eq=False)
class ArmModel:
    """Everything about an arm that is a number, not a wire: see the module docstring.

    The arrays are the model's own (``vmax``, ``amax``, ``chain_idx``); nothing in armctl writes
    them, and they are shared, not copied, by ``Planner`` and ``Arm``.
    """

    config: ArmSpec
    joints: JointMap  # every joint, in config order: the radians <-> ticks converter
    vmax: np.ndarray  # rad/s per joint: its own limit, else the arm's default
    amax: np.ndarray  # rad/s^2 per joint
    dt: float  # the control period (s)
    chain_names: tuple[str, ...]  # the joints that place the tip, in kinematic order
    chain_idx: np.ndarray  # their indices in ``names``
    planar_idx: tuple[int, ...]  # the planar joints' indices in ``names``, root first
    kinematics: KinematicModel
    frames: tuple[str, ...]  # the chain's frames (``frame_labels``)
    first_moving_frame: int
    rest_pose: Mapping[str, float]  # every joint's rest angle (rad; 0 where none is given)
    gripper: Gripper | None

    @classmethod
    def from_config(cls, cfg: ArmSpec) -> ArmModel:
        joints = joint_map(cfg.joints)
        names = joints.names
        m = cfg.motion
        chain = kinematic_joint_names(cfg)
        frames, first = frame_labels(cfg)
        g = cfg.gripper
        gripper = None
        if g is not None and g.open_rad is not None and g.closed_rad is not None:
            gripper = Gripper(g.name, g.open_rad, g.closed_rad)
        return cls(
            config=cfg,
            joints=joints,
            vmax=np.array([j.max_speed or m.max_speed for j in cfg.joints]),
            amax=np.array([j.max_accel or m.max_accel for j in cfg.joints]),
            dt=1.0 / m.control_hz,
            chain_names=chain,
            chain_idx=np.array([names.index(n) for n in chain], dtype=int),
            planar_idx=tuple(names.index(j.name) for j in cfg.joints if j.role == "planar"),
            kinematics=build_kinematics(cfg),
            frames=frames,
            first_moving_frame=first,
            rest_pose={n: m.rest_pose.get(n, 0.0) for n in names},
            gripper=gripper,
        )

    @property
    def names(self) -> tuple[str, ...]:
        return self.joints.names

    @property
    def ids(self) -> tuple[int, ...]:
        return self.joints.ids

    @property
    def kind(self) -> ArmKind:
        return self.config.kind

    @property
    def dims(self) -> int:
        """Coordinates of a tip position: 3 for a yaw arm, 2 for a planar one."""
        return 3 if self.config.kind == "yaw" else 2

    @property
    def motion(self) -> MotionSpec:
        return self.config.motion

    @property
    def workspace(self) -> Workspace | None:
        return self.config.workspace

    def tool_pitch(self, q: np.ndarray) -> float | None:
        """The tool pitch (rad) of full joint vector ``q`` (``pose_numbers``), None if none."""
        return pose_numbers(self.config, q)[1]

    def chain_angles(self, q: np.ndarray) -> np.ndarray:
        """The chain's angles (kinematic order) out of a full joint vector."""
        return np.asarray(q, dtype=float)[self.chain_idx]

    def chain_angles_batch(self, q: np.ndarray) -> np.ndarray:
        return np.atleast_2d(np.asarray(q, dtype=float))[:, self.chain_idx]

    def workspace_points(self, chain_q: np.ndarray) -> Points:
        """The workspace's checked points for chain postures (N, n)."""
        return _points(self.kinematics, chain_q, self.frames, self.first_moving_frame,
                       _link_step(self.config))


__all__ = [
    "ArmModel",
    "Gripper",
    "Resolution",
    "build_kinematics",
    "direction_hint",
    "frame_labels",
    "joint_map",
    "joint_of",
    "kinematic_joint_names",
    "pose_numbers",
    "resolution",
    "workspace_points",
]
