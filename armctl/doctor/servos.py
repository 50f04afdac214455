"""Servo checks: each configured servo answers at the configured speed with the configured model
(else: where it was found), and its supply voltage, temperature and error flags are fine."""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from armctl.bus.models import model_by_name
from armctl.doctor.checks import FLAG_FIX, TEMPERATURE_MARGIN, Check
from armctl.errors import (
    BusError,
    BusTimeoutError,
    ConfigError,
    CorruptReplyError,
    UnknownModelError,
)

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.bus.models import ModelTable
    from armctl.config.loader import ArmConfig, JointConfig

log = logging.getLogger(__name__)


def _joint_label(j: JointConfig) -> str:
    return f"joint {j.name!r} (id {j.servo_id})"


def find_baudrate(bus: Bus, servo_id: int, model: ModelTable, configured: int) -> int | None:
    """The baud rate (other than ``configured``) at which ``servo_id`` answers, if any.

    Leaves the bus at ``configured``.
    """
    rates = [b for b in (bus.BAUDRATES or ()) if b != configured]
    supported = set(model.baud_rates.values())
    if supported:
        rates = [b for b in rates if b in supported]
    found: int | None = None
    try:
        for rate in rates:
            try:
                bus.set_baudrate(rate)
            except ConfigError:
                continue
            if bus.scan([servo_id]):
                found = rate
                break
    finally:
        bus.set_baudrate(configured)
    return found


def check_servo(bus: Bus, cfg: ArmConfig, j: JointConfig) -> list[Check]:
    """Answers with the right model; then voltage, temperature and error flags."""

    name = f"servo {j.name}"
    label = _joint_label(j)
    expected = model_by_name(j.model)
    baud = cfg.bus.baudrate
    try:
        bus.check_model(j.servo_id, expected, who=label,
                        hint="fix the joint's model in the config, or give this servo another id")
    except UnknownModelError as exc:
        return [Check(name, "fail", exc.message, exc.hint or "")]
    except BusTimeoutError:
        try:
            elsewhere = find_baudrate(bus, j.servo_id, expected, baud)
        except BusError as exc:
            return [Check(name, "fail", f"{label} does not answer at {baud} bps; scanning other "
                          f"baud rates failed: {exc.message}", "check the cable and the port")]
        if elsewhere is not None:
            return [Check(name, "fail", f"{label} does not answer at {baud} bps but answers at "
                          f"{elsewhere} bps",
                          f"set bus.baudrate = {elsewhere} in the config, or set the servo's "
                          f"baud rate to {baud} with the vendor's tool")]
        return [Check(name, "fail", f"{label} does not answer at {baud} bps or at any other baud "
                      f"rate {expected.name} supports",
                      "check its power, cable and id (armctl scan --all-baudrates)")]
    except CorruptReplyError as exc:
        return [Check(name, "fail", f"{label}: replies are corrupt: {exc.message}",
                      "check the cable, the adapter and its ground; lower the baud rate")]
    except BusError as exc:
        return [Check(name, "fail", f"{label}: {exc.message}", exc.hint or "check the bus")]
    checks = [Check(name, "ok", f"{label} answers at {baud} bps: {expected.name}")]
    try:
        status = bus.read_status(j.servo_id)
    except BusError as exc:
        checks.append(Check(f"{name} status", "fail", f"{label}: cannot read its status: "
                            f"{exc.message}", exc.hint or "check the cable"))
        return checks
    checks.append(_voltage_check(name, label, expected, status.voltage))
    checks.append(_temperature_check(name, label, expected, status.temperature))
    checks.append(_flags_check(name, label, expected, status.error_flags))
    checks.append(_return_delay_check(bus, name, label, j))
    return checks


def _return_delay_check(bus: Bus, name: str, label: str, j: JointConfig) -> Check:
    """Factory Dynamixels wait 500 us before every reply: six of them add 3 ms to each sync
    read, capping a control loop near 220 Hz at 1 Mbps. LeRobot sets it to 0 for this reason."""
    check = f"{name} return delay"
    model = bus.model_of(j.servo_id)
    reg = model.registers.get("return_delay")
    if reg is None:
        return Check(check, "skip", f"{model.name} has no return delay register")
    try:
        us = bus.read_unit(j.servo_id, "return_delay") * 1e6
    except BusError as exc:
        return Check(check, "warn", f"{label}: cannot read its return delay: {exc.message}",
                     exc.hint or "check the cable")
    if us == 0:
        return Check(check, "ok", f"{label}: return delay 0 us")
    return Check(check, "warn",
                 f"{label}: return delay {us:.0f} us (every reply waits that long; six servos "
                 f"add {6 * us / 1000:.1f} ms to each sync read)",
                 "armctl --config CONFIG doctor --fix-return-delay (sets it to 0 us in EEPROM, "
                 "asks first, verified by reading back; torque must be off)")


