"""The teleop dry run's scripted hand: it moves the emulated leader (``teleop --dry-run``)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from armctl.errors import ConfigError

if TYPE_CHECKING:
    from armctl.arm.core import Arm


class ScriptedHand:
    """The dry run's person: picks the emulated leader up where it rests and moves it along a
    smooth, slow motion (each joint a sine around the middle of its range), by setting the
    servos' positions. Without a trace: a dry run may last hours."""

    def __init__(self, leader: Arm, amplitude: float = 0.35, period: float = 6.0) -> None:
        self.leader = leader
        wire = leader.bus.sim
        if wire is None:
            raise ConfigError("the scripted hand needs the simulated bus")
        wire.record_trace = False
        self.servos = [wire.servo(sid) for sid in leader.joints.ids]
        jm = leader.joints
        self.mid = (jm.lower + jm.upper) / 2
        self.amp = amplitude * (jm.upper - jm.lower) / 2
        self.period = period
        self.phase = np.linspace(0.0, math.pi, len(self.servos))
        self.t0: float | None = None
        self.start: np.ndarray | None = None

    def pose(self, t: float) -> np.ndarray:
        if self.t0 is None or self.start is None:
            self.t0 = t
            self.start = np.clip(self.leader.read_vector(), self.leader.joints.lower,
                                 self.leader.joints.upper)
        s = t - self.t0
        w = math.tau * s / self.period
        ease = 0.5 - 0.5 * math.cos(math.pi * min(1.0, s / 3.0))  # from where it rests
        motion = self.mid + self.amp * np.sin(w + self.phase) * np.sin(w / 3 + 1.0)
        return self.start + ease * (motion - self.start)

    def __call__(self, t: float) -> None:
        jm = self.leader.joints
        ticks = jm.raw_ticks(self.pose(t))
        for servo, tk in zip(self.servos, ticks, strict=True):
            servo.set("present_position", round(float(tk)))
