"""``[geometry] urdf = ...``: an arm's geometry from its own description (URDF), checked against
its ``[[joints]]``.

With a URDF, a joint angle in armctl *is* the URDF's joint angle: the config's ``zero_ticks`` and
``direction`` map servo ticks onto it, and the URDF's limits are the outer bound of the config's
ranges (a range beyond them is refused, naming both: a calibration that records a wider range
than the description allows is a wrong calibration or a wrong description, and either would let
the arm be commanded where the model says it cannot go). Config joints are matched to URDF joints
by name; every moving joint between ``base_frame`` and ``tip_frame`` must have a config joint,
and every config joint must be in the URDF (the gripper need not be on the chain to the tip).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from armctl.errors import ConfigError

# lazy imports: the URDF reader (+17 ms measured: xml.etree and the chain) only for a config
# that names a URDF; the planar and yaw arms' configs do not pay it

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from armctl.kinematics.chain import Chain
    from armctl.kinematics.urdf import Description

#: the prefix of a description shipped with armctl (``armctl/data``): ``urdf = "armctl:so101.urdf"``
BUILTIN = "armctl:"

#: rounding allowed between a config range (degrees, as written) and a URDF limit (radians)
LIMIT_SLACK_RAD = math.radians(0.01)


class ConfigJoint(Protocol):
    """What the URDF check needs of a ``[[joints]]`` entry (a ``config.loader.JointConfig``):
    its name, role and recorded range. A Protocol, so the loader, which calls this module, is
    not imported by it."""

    @property
    def name(self) -> str: ...
    @property
    def role(self) -> str: ...
    @property
    def min_rad(self) -> float: ...
    @property
    def max_rad(self) -> float: ...


@dataclass(frozen=True)
class UrdfGeometry:
    """Where the geometry came from, and the chain it describes (base_frame .. tip_frame)."""

    urdf: Path
    base_frame: str
    tip_frame: str
    chain: Chain

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The chain's moving joints, base to tip: the kinematic order."""
        return self.chain.names


def load_geometry(urdf: str, base_frame: str | None, tip_frame: str,
                  config_path: Path | None, joints: Sequence[ConfigJoint]) -> UrdfGeometry:
    """Load ``urdf`` (relative to the config file) and check ``joints`` against it."""
    where = str(config_path) if config_path else None
    desc, p = _description(urdf, config_path)
    return _checked(desc, p, base_frame, tip_frame, where, joints)


def urdf_limits(urdf: str, config_path: Path | None) -> dict[str, tuple[float, float]]:
    """Each moving URDF joint's (lower, upper) limit in degrees: for a calibration, which
    keeps a recorded range inside them (``armctl.calibration.result``)."""
    desc, _ = _description(urdf, config_path)
    return {j.name: (math.degrees(j.lower), math.degrees(j.upper))
            for j in desc.joints.values() if j.kind != "fixed"}


def _description(urdf: str, config_path: Path | None) -> tuple[Description, Path]:
    where = str(config_path) if config_path else None
    if urdf.startswith(BUILTIN):
        # a description shipped with armctl: a config copied anywhere (a calibration's output,
        # a test's tmp file) still finds it
        name = urdf[len(BUILTIN):]
        res = resources.files("armctl").joinpath(f"data/{name}")
        if "/" in name or "\\" in name or not res.is_file():
            raise ConfigError(f"no description {name!r} ships with armctl", path=where,
                              key="geometry.urdf",
                              hint="armctl ships armctl:so101.urdf and armctl:koch.urdf; or give "
                                   "your URDF's path")
        from armctl.kinematics import urdf as urdf_mod  # here: +17 ms measured

        desc = urdf_mod.parse(res.read_text(encoding="utf-8"), urdf)
        p = Path(urdf)
    else:
        p = Path(urdf).expanduser()
        if not p.is_absolute() and config_path is not None:
            p = config_path.parent / p
        from armctl.kinematics import urdf as urdf_mod  # here: +17 ms measured

        desc = urdf_mod.load(p)
    return desc, p