def fix_return_delays(bus: Bus, cfg: ArmConfig, confirm: Callable[[str], bool]) -> list[Check]:
    """Offer to set every servo's return delay to its minimum (0 us), as LeRobot does; each
    write goes through ``Bus.write_eeprom`` (torque must be off; verified by reading back)."""
    slow: list[JointConfig] = []
    for j in cfg.joints:
        if "return_delay" not in bus.model_of(j.servo_id).registers:
            continue
        try:
            if bus.read(j.servo_id, "return_delay") > 0:
                slow.append(j)
        except BusError as exc:
            log.debug("return delay of %s: %s", j.name, exc)
    if not slow:
        return []
    names = ", ".join(f"{j.name} (id {j.servo_id})" for j in slow)
    if not confirm(f"Set the return delay of {names} to 0 us? (an EEPROM write, read back)"):
        return [Check("return delay fix", "skip", "declined: nothing written")]
    out: list[Check] = []
    for j in slow:
        try:
            bus.write_eeprom(j.servo_id, "return_delay", 0)
        except BusError as exc:
            out.append(Check(f"servo {j.name} return delay fix", "fail",
                             f"{_joint_label(j)}: {exc.message}", exc.hint or "check the bus"))
            continue
        out.append(Check(f"servo {j.name} return delay fix", "ok",
                         f"{_joint_label(j)}: return delay set to 0 us (read back)"))
    return out


def _voltage_check(name: str, label: str, model: ModelTable, volts: float | None) -> Check:
    lo, hi = model.voltage_min, model.voltage_max
    if volts is None:
        return Check(f"{name} voltage", "skip", f"{model.name} does not report its voltage")
    if lo is None or hi is None:
        return Check(f"{name} voltage", "skip", f"{label}: {volts:.1f} V (no rated range in the "
                     f"{model.name} table)")
    if lo <= volts <= hi:
        return Check(f"{name} voltage", "ok", f"{label}: {volts:.1f} V (rated {lo:g}..{hi:g} V)")
    side = "below" if volts < lo else "above"
    return Check(f"{name} voltage", "fail",
                 f"{label}: input voltage {volts:.1f} V is {side} the {model.name}'s rated "
                 f"{lo:g}..{hi:g} V",
                 f"use a {lo:g}..{hi:g} V supply for this servo")


def _temperature_check(name: str, label: str, model: ModelTable, temp: float | None) -> Check:
    limit = model.temperature_max
    if temp is None:
        return Check(f"{name} temperature", "skip",
                     f"{model.name} does not report its temperature")
    if limit is None:
        return Check(f"{name} temperature", "skip", f"{label}: {temp:.0f} C (no limit in the "
                     f"{model.name} table)")
    if temp > limit:
        return Check(f"{name} temperature", "fail",
                     f"{label}: {temp:.0f} C is above the {model.name}'s limit of {limit:g} C",
                     "switch torque off and let it cool; reduce the load or the duty cycle")
    if temp > limit - TEMPERATURE_MARGIN:
        return Check(f"{name} temperature", "warn",
                     f"{label}: {temp:.0f} C is close to the {model.name}'s limit of {limit:g} C",
                     "let it cool; reduce the load or the duty cycle")
    return Check(f"{name} temperature", "ok", f"{label}: {temp:.0f} C (limit {limit:g} C)")


def _flags_check(name: str, label: str, model: ModelTable, flags: Sequence[str]) -> Check:
    if not flags:
        return Check(f"{name} errors", "ok", f"{label}: no hardware error flags")
    fixes = [FLAG_FIX[f] for f in flags if f in FLAG_FIX]
    fix = "; ".join(dict.fromkeys(fixes)) or "remove the cause"
    return Check(f"{name} errors", "fail",
                 f"{label} reports hardware error: {', '.join(flags)}",
                 f"{fix}, then power-cycle the servo (the flag stays set until then)")


def servo_checks(bus: Bus, cfg: ArmConfig) -> list[Check]:
    out: list[Check] = []
    for j in cfg.joints:
        out.extend(check_servo(bus, cfg, j))
    return out


# ------------------------------------------------------------------------------ everything


