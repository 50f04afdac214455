"""The one place where vendor SDK result codes and status error bytes become typed armctl errors.

The two SDKs number their results differently (Dynamixel: timeout -3001, corrupt -3002; Feetech: -6,
-7) and say nothing about which servo failed; every backend call goes through ``comm_error`` so a
caller always gets the same ``BusTimeoutError(servo_id=...)`` whichever vendor is on the bus.

Status error bytes are decoded here too: protocol 2.0 sends an error *number* plus an alert bit that
means "read Hardware Error Status"; protocol 1.0 and Feetech send a bit field. Flag names come from
the model table (``error_bits``, ``hardware_error_bits``) so ``armctl status`` and the exception
speak the manual's words.
"""

from __future__ import annotations

from collections.abc import Mapping

from armctl.bus.models import ModelTable
from armctl.errors import (
    BusError,
    BusTimeoutError,
    CorruptReplyError,
    HardwareError,
    PortUnavailableError,
    ServoError,
    UnsupportedError,
)

# Result codes, copied from dynamixel_sdk/robotis_def.py and scservo_sdk/scservo_def.py (so this
# module, and the CLI error path, never import an SDK).
_DXL: dict[int, tuple[type[BusError], str]] = {
    -1000: (BusError, "the port is already in use by another transaction (SDK is_using flag)"),
    -1001: (PortUnavailableError, "failed to transmit the instruction packet"),
    -1002: (BusTimeoutError, "failed to get a status packet"),
    -2000: (BusError, "the instruction packet is malformed (too long?)"),
    -3000: (BusTimeoutError, "still receiving the status packet"),
    -3001: (BusTimeoutError, "no status packet (timed out)"),
    -3002: (CorruptReplyError, "corrupt status packet (bad CRC/checksum or length)"),
    -9000: (UnsupportedError, "the protocol does not support this instruction"),
}
_FEETECH: dict[int, tuple[type[BusError], str]] = {
    -1: (BusError, "the port is already in use by another transaction (SDK is_using flag)"),
    -2: (PortUnavailableError, "failed to transmit the instruction packet"),
    -3: (BusTimeoutError, "failed to get a status packet"),
    -4: (BusError, "the instruction packet is malformed (too long?)"),
    -5: (BusTimeoutError, "still receiving the status packet"),
    -6: (BusTimeoutError, "no status packet (timed out)"),
    -7: (CorruptReplyError, "corrupt status packet (bad checksum or length)"),
    -9: (UnsupportedError, "the protocol does not support this instruction"),
}
RESULT_TABLES: dict[str, Mapping[int, tuple[type[BusError], str]]] = {
    "dynamixel": _DXL,
    "feetech": _FEETECH,
}

# Protocol 2.0 status error numbers (low 7 bits of the error byte), from the e-manual and
# protocol2_packet_handler.py ERRNUM_*; the top bit is the hardware alert.
PROTOCOL2_ERRORS: dict[int, str] = {
    1: "result_fail",
    2: "instruction",
    3: "crc",
    4: "data_range",
    5: "data_length",
    6: "data_limit",
    7: "access",
}
PROTOCOL2_ALERT = 0x80

# Fallback bit names where a model table lists none (protocol1_packet_handler.py ERRBIT_*,
# scservo_sdk/protocol_packet_handler.py ERRBIT_*).
PROTOCOL1_BITS: dict[int, str] = {
    1: "input_voltage",
    2: "angle_limit",
    4: "overheating",
    8: "range",
    16: "checksum",
    32: "overload",
    64: "instruction",
}
FEETECH_BITS: dict[int, str] = {
    1: "input_voltage",
    2: "angle_sensor",
    4: "overheating",
    8: "overcurrent",
    32: "overload",
}

# Flags that say the *command* was bad, not the servo: ServoError; all others: HardwareError.
PROTOCOL_FLAGS = frozenset(
    {"angle_limit", "range", "checksum", "instruction", *PROTOCOL2_ERRORS.values()}
)


def comm_error(
    vendor: str, result: int, servo_id: int | None, what: str
) -> BusError:
    """The typed error for an SDK result code; ``what`` says which transaction ("read of id")."""
    cls, text = RESULT_TABLES[vendor].get(result, (BusError, f"SDK result code {result}"))
    who = f"servo {servo_id}" if servo_id is not None else "bus"
    return cls(f"{who}: {text} during {what}", servo_id=servo_id)


def port_vanished(port: str, exc: BaseException) -> PortUnavailableError:
    """The serial device disappeared under us (adapter unplugged, pty closed)."""
    return PortUnavailableError(
        f"port {port} vanished: {exc}",
        hint="check the USB cable and adapter, then run the command again",
    )


def bit_names(bits: Mapping[int, str], value: int) -> tuple[str, ...]:
    """Names of the set bits of ``value``, lowest first; unknown bits as ``bit<n>``."""
    names: list[str] = []
    for bit in range(8 * max(1, (value.bit_length() + 7) // 8)):
        mask = 1 << bit
        if value & mask:
            names.append(bits.get(mask, f"bit{bit}"))
    return tuple(names)


def status_flags(model: ModelTable | None, error: int, protocol: float) -> tuple[str, ...]:
    """Flag names of a status packet's error byte (not including the hardware register)."""
    if not error:
        return ()
    if protocol == 2.0:
        flags: list[str] = []
        number = error & ~PROTOCOL2_ALERT
        if number:
            codes = getattr(model, "error_codes", None) or PROTOCOL2_ERRORS
            flags.append(codes.get(number, f"error{number}"))
        if error & PROTOCOL2_ALERT:
            flags.append("hardware_alert")
        return tuple(flags)
    default = FEETECH_BITS if model is not None and model.vendor == "feetech" else PROTOCOL1_BITS
    table = dict(model.error_bits) if model is not None and model.error_bits else default
    return bit_names(table, error)


def hardware_flags(model: ModelTable, status: int) -> tuple[str, ...]:
    """Names of the bits set in a Hardware Error Status register value."""
    return bit_names(model.hardware_error_bits or {}, status)


def servo_error(
    servo_id: int,
    model: ModelTable | None,
    error: int,
    protocol: float,
    what: str,
    hardware_status: int | None = None,
) -> ServoError:
    """The error a servo reported in its status packet, as ``ServoError`` or ``HardwareError``.

    ``hardware_status`` is the Hardware Error Status register (protocol 2.0 alert), when read.
    """
    flags = [f for f in status_flags(model, error, protocol) if f != "hardware_alert"]
    if hardware_status is not None and model is not None:
        flags.extend(hardware_flags(model, hardware_status))
    elif error & PROTOCOL2_ALERT and protocol == 2.0:
        flags.append("hardware_alert")
    name = model.name if model is not None else "unknown model"
    shown = ", ".join(flags) or f"error byte 0x{error:02x}"
    hardware = [f for f in flags if f not in PROTOCOL_FLAGS]
    if hardware:
        return HardwareError(
            f"servo {servo_id} ({name}) reports {shown} during {what}",
            servo_id=servo_id,
            flags=flags,
        )
    return ServoError(
        f"servo {servo_id} ({name}) refused {what}: {shown}",
        servo_id=servo_id,
        flags=flags,
        hint="check the value and the register's access rules (EEPROM needs torque off)",
    )


__all__ = [
    "FEETECH_BITS",
    "PROTOCOL1_BITS",
    "PROTOCOL2_ERRORS",
    "bit_names",
    "comm_error",
    "hardware_flags",
    "port_vanished",
    "servo_error",
    "status_flags",
]
