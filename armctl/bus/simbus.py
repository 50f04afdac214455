"""``backend = "sim"``: the real Dynamixel or Feetech backend, running on emulated servos.

There is no simulated *bus class*: the bus is the very ``DynamixelBus``/``FeetechBus`` that drives
hardware, with a ``SimWire`` in place of the serial port, so a test or a dry run exercises the SDK
calls, packet framing, retries and error translation that a real arm would. ``bus.sim`` is the wire:
tests reach the emulated servos, the packet trace and the fault injection through it; ``bus.clock``
is the wire's clock (the emulated servos move in its time).
"""

# lazy imports: a simulated bus loads only its own family's backend and vendor SDK
# (dynamixel +57 ms, feetech +52 ms CPU; scripts/bench_lazy_imports.py)

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from armctl.bus.defaults import DEFAULT_BAUDRATE, DEFAULT_RETRIES, protocol_for
from armctl.bus.sim import SimWire
from armctl.errors import ConfigError

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.clock import Clock

# A SimWire answers the moment it is written to, so a reply that has not arrived never will:
# waiting the adapter's 16 ms latency twice (the SDK default) would only slow fault tests down.
SIM_LATENCY_MS = 0.0


def create_sim_bus(
    family: str,
    *,
    protocol: float | None = None,
    servos: Mapping[int, str],
    baudrate: int = DEFAULT_BAUDRATE,
    port: str = "sim",
    clock: Clock | None = None,
    retries: int = DEFAULT_RETRIES,
) -> Bus:
    """A bus of ``family`` ("dynamixel" or "feetech") over emulated ``servos`` (id -> model).

    ``protocol`` is Dynamixel's 1.0 or 2.0 (default: ``protocol_for``); Feetech takes none.
    The bus is not open.
    """

    fam = family.strip().lower()
    if fam == "dynamixel":
        from armctl.bus.sdk.dynamixel import DynamixelBus

        proto = protocol_for(fam, protocol)
        assert proto is not None
        wire = SimWire(family=fam, protocol=proto, servos=dict(servos), clock=clock,
                       baudrate=baudrate, port=port)
        bus: Bus = DynamixelBus(port, baudrate, protocol=proto, servos=servos, retries=retries,
                                serial=wire, latency_ms=SIM_LATENCY_MS, clock=wire.clock)
    elif fam == "feetech":
        from armctl.bus.sdk.feetech import FeetechBus

        if protocol not in (None, 0, 1, 1.0):
            raise ConfigError(f"Feetech buses have no protocol {protocol!r}; leave it unset",
                              key="bus.protocol")
        wire = SimWire(family=fam, protocol=None, servos=dict(servos), clock=clock,
                       baudrate=baudrate, port=port)
        bus = FeetechBus(port, baudrate, servos=servos, retries=retries, serial=wire,
                         latency_ms=SIM_LATENCY_MS, clock=wire.clock)
    else:
        raise ConfigError(f"unknown servo family {family!r}", key="bus.family",
                          hint="use dynamixel or feetech")
    bus.sim = wire
    return bus


__all__ = ["SIM_LATENCY_MS", "create_sim_bus"]
