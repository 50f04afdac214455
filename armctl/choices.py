"""The string choices of an arm description and of a move, each defined once.

Each is a ``Literal`` type (what mypy checks) and the tuple of its values (what a config error or a
usage error lists, and what ``one_of`` checks at run time). The elbow choice belongs to the
kinematics (``armctl.kinematics.protocol``), which imports nothing of armctl but its errors; it is
re-exported here so that every choice has one address.
"""

from __future__ import annotations

from typing import Literal, TypeVar, get_args

from armctl.kinematics.protocol import ELBOWS, Elbow

#: what kind of arm: a planar chain, or a yaw joint carrying one
ArmKind = Literal["planar", "yaw"]
KINDS: tuple[ArmKind, ...] = get_args(ArmKind)

#: what a joint does: a link of the planar chain, the base yaw, the wrist roll, the gripper
Role = Literal["planar", "yaw", "roll", "gripper"]
ROLES: tuple[Role, ...] = get_args(Role)

#: the shape of a tip move: a straight tip line, or a straight line in joint space
PathShape = Literal["line", "joint"]
PATHS: tuple[PathShape, ...] = get_args(PathShape)

#: what a plan is: a tip or joint move, or a recording played back (``armctl.record.take``)
PlanKind = Literal["line", "joint", "replay"]

#: what the arm does when a command ends: hold its pose, go limp, or fold to rest then go limp
OnExit = Literal["hold", "limp", "rest-then-limp"]
ON_EXIT: tuple[OnExit, ...] = get_args(OnExit)

_C = TypeVar("_C", bound=str)


def one_of(value: str, allowed: tuple[_C, ...]) -> _C | None:
    """``value`` as one of ``allowed`` (typed as that choice), or None if it is not one."""
    for a in allowed:
        if value == a:
            return a
    return None


__all__ = ["ELBOWS", "KINDS", "ON_EXIT", "PATHS", "ROLES", "ArmKind", "Elbow", "OnExit",
           "PathShape", "PlanKind", "Role", "one_of"]
