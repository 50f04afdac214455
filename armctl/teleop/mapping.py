"""Teleop's joint mapping: the follower config's ``[teleop]`` table, checked
(``settings_for``), and the leader -> follower map it describes (``TeleopMap``).

Separate from the running loop (``armctl.teleop.loop``) because it is configuration: it is parsed
and refused (``ConfigError`` naming the key) before any bus is touched, and its one hot-path piece,
``TeleopMap.from_ticks``, is precomputed here so that the loop only calls it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl import bounds
from armctl.arm.follow import DEFAULT_MARGIN
from armctl.calibration.gate import require_calibrated
from armctl.errors import ConfigError

if TYPE_CHECKING:
    from armctl.config.loader import ArmConfig, JointConfig
    from armctl.plan.joints import JointMap

DEFAULT_LEADER_TIMEOUT = 0.100  # s


def check_calibrated(cfg: ArmConfig, role: str) -> None:
    """Teleop refuses an arm marked as needing calibration (leader or follower alike, dry run
    or not, with no override): the calibration gate, in teleop's words."""
    require_calibrated(cfg, "teleop mirrors calibrated angles only", role=role,
                       overridable=False)


# ------------------------------------------------------------------------------------- mapping


@dataclass(frozen=True)
class JointLink:
    """How one follower joint is driven: from which leader joint, and how."""

    follower: str
    leader: str
    scale: float = 1.0
    offset: float = 0.0  # rad, added after scaling
    # grippers: (leader closed, leader open, follower closed, follower open), rad
    gripper: tuple[float, float, float, float] | None = None

    def describe(self) -> str:
        if self.gripper is not None:
            return f"{self.follower} <- {self.leader} (gripper: open to open, closed to closed)"
        extra = ""
        if self.scale != 1.0:
            extra += f" x {self.scale:g}"
        if self.offset:
            extra += f" {'+' if self.offset > 0 else '-'} {abs(math.degrees(self.offset)):g} deg"
        return f"{self.follower} <- {self.leader}{extra}"


@dataclass(frozen=True)
class TeleopSettings:
    """The follower's ``[teleop]`` table, checked."""

    links: tuple[JointLink, ...]
    leader_timeout: float = DEFAULT_LEADER_TIMEOUT
    margin: float = DEFAULT_MARGIN


class TeleopMap:
    """Leader angles (leader order) -> follower targets (follower order).

    Every link is linear (a scale and an offset; a gripper's open-to-open, closed-to-closed map
    is a line through those two points), and so is the leader's tick -> angle conversion: so
    the hot path (``from_ticks``) turns each leader tick into a follower angle with one
    multiply-add, precomputed per follower joint."""

    def __init__(self, leader: ArmConfig, follower: ArmConfig,
                 links: tuple[JointLink, ...]) -> None:
        lnames = [j.name for j in leader.joints]
        fnames = [j.name for j in follower.joints]
        by_f = {lk.follower: lk for lk in links}
        self.links = tuple(by_f[n] for n in fnames)
        self.src = np.array([lnames.index(lk.leader) for lk in self.links], dtype=int)
        # follower angle = a * leader angle + b
        self._ab: list[tuple[int, float, float]] = []
        for i, lk in enumerate(self.links):
            if lk.gripper is None:
                a, b = lk.scale, lk.offset
            else:
                lc, lo, fc, fo = lk.gripper
                a = (fo - fc) / (lo - lc)
                b = fc - lc * a
            self._ab.append((int(self.src[i]), float(a), float(b)))
        self._lead: list[tuple[int, float, float]] = []

    def bind_leader(self, jm: JointMap) -> None:
        """Precompute the tick path for the leader's joints (``jm``, the leader arm's map): per
        follower joint (leader servo id, A, B) with follower angle = A * tick + B, as the
        leader's angle is (tick - zero) / k (k: direction x ticks per rad)."""
        ids, (zero, k) = jm.ids, jm.gains()
        self._lead = [(ids[src], a / k[src], b - a * zero[src] / k[src])
                      for src, a, b in self._ab]

    def __call__(self, q_leader: np.ndarray) -> np.ndarray:
        return np.array(self.floats(np.asarray(q_leader, dtype=float).tolist()))

    def floats(self, q: list[float]) -> list[float]:
        """The same as calling the map, on plain floats."""
        return [a * q[src] + b for src, a, b in self._ab]

    def from_ticks(self, ticks: Mapping[int, int]) -> list[float]:
        """Follower targets straight from the leader's raw position reading (servo id ->
        ticks): the teleop loop's hot path."""
        return [a * ticks[sid] + b for sid, a, b in self._lead]


#: the least a follower joint may move over its leader joint's whole usable range (rad): a
#: scale that moves it less (``1e-300``) freezes the joint as a scale of 0 would
MIN_FOLLOWED_SPAN = math.radians(1.0)


def check_margin(follower: ArmConfig, margin: float, where: str | None) -> None:
    """``teleop.margin_deg`` comes off both ends of every follower joint's usable range (the
    band a saturated joint is held in): a margin of half a range or more leaves no band at all
    (the follower would be asked for an angle outside its range), and one of nearly half
    freezes the joint silently. So it must leave every joint at least half its usable range:
    at most a quarter of the narrowest range."""
    for j in follower.joints:
        span = j.hi_rad - j.lo_rad
        if 2 * margin > span / 2:
            raise ConfigError(
                f"a margin of {math.degrees(margin):g} deg off both ends leaves joint "
                f"{j.name!r} (usable {math.degrees(j.lo_rad):.1f}..{math.degrees(j.hi_rad):.1f}"
                f" deg) {max(0.0, math.degrees(span - 2 * margin)):.1f} deg to move in, less "
                "than half its range",
                path=where, key="teleop.margin_deg",
                hint=f"use at most {math.floor(math.degrees(span / 4) * 10) / 10:g} deg for this "
                "arm (a quarter of its narrowest usable range), or 0",
            )


