"""Two SO-101s on two simulated buses, one virtual clock, and a scripted hand on the leader."""

from __future__ import annotations

import math
from collections.abc import Callable
from importlib import resources
from typing import Any

import numpy as np

from armctl.arm.core import Arm
from armctl.clock import VirtualClock
from armctl.config import loader as config
from armctl.config.loader import ArmConfig
from armctl.plan.model import joint_map


def demo_text() -> str:
    return resources.files("armctl").joinpath("data/demo-so101.toml").read_text(encoding="utf-8")


def so101(extra: str = "", **replace: str) -> ArmConfig:
    """The calibrated simulated SO-101, with text replacements and an appended TOML table."""
    text = demo_text()
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    return config.loads(text + "\n" + extra)


SEGMENTS = {'urdf = "armctl:so101.urdf"\nbase_frame = "mount"\ntip_frame = "gripperframe"':
            "shoulder_height_mm = 116.6\nsegments_mm = [116, 135, 100]"}


def segment_so101(extra: str = "", **replace: str) -> ArmConfig:
    """The demo SO-101 described by segments (a yaw arm straight out at its zero pose), not
    by its URDF: for what needs the old planar-chain model (an exactly straight elbow)."""
    return so101(extra, **SEGMENTS, **replace)


def wide_leader() -> ArmConfig:
    """A leader whose elbow goes further than the follower's (-96.8..96.8): for saturation."""
    # the URDF bounds the description's ranges: a leader with a wider elbow is a segment arm
    # (a leader's geometry plays no part in joint-space teleop)
    return segment_so101(**{"min_deg = -96.8\nmax_deg = 96.8": "min_deg = -130\nmax_deg = 130"})


def pair(leader_cfg: ArmConfig | None = None,
         follower_cfg: ArmConfig | None = None) -> tuple[Arm, Arm, VirtualClock]:
    clock = VirtualClock()
    la = Arm.from_config(leader_cfg or so101(), clock=clock)
    fa = Arm.from_config(follower_cfg or so101(), clock=clock)
    return la, fa, clock


class Hand:
    """Sets the emulated leader servos' positions from ``path(t) -> angles (rad)``."""

    def __init__(self, leader: Arm, path: Callable[[float], np.ndarray]) -> None:
        self.leader = leader
        self.path = path
        self.wire: Any = leader.bus.sim

    def __call__(self, t: float) -> None:
        jm = self.leader.joints
        ticks = jm.zero + jm.sign * jm.scale * self.path(t)
        for sid, tk in zip(jm.ids, ticks, strict=True):
            self.wire.servo(sid).set("present_position", round(float(tk)))


def follower_goals(fa: Arm) -> list[tuple[float, np.ndarray]]:
    """(time, goal angles in rad) of every goal write on the follower's wire, decoded
    independently of the teleop code (config -> JointMap)."""
    jm = joint_map(fa.config.joints)
    out = []
    for t, goals in fa.bus.sim.goal_writes():  # type: ignore[attr-defined]
        if set(goals) != set(jm.ids):
            continue
        out.append((t, jm.to_angles([goals[sid] for sid in jm.ids])))
    return out


def deg(x: float) -> float:
    return math.radians(x)
