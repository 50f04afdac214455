"""``calibrate --dry-run --hand``: the calibration tried end to end on the emulated arm, with a
scripted person (``armctl.bus.sim.hand.Hand``) who holds the arm, puts it in the zero pose,
shows each joint's positive direction, sweeps every joint to both ends and back, and presses
Enter, while the flow runs exactly as it does on a real arm.

The hand has to know which question is on the screen (zero pose, which joint's direction, the
range), so it lives in the calibrating process, as the ``Operator`` the flow talks to: a hand
beside ``armctl sim-bus`` in another process cannot see the prompt, and would record a random
direction for a joint it happened to be moving the other way.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from armctl.bus.sim.hand import Hand, Span
from armctl.bus.sim.hand_remote import RemoteHand
from armctl.calibration.flow import SUPPORT
from armctl.errors import ConfigError
from armctl.plan.model import joint_of

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.config.loader import ArmConfig, JointConfig

#: how far the hand turns a joint to show its positive direction (ticks; the flow needs 20)
NUDGE_TICKS = 120


def _tpt(j: JointConfig) -> float:
    return joint_of(j).ticks_per_turn


def _ticks(j: JointConfig, rad: float) -> float:
    return j.zero_ticks + j.direction * rad * _tpt(j) / math.tau


def spans(cfg: ArmConfig) -> list[Span]:
    """Each joint's configured range, in ticks, and its zero as home: where the hand takes it
    (the emulated servos have no end stops: the config's range is the arm's)."""
    out = []
    for j in cfg.joints:
        a, b = _ticks(j, j.min_rad), _ticks(j, j.max_rad)
        lo, hi = math.ceil(min(a, b)), math.floor(max(a, b))
        out.append(Span(j.servo_id, lo, hi, min(max(j.zero_ticks, lo), hi)))
    return out


class HandOperator:
    """The flow's ``Operator``: says everything through ``write`` and answers with the hand.
    ``save``: the answer to "Save?" (a dry run of a real arm's config saves only to --output)."""

    def __init__(self, cfg: ArmConfig, bus: Bus, write: Callable[[str], None], *,
                 save: bool, remote: str | None = None) -> None:
        self.cfg = cfg
        self.hand: Hand | RemoteHand
        if remote is not None:  # sim-bus --hand in another process, told over its socket
            self.hand = RemoteHand(remote, spans(cfg))
        else:
            wire = bus.sim
            if wire is None:
                raise ConfigError("the scripted hand moves emulated servos",
                                  hint="add dry_run=True (or use a config with backend = "
                                  "'sim'), or hand_at=SOCKET for a hand sim-bus serves",
                                  param=("dry_run", "hand_at"))
            self.hand = Hand(wire, spans(cfg))
        self.write = write
        self.save = save

    def say(self, text: str) -> None:
        self.write(text)

    def confirm(self, question: str) -> bool:
        self.write(f"{question} [y/N] {'yes' if self.save else 'no'} (the scripted hand)")
        return self.save

    def _act(self, prompt: str, sample: Callable[[], str]) -> None:
        names = [j.name for j in self.cfg.joints]
        if prompt.endswith(SUPPORT):
            self.write("hand: holding the arm")
        elif "zero pose" in prompt:
            self.write("hand: the zero pose (every joint at its configured zero)")
            self.hand.home()
        elif "positive direction" in prompt:
            name = next(n for n in names if f" {n} " in prompt)
            j = self.cfg.joint(name)
            self.write(f"hand: {name} {NUDGE_TICKS} ticks in its configured positive direction")
            self.hand.nudge(j.servo_id, j.direction * NUDGE_TICKS)
        elif "whole range" in prompt:
            self.write("hand: every joint to both ends of its configured range and back")
            self.hand.sweep(sample)
        elif "fully OPEN" in prompt or "fully CLOSED" in prompt:
            j = next(j for j in self.cfg.joints if j.role == "gripper")
            rad = j.open_rad if "fully OPEN" in prompt else j.closed_rad
            span = next(s for s in self.hand.spans if s.servo_id == j.servo_id)
            target = _ticks(j, rad if rad is not None else 0.0)
            self.hand.place({j.servo_id: min(max(target, span.lo), span.hi)})
        if self.hand.skipped:
            raise ConfigError(f"the scripted hand cannot turn servo(s) "
                              f"{sorted(self.hand.skipped)}: their torque is on")

    def wait_for_enter(self, prompt: str, sample: Callable[[], str]) -> None:
        self.write(prompt)
        sample()
        self._act(prompt, sample)
        table = sample()
        self.write(table)
        self.write("hand: Enter")
        sample()
