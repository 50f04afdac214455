"""Teleop across processes or hosts: a leader (served, or local) drives a follower (served, or
local), ``armctl teleop --leader-remote lab/leader --follower-remote lab/arm1``.

Why not the local ``Teleop`` loop: that one reads the leader's raw ticks off its own bus, the
fastest path a wire allows. Across a network the leader's angles arrive as its server's states
(read time stamped, at the leader's control rate), and the follower's limits are applied by the
follower's own ``Follow`` in saturate mode, wherever it runs: range saturation at the edges
(``held``), the workspace, the speed/acceleration ramp and the per-step cap are the very ones
local teleop uses. The joint map is the follower config's ``[teleop]`` table when both configs
are known here (``--leader``/``--follower``, or a local side), else joint names shared by both.

Fail-safe: a leader state older than the leader timeout (the follower config's, else 100 ms) is
not used; the follower then keeps its last target (it stands still there), and says so. A leader
served arm is made limp first (torque off, as local teleop does): a person moves it.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from armctl.errors import CalibrationError, UsageError
from armctl.remote import protocol as p
from armctl.remote.client import RemoteArm
from armctl.teleop.mapping import TeleopMap, settings_for

if TYPE_CHECKING:
    from armctl.arm.core import Arm
    from armctl.config.loader import ArmConfig


@dataclass
class Summary:
    cycles: int = 0
    sent: int = 0
    stale: int = 0  # cycles without a fresh leader reading (the follower kept its target)
    refused: list[str] = field(default_factory=list)
    held: list[str] = field(default_factory=list)


class LeaderSide:
    """The leader's angles (rad, by name), or None when no fresh reading is there."""

    def __init__(self, arm: Arm | RemoteArm, timeout: float) -> None:
        self.arm = arm
        self.timeout = timeout
        self.names = tuple(arm.names)

    def start(self) -> None:
        if isinstance(self.arm, RemoteArm) and self.arm.info.get("needs_calibration") and \
                not self.arm.info.get("simulated"):
            raise CalibrationError(f"the leader arm {self.arm.name} is marked as needing "
                                   "calibration; teleop mirrors calibrated angles only")
        self.arm.set_torque(False)  # a person moves it

    def read(self) -> dict[str, float] | None:
        if isinstance(self.arm, RemoteArm):
            if self.arm.gone:
                raise p.RemoteError(self.arm.gone)
            st = self.arm.latest_state  # never waited for: the loop goes on at its rate
            if st is None or self.arm.server_now() - float(st["read_t"]) > self.timeout:
                return None
            joints = st.get("joints")
            if not isinstance(joints, dict):
                return None
            return {n: p.finite(joints.get(n), f"leader joint {n}") for n in self.names}
        return self.arm.read_joints()


class Mapping:
    """Leader angles (by name) -> follower targets (by name)."""

    def __init__(self, leader_names: tuple[str, ...], follower_names: tuple[str, ...],
                 lcfg: ArmConfig | None, fcfg: ArmConfig | None) -> None:
        self.fnames = follower_names
        self._map: Callable[[list[float]], list[float]] | None = None
        self.lnames = leader_names
        if lcfg is not None and fcfg is not None:
            if tuple(j.name for j in lcfg.joints) != leader_names or \
                    tuple(j.name for j in fcfg.joints) != follower_names:
                raise UsageError("the leader/follower configs do not describe the served "
                                 "arms (their joint names differ)",
                                 hint="give the configs the arms are served with",
                                 param=("leader", "follower"))
            tm = TeleopMap(lcfg, fcfg, settings_for(lcfg, fcfg).links)
            self._map = tm.floats
            return
        self.shared = [n for n in follower_names if n in leader_names]
        if not self.shared:
            raise UsageError("the two arms share no joint names",
                             hint="give leader and follower configs with a [teleop] map",
                             param=("leader", "follower"))

    def __call__(self, q: dict[str, float]) -> dict[str, float]:
        if self._map is not None:
            out = self._map([q[n] for n in self.lnames])
            return dict(zip(self.fnames, out, strict=True))
        return {n: q[n] for n in self.shared}


def run(leader: LeaderSide, follow: Any, mapping: Mapping, *, hz: float,
        seconds: float | None, on_status: Callable[[Summary], None] | None = None) -> Summary:
    """The loop: at ``hz``, the newest fresh leader reading, mapped, to the follower's stream."""
    period = 1.0 / hz
    s = Summary()
    end = math.inf if seconds is None else time.monotonic() + seconds
    next_t = time.monotonic()
    last_status = 0.0
    while time.monotonic() < end:
        s.cycles += 1
        q = leader.read()
        if q is None:
            s.stale += 1
        else:
            follow.set_joints(mapping(q))
            s.sent += 1
            held = getattr(follow, "held", None)
            if held:
                s.held = [str(h) for h in held]
        now = time.monotonic()
        if on_status is not None and now - last_status > 0.5:
            last_status = now
            with contextlib.suppress(Exception):
                on_status(s)
        next_t += period
        time.sleep(max(0.0, next_t - time.monotonic()))
        if next_t < time.monotonic() - period:
            next_t = time.monotonic()
    return s
