"""What the plan room reads of an arm description: a narrow ``Protocol`` of each config object.

The arm's numbers (``armctl.plan.model``) are worked out from its description, and the
description is parsed by the config room (``armctl.config``), which is *above* plan: config
builds its ``[workspace]`` with ``plan.workspace`` and checks its rest pose with the model. So
plan may not name config's dataclasses, not even as types (that would be the layer breach, and
an import circle config <-> plan at the type level). Instead plan says here what it reads, field
by field, and ``config.loader.ArmConfig`` (with its ``JointConfig`` and ``MotionConfig``) and
``config.geometry.UrdfGeometry`` satisfy these Protocols structurally, without importing them.

Every member is read-only (a property): the model never writes a description. A field added here
is a new fact plan depends on; keep the list to what ``model.py`` and ``planner.py`` read.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from armctl.choices import ArmKind, Role
    from armctl.kinematics.chain import Chain
    from armctl.plan.workspace import Workspace


class JointSpec(Protocol):
    """One ``[[joints]]`` entry (``config.loader.JointConfig``): its servo, its zero and
    direction, its recorded stops and the usable range inside them (``lo_rad``..``hi_rad``),
    its own limits, and a gripper's open and closed angles."""

    @property
    def name(self) -> str: ...
    @property
    def servo_id(self) -> int: ...
    @property
    def model(self) -> str: ...
    @property
    def zero_ticks(self) -> int: ...
    @property
    def direction(self) -> int: ...
    @property
    def role(self) -> Role: ...
    @property
    def ticks_per_turn(self) -> float | None: ...
    @property
    def min_rad(self) -> float: ...
    @property
    def max_rad(self) -> float: ...
    @property
    def lo_rad(self) -> float: ...
    @property
    def hi_rad(self) -> float: ...
    @property
    def max_speed(self) -> float | None: ...
    @property
    def max_accel(self) -> float | None: ...
    @property
    def open_rad(self) -> float | None: ...
    @property
    def closed_rad(self) -> float | None: ...


class MotionSpec(Protocol):
    """The ``[motion]`` section (``config.loader.MotionConfig``): the limits and tolerances the
    planner plans within (SI units: rad, rad/s, rad/s^2, s, m/s, Hz)."""

    @property
    def control_hz(self) -> float: ...
    @property
    def max_speed(self) -> float: ...
    @property
    def max_accel(self) -> float: ...
    @property
    def max_step(self) -> float: ...
    @property
    def tip_speed(self) -> float: ...
    @property
    def arrival_tolerance(self) -> float: ...
    @property
    def max_move_s(self) -> float: ...
    @property
    def rest_pose(self) -> Mapping[str, float]: ...


class GeometrySpec(Hashable, Protocol):
    """``[geometry] urdf = ...`` (``config.geometry.UrdfGeometry``): the chain from the base frame
    to the tip and its moving joints' names. The model caches a chain per geometry, so it must
    hash (a frozen dataclass does)."""

    @property
    def chain(self) -> Chain: ...
    @property
    def joint_names(self) -> tuple[str, ...]: ...


class ArmSpec(Protocol):
    """An arm description (``config.loader.ArmConfig``), as far as its numbers go."""

    @property
    def name(self) -> str: ...
    @property
    def kind(self) -> ArmKind: ...
    @property
    def segments(self) -> Sequence[float]: ...
    @property
    def shoulder_height(self) -> float: ...
    @property
    def joints(self) -> Sequence[JointSpec]: ...
    @property
    def motion(self) -> MotionSpec: ...
    @property
    def workspace(self) -> Workspace | None: ...
    @property
    def geometry(self) -> GeometrySpec | None: ...
    @property
    def path(self) -> Path | None: ...
    @property
    def gripper(self) -> JointSpec | None: ...

    def joint(self, name: str) -> JointSpec: ...


__all__ = ["ArmSpec", "GeometrySpec", "JointSpec", "MotionSpec"]