def check_scale(leader_joint: JointConfig, follower_joint: str, scale: float,
                where: str | None, key: str) -> None:
    """A scale so small that the leader's whole usable range moves the follower joint less
    than ``MIN_FOLLOWED_SPAN`` freezes it, as a scale of 0 would: refused the same way."""
    span = leader_joint.hi_rad - leader_joint.lo_rad
    if abs(scale) * span < MIN_FOLLOWED_SPAN:
        least = MIN_FOLLOWED_SPAN / span
        raise ConfigError(
            f"a scale of {scale:.3g} would freeze joint {follower_joint!r}: the leader's whole "
            f"range ({math.degrees(span):.1f} deg) would move it "
            f"{math.degrees(abs(scale) * span):.2g} deg",
            path=where, key=key,
            hint=f"use a scale of at least {math.ceil(least * 1e4) / 1e4:g} (in size), or "
            "leave the joint's scale out (1)",
        )


def settings_for(leader: ArmConfig, follower: ArmConfig) -> TeleopSettings:
    """The joint links and limits, from the follower config's ``[teleop]`` table::

        [teleop]
        leader_timeout_ms = 100    # hold after this long without a leader reading
        margin_deg = 0.0           # saturated joints stop this much further inside their usable
                                   # range (the stops less motion.range_margin_deg)
        [teleop.joints.wrist_roll] # a follower joint driven by ...
        leader = "wrist_rotate"    # ... the leader joint of another name
        scale = -1.0               # a mirrored build
        offset_deg = 5.0

    Every follower joint needs a leader joint (same name unless renamed); leader joints nobody
    follows are ignored.
    """
    where = str(follower.path) if follower.path else None
    table: Mapping[str, Any] = follower.teleop
    # gripper_spring_pct: read when the arm leads (armctl.teleop.spring)
    known = {"leader_timeout_ms", "margin_deg", "joints", "gripper_spring_pct"}
    for key in table:
        if key not in known:
            raise ConfigError("unknown key", path=where, key=f"teleop.{key}",
                              hint=f"known keys here: {', '.join(sorted(known))}")

    def number(key: str, value: Any, bound: bounds.Bound) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value) or not bound.lo <= value <= bound.hi:
            raise ConfigError(f"must be a number from {bound.lo:g} to {bound.hi:g}", path=where,
                              key=key)
        return float(value)

    timeout = DEFAULT_LEADER_TIMEOUT
    if "leader_timeout_ms" in table:
        timeout = number("teleop.leader_timeout_ms", table["leader_timeout_ms"],
                         bounds.LEADER_TIMEOUT_MS) / 1e3
    margin = DEFAULT_MARGIN
    if "margin_deg" in table:
        margin = math.radians(number("teleop.margin_deg", table["margin_deg"],
                                     bounds.TELEOP_MARGIN_DEG))
        check_margin(follower, margin, where)
    joints = table.get("joints", {})
    if not isinstance(joints, Mapping):
        raise ConfigError("must be a table of follower joints", path=where, key="teleop.joints")
    fnames = [j.name for j in follower.joints]
    lnames = [j.name for j in leader.joints]
    for name in joints:
        if name not in fnames:
            raise ConfigError(f"no follower joint named {name!r}", path=where,
                              key=f"teleop.joints.{name}",
                              hint=f"joints are: {', '.join(fnames)}")
    links = []
    for fj in follower.joints:
        entry = joints.get(fj.name, {})
        key = f"teleop.joints.{fj.name}"
        if not isinstance(entry, Mapping):
            raise ConfigError("must be a table (leader, scale, offset_deg)", path=where, key=key)
        for k in entry:
            if k not in ("leader", "scale", "offset_deg"):
                raise ConfigError("unknown key", path=where, key=f"{key}.{k}",
                                  hint="known keys here: leader, offset_deg, scale")
        src = entry.get("leader", fj.name)
        if not isinstance(src, str) or src not in lnames:
            raise ConfigError(
                f"follower joint {fj.name!r} has no leader joint named {src!r}",
                path=where, key=f"{key}.leader" if "leader" in entry else "teleop.joints",
                hint=f"the leader's joints are {', '.join(lnames)}; map it with "
                f"[{key}] leader = \"NAME\"",
            )
        lj = leader.joint(src)
        scale = number(f"{key}.scale", entry.get("scale", 1.0), bounds.TELEOP_SCALE)
        if "scale" in entry and scale != 0.0:
            check_scale(lj, fj.name, scale, where, f"{key}.scale")
        offset = math.radians(number(f"{key}.offset_deg", entry.get("offset_deg", 0.0),
                                     bounds.TELEOP_OFFSET_DEG))
        grip = None
        if fj.role == "gripper" and lj.role == "gripper" and "scale" not in entry \
                and "offset_deg" not in entry:
            assert lj.closed_rad is not None and lj.open_rad is not None
            assert fj.closed_rad is not None and fj.open_rad is not None
            if lj.open_rad == lj.closed_rad:
                raise ConfigError("the leader's gripper has open_deg equal to closed_deg",
                                  path=str(leader.path) if leader.path else None)
            grip = (lj.closed_rad, lj.open_rad, fj.closed_rad, fj.open_rad)
        elif scale == 0.0:
            raise ConfigError("a scale of 0 would freeze the joint", path=where,
                              key=f"{key}.scale")
        links.append(JointLink(fj.name, src, scale, offset, grip))
    return TeleopSettings(tuple(links), timeout, margin)
