"""A bus's settings, every default with them, and the one way from them to ``create_bus``.

A config's ``[bus]`` section (``armctl.config.loader``) and the bus tools' options without a config
(``--backend``, ``--port``, ``--baudrate``, ``--protocol``) both come down to a ``BusSettings``;
``build_bus`` turns one into an unopened bus. The defaults (speed, protocol, retries, the adapter's
latency timer) are decided in ``armctl.bus.defaults`` and nowhere else: the backends' keyword
defaults are those constants, so a bus built by hand gets the same values.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from armctl.bus import create_bus
from armctl.bus.defaults import (
    DEFAULT_BAUDRATE,
    DEFAULT_LATENCY_MS,
    DEFAULT_RETRIES,
    protocol_for,
)
from armctl.bus.discovery import no_port_error

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.clock import Clock

@dataclass(frozen=True)
class BusSettings:
    """What a bus is: ``backend`` (a name of ``armctl.bus.BACKENDS``), the servo ``family``
    ("dynamixel" or "feetech"; for ``sim``: what is emulated), and how to talk to it.
    ``protocol`` is resolved on construction (``protocol_for``)."""

    backend: str
    family: str
    port: str | None = None
    baudrate: int = DEFAULT_BAUDRATE
    protocol: float | None = None  # Dynamixel 1.0 / 2.0; None for Feetech
    retries: int = DEFAULT_RETRIES
    latency_ms: float = DEFAULT_LATENCY_MS

    def __post_init__(self) -> None:
        object.__setattr__(self, "protocol", protocol_for(self.family, self.protocol))


def build_bus(
    settings: BusSettings,
    *,
    servos: Mapping[int, str] | None = None,
    port: str | None = None,
    simulate: bool = False,
    clock: Clock | None = None,
) -> Bus:
    """The unopened bus ``settings`` describe, with ``servos`` (id -> model) on it. ``port``
    overrides the settings' device; ``simulate`` (or ``backend = "sim"``) emulates ``servos`` on
    a ``SimWire`` instead (``clock``: its time). A real bus needs a port: the caller says what
    to do without one."""

    if simulate or settings.backend == "sim":
        return create_bus("sim", family=settings.family, protocol=settings.protocol,
                          servos=dict(servos or {}), baudrate=settings.baudrate, clock=clock,
                          retries=settings.retries)
    device = port or settings.port
    if not device:
        raise no_port_error("no serial port given")
    kwargs: dict[str, object] = {
        "port": device,
        "baudrate": settings.baudrate,
        "servos": dict(servos or {}),
        "retries": settings.retries,
        "latency_ms": settings.latency_ms,
    }
    if settings.family == "dynamixel":
        kwargs["protocol"] = settings.protocol
    if clock is not None:
        kwargs["clock"] = clock
    return create_bus(settings.family, **kwargs)


__all__ = ["BusSettings", "build_bus"]
