"""``armctl calibrate --check``: does the config still describe these servos? Reads only.

Per joint: does the servo answer, is it the configured model, is its homing offset the one the
config was calibrated with, and is its present reading inside the recorded range (with two ticks
of slack: a joint driven to its limit can rest a tick or two past it)? A reading outside the range
means the horn slipped, the servo was swapped or re-homed, or the arm was calibrated elsewhere.
Nothing is written: not torque, not goals, not EEPROM (a test checks the wire for it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from armctl.bus.models import model_by_name
from armctl.calibration.gate import calibrate_command, ranges_known  # re-exported (__all__)
from armctl.errors import BusError, UnknownModelError
from armctl.numfmt import apart
from armctl.plan.joints import span_degrees
from armctl.plan.model import joint_map

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.config.loader import ArmConfig

SLACK_TICKS = 2


@dataclass
class JointCheck:
    name: str
    servo_id: int
    answering: bool = False
    model_ok: bool = False
    ticks: int | None = None
    angle_deg: float | None = None
    in_range: bool = False
    homing_offset: int | None = None
    offset_ok: bool = True
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def as_dict(self) -> dict[str, Any]:
        return {
            "joint": self.name, "servo_id": self.servo_id, "answering": self.answering,
            "model_ok": self.model_ok, "ticks": self.ticks,
            "angle_deg": None if self.angle_deg is None else round(self.angle_deg, 2),
            "in_range": self.in_range, "homing_offset": self.homing_offset,
            "ok": self.ok, "problems": list(self.problems),
        }


def check(cfg: ArmConfig, bus: Bus) -> list[JointCheck]:
    out = []
    for j, spec in zip(cfg.joints, joint_map(cfg.joints).joints, strict=True):
        c = JointCheck(j.name, j.servo_id)
        out.append(c)
        model = model_by_name(j.model)
        try:
            bus.check_model(j.servo_id, model, who=f"servo id {j.servo_id}")
        except UnknownModelError as exc:
            c.answering = True
            c.problems.append(exc.message)
            continue
        except BusError as exc:
            c.problems.append(f"not answering ({exc.message})")
            continue
        c.answering = True
        c.model_ok = True
        try:
            if "homing_offset" in model.registers:
                c.homing_offset = bus.read(j.servo_id, "homing_offset")
                expected = j.homing_offset if j.homing_offset is not None else 0
                if c.homing_offset != expected:
                    c.offset_ok = False
                    c.problems.append(f"homing offset is {c.homing_offset}, the config was "
                                      f"calibrated with {expected}")
            c.ticks = bus.read(j.servo_id, "present_position")
        except BusError as exc:
            c.problems.append(f"read failed ({exc.message})")
            continue
        c.angle_deg = spec.degrees(c.ticks)
        slack = span_degrees(SLACK_TICKS, spec.ticks_per_turn)
        lo, hi = math.degrees(j.min_rad), math.degrees(j.max_rad)
        c.in_range = lo - slack <= c.angle_deg <= hi + slack
        if not c.in_range:
            d = apart(c.angle_deg, (lo, hi))
            c.problems.append(f"reads {c.angle_deg:.{d}f} deg ({c.ticks} ticks), outside its "
                              f"recorded range {lo:.{d}f}..{hi:.{d}f} deg")
    return out


def report(checks: list[JointCheck]) -> str:
    lines = [f"  {'joint':<14} {'id':>3} {'ticks':>6} {'deg':>8}  status"]
    for c in checks:
        ticks = "-" if c.ticks is None else str(c.ticks)
        deg = "-" if c.angle_deg is None else f"{c.angle_deg:.1f}"
        status = "ok" if c.ok else "; ".join(c.problems)
        lines.append(f"  {c.name:<14} {c.servo_id:>3} {ticks:>6} {deg:>8}  {status}")
    return "\n".join(lines)


__all__ = ["JointCheck", "calibrate_command", "check", "ranges_known", "report"]