def _checked(desc: Description, p: Path, base_frame: str | None, tip_frame: str,
             where: str | None, joints: Sequence[ConfigJoint]) -> UrdfGeometry:
    chain = desc.chain(base_frame, tip_frame)
    in_urdf = {j.name: j for j in desc.joints.values()}
    for jc in joints:
        uj = in_urdf.get(jc.name)
        if uj is None:
            raise ConfigError(
                f"joint {jc.name!r} is not in the URDF {p}", path=where, key="joints",
                hint="name each [[joints]] entry after its URDF <joint>: "
                     + ", ".join(n for n, j in in_urdf.items() if j.kind != "fixed"))
        if jc.role == "gripper":
            continue  # not on the chain; LeRobot's gripper zero is not the URDF's (see docs)
        if uj.kind != "revolute":
            raise ConfigError(f"joint {jc.name!r} is a {uj.kind} joint in the URDF {p}; "
                              "armctl drives revolute joints", path=where, key="joints")
        for end, value, bound, beyond in (
            ("min_deg", jc.min_rad, uj.lower, jc.min_rad < uj.lower - LIMIT_SLACK_RAD),
            ("max_deg", jc.max_rad, uj.upper, jc.max_rad > uj.upper + LIMIT_SLACK_RAD),
        ):
            if beyond:
                raise ConfigError(
                    f"joint {jc.name!r}: {end} = {math.degrees(value):g} is beyond the URDF's "
                    f"limit {math.degrees(bound):.2f} deg (<joint name={jc.name!r}> in {p})",
                    path=where, key="joints",
                    hint="keep the range inside the description's limits, or fix the URDF")
    names = {jc.name for jc in joints}
    for n in chain.names:
        if n not in names:
            raise ConfigError(
                f"the URDF's joint {n!r} moves the tip ({tip_frame!r}) but has no [[joints]] "
                "entry", path=where, key="joints",
                hint="add it (its servo), or pick a tip_frame it does not move")
    return UrdfGeometry(p, chain.base, tip_frame, chain)


def fixed_point(geo: UrdfGeometry) -> tuple[NDArray[np.float64], str]:
    """The chain's point that never moves and that the workspace must not already violate,
    ((1, 3) array, its label): the first moving joint's origin (the SO-101's and the Koch's
    pan joint, on the pan axis, at the top of the base).

    Not the base frame itself: a base frame on the table top (or under it, for an arm whose
    URDF root is the underside of a mounting plate) with a floor a few millimetres above it,
    as a margin, is what a user of a real arm sets up. The planner checks only the moving
    points (links after the first moving joint), so the floor may be anywhere below this
    point; the rest pose is checked against it where the kinematics are built.
    """

    ch = geo.chain
    pos = ch.link_positions(np.zeros(ch.n))[0]
    if not ch.n:
        return pos[:1], "the base"
    return pos[[ch.moving[0] + 1]], f"joint {ch.names[0]!r}"


def derived_numbers(geo: UrdfGeometry, planar: Sequence[str]) -> tuple[tuple[float, ...], float]:
    """(segments, shoulder height) of the chain at its zero pose, for what still draws the arm
    as segments: the distances between successive planar joints' axes and the tip, and the
    first planar joint's height (metres)."""

    ch = geo.chain
    pos = ch.link_positions(np.zeros(ch.n))[0]
    pts = [pos[ch.moving[ch.names.index(n)] + 1] for n in planar if n in ch.names]
    pts.append(pos[-1])
    if len(pts) < 2:
        return (float(np.linalg.norm(pos[-1] - pos[0])) or 0.1,), 0.0
    segs = tuple(float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(pts))
    return segs, float(pts[0][2])


__all__ = ["BUILTIN", "LIMIT_SLACK_RAD", "UrdfGeometry", "derived_numbers", "fixed_point",
           "load_geometry", "urdf_limits"]
