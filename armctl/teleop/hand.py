"""The teleop and record dry runs' scripted hand: it moves the emulated leader (``teleop
--dry-run``, ``record --dry-run``) with the one scripted hand of the simulated bus
(``armctl.bus.sim.hand``, the same that ``sim-bus --hand`` and ``calibrate --hand`` use): this
module only says, from the arm's joints, where the hand may take each servo."""

from __future__ import annotations

from typing import TYPE_CHECKING

from armctl.bus.sim.hand import Hand, Span, leader_pose
from armctl.errors import ConfigError

if TYPE_CHECKING:
    from armctl.arm.core import Arm


class ScriptedHand:
    """The dry run's person: picks the emulated leader up where it rests and moves it along a
    smooth, slow motion (``leader_pose``: each joint a sine around the middle of its usable
    range, the same motion in angle whichever way its ticks count), by turning the servos'
    horns. Without a
    trace: a dry run may last hours. A spring-back gripper (powered, weakly) is squeezed like
    the limp joints."""

    def __init__(self, leader: Arm, amplitude: float = 0.35, period: float = 6.0) -> None:
        self.leader = leader
        wire = leader.bus.sim
        if wire is None:
            raise ConfigError("the scripted hand needs the simulated bus")
        wire.record_trace = False
        self.wire = wire
        self.amplitude = amplitude
        self.period = period
        gripper = leader.config.gripper
        self.weak = ([leader.joints.ids[leader.joints.index(gripper.name)]]
                     if gripper is not None else [])
        self.t0: float | None = None
        self.hand: Hand | None = None

    def spans(self) -> list[Span]:
        """Each joint's usable range in ticks (each end rounded to its tick, as a goal is: a
        joint resting on its end stays there), its home where the horn is now (inside that
        range), and its sense the sign of ticks per radian."""
        jm = self.leader.joints
        a, b = jm.raw_ticks(jm.lower), jm.raw_ticks(jm.upper)
        out = []
        for k, sid in enumerate(jm.ids):
            lo, hi = round(min(a[k], b[k])), round(max(a[k], b[k]))
            here = self.wire.servo(sid).get("present_position")
            out.append(Span(sid, lo, hi, min(max(here, lo), hi),
                            sense=1 if jm.sign[k] * jm.scale[k] > 0 else -1))
        return out

    def __call__(self, t: float) -> None:
        if self.hand is None or self.t0 is None:  # the first call: the hand takes hold
            self.t0 = t
            self.hand = Hand(self.wire, self.spans(), weak=self.weak)
        self.hand.place(leader_pose(self.hand.spans, t - self.t0, self.amplitude, self.period))
