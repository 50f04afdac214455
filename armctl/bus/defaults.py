"""The bus's defaults, decided once: speed, retries, the adapter's latency timer, protocols.

A leaf (it imports nothing of armctl), so the pure codec (``bus.protocol``), the emulator
(``bus.sim``), the transports and ``bus.settings`` all take their defaults from one home without
importing each other.
"""

from __future__ import annotations

#: the factory speed of Feetech and AX servos, and what armctl's shipped configs use
DEFAULT_BAUDRATE = 1_000_000
#: retries of a timed-out or corrupt transaction (``bounds.RETRIES`` is the allowed range)
DEFAULT_RETRIES = 2
#: the USB adapter's latency timer (ms): reply timeouts are sized from it; 16 is the FTDI default,
#: 1 what servo control wants (see ``armctl doctor``)
DEFAULT_LATENCY_MS = 16.0
#: the Dynamixel protocols there are, and the one a bus speaks unless told otherwise (X series)
DYNAMIXEL_PROTOCOLS = (1.0, 2.0)
DYNAMIXEL_PROTOCOL = 2.0


def protocol_for(family: str, protocol: float | None) -> float | None:
    """The protocol a bus of ``family`` speaks: Dynamixel's given one, else 2.0; Feetech has a
    single protocol, None. Whether a given protocol exists is the caller's check."""
    if family == "dynamixel":
        return DYNAMIXEL_PROTOCOL if protocol is None else float(protocol)
    return None
