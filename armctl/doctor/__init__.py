"""``armctl doctor``: the things that usually go wrong with a servo arm, checked one by one.

Each check is data (a ``Check``: name, status, message, a one-line fix) so the CLI can print it or
emit it as JSON, and tests can assert on it. The checks follow the order a user meets the problems
in: the device node, its permissions, other programs holding it (armctl's own advisory lock, any
process with the device open, brltty), the USB adapter's latency timer, then the servos themselves
(answering at the configured baud rate with the configured model, supply voltage, temperature and
hardware error flags).

Doctor only reads: it pings and reads registers, never writes a goal, torque or EEPROM value, so it
is safe to run on an arm in any state.

Where the host is looked at (``/sys``, ``/proc``, the permission check) is injectable through
``Host`` so tests can build a fake tree in a temporary directory; on the simulated bus the port
checks are skipped (with a note saying so) and the servo checks run against the emulated servos.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

# the connect module, not its names: the bus factory is looked up at each call, so a caller (a
# test, a tool) that puts its own ``connect.make_bus`` in place is used here too
from armctl.arm import connect
from armctl.bus.discovery import no_port_hint
from armctl.doctor.checks import Check, Host, Report
from armctl.doctor.port import (
    check_brltty,
    check_latency,
    check_port_access,
    check_port_exists,
    check_port_holders,
    check_port_lock,
    port_checks,
    port_holders,
)
from armctl.doctor.servos import check_servo, find_baudrate, fix_return_delays, servo_checks
from armctl.errors import ArmError, BusError, PortBusyError

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.config.loader import ArmConfig


def run(
    cfg: ArmConfig,
    *,
    port: str | None = None,
    simulate: bool = False,
    host: Host | None = None,
    bus: Bus | None = None,
    fix_return_delay: Callable[[str], bool] | None = None,
    trace: Callable[[str, bytes], None] | None = None,
) -> Report:
    """Every check for the arm ``cfg`` describes. ``bus`` (unopened) replaces the one the config
    would build, e.g. a simulated bus a test has injected faults into; doctor opens and closes it.
    ``fix_return_delay``: ask (prompt -> yes?) to set slow return delays to 0 after the checks.
    ``trace`` sees every packet (``--trace``).
    """

    host = host or Host()
    simulated = connect.is_simulated(cfg, simulate) if bus is None else bus.simulated
    device = port or cfg.bus.port
    checks: list[Check] = []
    if simulated:
        why = "--dry-run" if simulate else "backend = sim"
        checks.append(Check("port", "skip", f"simulated bus ({why}): no serial port to check; "
                            "the servo checks run against the emulated servos"))
    elif not device:
        checks.append(Check("port", "fail", f"no serial port configured for arm {cfg.name!r}",
                            no_port_hint(extra="or set bus.port in the config")))
        return Report(checks, cfg.name, None, simulated)
    else:
        checks.extend(port_checks(device, host, cfg.bus.latency_ms))
        if not all(c.passed or c.name in ("latency", "brltty") for c in checks):
            # a slow latency timer or a brltty next to another adapter still lets servos answer
            checks.append(Check("servos", "skip", "servos not checked: fix the port first"))
            return Report(checks, cfg.name, device, simulated)
    try:
        the_bus = bus if bus is not None else connect.make_bus(cfg, port=port,
                                                                simulate=simulate, trace=trace)
        if trace is not None:
            the_bus.tap = trace
    except ArmError as exc:
        checks.append(Check("bus", "fail", f"cannot set up the bus: {exc.message}",
                            exc.hint or "check the config's [bus] table"))
        return Report(checks, cfg.name, device, simulated)
    try:
        the_bus.open()
    except PortBusyError as exc:
        checks.append(Check("bus", "fail", exc.message, exc.hint))
        return Report(checks, cfg.name, device, simulated)
    except BusError as exc:
        checks.append(Check("bus", "fail", f"cannot open the bus: {exc.message}",
                            exc.hint or "check the port"))
        return Report(checks, cfg.name, device, simulated)
    try:
        checks.extend(servo_checks(the_bus, cfg))
        if fix_return_delay is not None:
            fixes = fix_return_delays(the_bus, cfg, fix_return_delay)
            fixed = {c.name.removesuffix(" fix") for c in fixes if c.status == "ok"}
            checks = [c for c in checks if c.name not in fixed] + fixes
    except BusError as exc:  # the port vanished part-way
        checks.append(Check("bus", "fail", exc.message, exc.hint or "check the cable"))
    finally:
        the_bus.close()
    return Report(checks, cfg.name, None if simulated else device, simulated)


__all__ = [
    "Check",
    "Host",
    "Report",
    "check_brltty",
    "check_latency",
    "check_port_access",
    "check_port_exists",
    "check_port_holders",
    "check_port_lock",
    "check_servo",
    "find_baudrate",
    "port_checks",
    "port_holders",
    "run",
    "servo_checks",
]
