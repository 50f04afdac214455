"""The leader gripper's spring-back: a trigger that opens again when the hand lets go.

A leader arm's torque is off, so its gripper stays wherever the fingers left it. Where the servo
allows it, teleop can instead keep the leader's gripper servo powered *weakly* holding its open
position: the fingers squeeze it closed against a gentle force, and it springs back open when they
let go. This is what LeRobot does for the Koch leader (its gripper servo in current-based
position mode, the goal the open position); armctl does it with the force limit the grasp already
uses (``armctl.grasp.limit_register``):

* Feetech STS/SMS (the SO-101 leader): ``torque_limit``, a RAM register (the firmware resets it to
  ``max_torque_limit`` at power-up);
* Dynamixel X in current-based position mode (operating mode 5, as LeRobot sets the Koch
  leader's gripper): ``goal_current`` (RAM). The mode itself is an EEPROM setting, which armctl
  does not change behind the user's back;
* Dynamixel X in another mode (the XL430 has no current sensing): ``goal_pwm`` (RAM), the same
  bound on output;
* a servo with none of these is refused, saying so.

Off by default; on with the *leader* config's ``[teleop] gripper_spring_pct`` (the holding force
in percent of the servo's stall torque, 1 to 50). Everything is undone on every way out of a
session (the end, Ctrl-C, a fault): the gripper's torque off first (so restoring the full limit
cannot make it jerk), then the limit back to the value read before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from armctl.arm.grasp import limit_register, set_force
from armctl.errors import ArmError, ConfigError, UnsupportedError

if TYPE_CHECKING:
    from armctl.arm.core import Arm
    from armctl.config.loader import ArmConfig

KEY = "gripper_spring_pct"
MAX_PCT = 50.0  # a spring, not a grip: above this the trigger would fight the hand


def spring_fraction(leader: ArmConfig) -> float | None:
    """The leader config's spring-back force (a fraction of stall torque), or None (off)."""
    table: Any = leader.teleop
    if KEY not in table:
        return None
    value = table[KEY]
    where = str(leader.path) if leader.path else None
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or not (value == 0 or 1 <= value <= MAX_PCT):
        raise ConfigError(f"must be 0 (off) or a percentage from 1 to {MAX_PCT:g}",
                          path=where, key=f"teleop.{KEY}")
    if value == 0:
        return None
    if leader.gripper is None:
        raise ConfigError("the leader arm has no gripper joint to spring back", path=where,
                          key=f"teleop.{KEY}")
    return float(value) / 100.0


@dataclass
class Spring:
    """A leader gripper holding its open position weakly, and what to put back."""

    arm: Arm
    servo_id: int
    register: str  # torque_limit, goal_current or goal_pwm
    saved: int  # its value before
    open_tick: int
    value: int  # the limit written
    released: bool = False

    def release(self) -> list[str]:
        """Torque off, then the limit back; every step tried. Returns what failed (empty:
        all restored), for the caller to report: this runs while another error may be on its
        way out, which it must not replace."""
        if self.released:
            return []
        self.released = True
        bus = self.arm.bus
        failed = []
        try:
            bus.set_torque([self.servo_id], False)
        except ArmError as exc:
            failed.append(f"torque off: {exc.message}")
        try:
            bus.write(self.servo_id, self.register, self.saved)
            if bus.read(self.servo_id, self.register) != self.saved:
                failed.append(f"{self.register} does not read back {self.saved}")
        except ArmError as exc:
            failed.append(f"{self.register} back to {self.saved}: {exc.message}")
        return failed


def engage_spring(leader: Arm, fraction: float) -> Spring:
    """The leader's gripper servo: its force limit down to ``fraction`` (verified by reading it
    back), then torque on with the open position as its goal."""

    g = leader.config.gripper
    assert g is not None and g.open_rad is not None  # spring_fraction checked
    bus = leader.bus
    sid = g.servo_id
    model = bus.model_of(sid)
    try:
        reg = limit_register(model, bus, sid)
    except UnsupportedError:
        mode = ""
        if "goal_current" in model.registers:
            mode = ("; it has current-based position mode (operating mode 5), an EEPROM "
                    "setting: set it once with torque off (e.g. the Dynamixel Wizard), or")
        raise UnsupportedError(
            f"the leader's gripper (servo {sid}, {model.name}) cannot spring back: armctl "
            f"can set no force limit on it{mode}",
            servo_id=sid,
            hint=f"remove teleop.{KEY} from the leader's config",
        ) from None
    j = leader.joints.index(g.name)
    jm = leader.joints
    zero, gain = jm.gains()
    tick = round(zero[j] + gain[j] * g.open_rad)
    if not jm.tick_lo[j] <= tick <= jm.tick_hi[j]:
        raise ConfigError(f"the leader gripper's open position ({tick} ticks) is outside its "
                          "servo's range", path=str(leader.config.path or "") or None)
    saved = bus.read(sid, reg)
    value = set_force(bus, model, sid, reg, fraction)
    spring = Spring(leader, sid, reg, saved, tick, value)
    try:
        bus.engage({sid: tick})  # torque on, the goal the open position: it eases open
    except BaseException:
        spring.release()
        raise
    return spring
