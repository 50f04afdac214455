"""Servo control tables, loaded from data files (``armctl/bus/models/<name>.toml``).

A table is a declaration, not code (the rustypot way): register name, address, size, signedness,
EEPROM or RAM, range. Both the backends and the emulated servos read the same tables, so adding a
model is adding one file. Each file names its sources.

Register names are armctl's canonical snake_case names (``goal_position``, ``present_position``,
``torque_enable`` ...), the same across vendors, so code above the bus never sees an address.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

from armctl.errors import ServoError, UnknownModelError, UnsupportedError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@dataclass(frozen=True)
class Register:
    name: str
    address: int
    size: int  # bytes: 1, 2 or 4
    signed: bool = False
    # Feetech stores negatives as sign-magnitude with this bit as the sign (15 for positions and
    # speeds, 11 for the STS homing offset). None means two's complement (Dynamixel) when signed.
    sign_bit: int | None = None
    eeprom: bool = False
    writable: bool = True
    min: int | None = None
    max: int | None = None
    default: int = 0
    scale: float = 1.0  # SI units per raw unit (0.1 for voltage in 0.1 V)
    unit: str = ""

    def check(self, value: int, servo_id: int | None = None) -> None:
        """Refuse (never clamp) a value the register cannot hold or the model forbids."""
        if not self.writable:
            raise ServoError(f"register {self.name!r} is read-only", servo_id=servo_id)
        lo, hi = self.bounds()
        if not lo <= value <= hi:
            raise ServoError(
                f"value {value} out of range {lo}..{hi} for register {self.name!r}",
                servo_id=servo_id,
            )

    # The one value codec, for the host (``Bus``) and the emulated servos (``armctl.bus.sim``)
    # alike: ``sign_bit`` set means sign-magnitude (Feetech positions and speeds, the load
    # direction bit 10 of Dynamixel 1.0 and Feetech), otherwise two's complement (Dynamixel).
    def to_raw(self, value: int) -> int:
        """The unsigned integer the servo stores for ``value`` (two's complement or
        sign-magnitude). Does not range-check: call ``check`` first for user values."""
        bits = 8 * self.size
        if value >= 0 or not self.signed:
            return value & ((1 << bits) - 1)
        if self.sign_bit is not None:
            return ((-value) & ((1 << self.sign_bit) - 1)) | (1 << self.sign_bit)
        return value & ((1 << bits) - 1)

    def from_raw(self, raw: int) -> int:
        """The signed value a stored unsigned integer means."""
        if not self.signed:
            return raw
        if self.sign_bit is not None:
            magnitude = raw & ((1 << self.sign_bit) - 1)
            return -magnitude if raw & (1 << self.sign_bit) else magnitude
        bits = 8 * self.size
        return raw - (1 << bits) if raw & (1 << (bits - 1)) else raw

    def encode(self, value: int, big_endian: bool = False) -> bytes:
        return self.to_raw(value).to_bytes(self.size, "big" if big_endian else "little")

    def decode(self, data: bytes, big_endian: bool = False) -> int:
        return self.from_raw(int.from_bytes(data[: self.size], "big" if big_endian else "little"))

    def bounds(self) -> tuple[int, int]:
        bits = 8 * self.size
        if self.signed:
            mag_bits = self.sign_bit if self.sign_bit is not None else bits - 1
            lo, hi = -(2**mag_bits) + (1 if self.sign_bit is not None else 0), 2**mag_bits - 1
        else:
            lo, hi = 0, 2**bits - 1
        if self.min is not None:
            lo = max(lo, self.min)
        if self.max is not None:
            hi = min(hi, self.max)
        return lo, hi


@dataclass(frozen=True)
class ModelTable:
    name: str  # e.g. "xl430-w250"
    vendor: str  # "dynamixel" | "feetech"
    family: str  # "x-series", "ax", "mx", "sts", "scs"
    protocols: tuple[float, ...]  # Dynamixel 1.0/2.0; Feetech tables say (1.0,)
    model_number: int
    # Ticks in 360 degrees, a float because the 300-degree servos (AX-12A, SCS0009: 1024 ticks over
    # 300 degrees) have 1228.8. ``degrees_range`` is the angle position_min..position_max covers.
    ticks_per_turn: float
    position_min: int
    position_max: int
    degrees_range: float = 360.0
    big_endian: bool = False  # SCS
    voltage_min: float | None = None  # volts, recommended operating range
    voltage_max: float | None = None
    temperature_max: float | None = None  # deg C
    # raw units of the profile / goal-speed registers, in ticks per second (for motion planning)
    # (0 raw in profile_velocity means "as fast as it can" on Dynamixel X/AX/MX and Feetech).
    velocity_unit: float | None = None
    acceleration_unit: float | None = None  # ticks/s^2 per raw unit of profile_acceleration
    max_speed: float | None = None  # ticks/s, no load, nominal voltage
    eeprom_end: int = 0  # addresses below this are EEPROM (persisted, vendor write rules apply)
    table_size: int = 256  # bytes of emulated control-table memory
    baud_rates: Mapping[int, int] = field(default_factory=dict)  # baud_rate register value -> bps
    registers: Mapping[str, Register] = field(default_factory=dict)
    # Status-packet error byte, keyed by bit mask (1, 2, 4 ...). Protocol 2.0 only has the alert bit
    # (0x80) here; its low 7 bits are a code, named in ``error_codes``.
    error_bits: Mapping[int, str] = field(default_factory=dict)
    error_codes: Mapping[int, str] = field(default_factory=dict)
    # Hardware error status register (Dynamixel X: Hardware Error Status; Feetech: Status), by mask.
    hardware_error_bits: Mapping[int, str] = field(default_factory=dict)
    # Physical constants (``[physics]``: stall torque, current, thermal constants) and watch
    # thresholds (``[watch]``), used by armctl.physics and armctl.arm.watch; empty when not tabled.
    physics: Mapping[str, Any] = field(default_factory=dict)
    watch: Mapping[str, float] = field(default_factory=dict)
    sources: tuple[str, ...] = ()

    def register(self, name: str) -> Register:
        """The named register, or a typed error naming the model (not a KeyError)."""
        try:
            return self.registers[name]
        except KeyError:
            raise UnsupportedError(
                f"model {self.name} has no register {name!r}",
                hint=f"its registers: {', '.join(sorted(self.registers))}",
            ) from None

    def register_at(self, address: int) -> Register | None:
        """The register starting at ``address`` (for decoding traces), if any."""
        for reg in self.registers.values():
            if reg.address == address:
                return reg
        return None

    def baud_value(self, bps: int) -> int | None:
        """The baud_rate register value selecting ``bps``, or None if the model cannot do it."""
        for value, rate in self.baud_rates.items():
            if rate == bps:
                return value
        return None

    def decode_errors(self, error: int) -> tuple[str, ...]:
        """Names of what a status packet's error byte reports (empty if nothing)."""
        names = [name for mask, name in sorted(self.error_bits.items()) if error & mask]
        code = error & 0x7F
        if self.error_codes and code:
            names.insert(0, self.error_codes.get(code, f"error_{code}"))
        return tuple(names)

    def decode_hardware_errors(self, status: int) -> tuple[str, ...]:
        bits = sorted(self.hardware_error_bits.items())
        return tuple(name for mask, name in bits if status & mask)


def _models_dir() -> Any:
    return resources.files("armctl.bus").joinpath("models")


def _parse(name: str, data: dict[str, Any]) -> ModelTable:
    try:
        regs = {
            rname: Register(name=rname, **spec) for rname, spec in data.pop("registers", {}).items()
        }
    except TypeError as exc:
        raise UnknownModelError(f"model file {name}.toml has a malformed register: {exc}") from None
    for key in ("error_bits", "error_codes", "hardware_error_bits", "baud_rates"):
        data[key] = {int(k): v for k, v in data.get(key, {}).items()}
    data["protocols"] = tuple(float(p) for p in data.get("protocols", (1.0,)))
    data["sources"] = tuple(data.get("sources", ()))
    data["watch"] = {k: float(v) for k, v in data.get("watch", {}).items()}
    for key in ("ticks_per_turn", "degrees_range"):
        if key in data:
            data[key] = float(data[key])
    try:
        return ModelTable(name=name, registers=regs, **data)
    except TypeError as exc:  # an unknown or missing key in the data file
        raise UnknownModelError(f"model file {name}.toml is malformed: {exc}") from None


@functools.cache
def all_models() -> dict[str, ModelTable]:
    out: dict[str, ModelTable] = {}
    for entry in _models_dir().iterdir():
        if entry.name.endswith(".toml"):
            name = entry.name[: -len(".toml")]
            out[name] = _parse(name, tomllib.loads(entry.read_text(encoding="utf-8")))
    return out


def model_by_name(name: str) -> ModelTable:
    key = name.strip().lower()
    models = all_models()
    if key not in models:
        raise UnknownModelError(
            f"unknown servo model {name!r}", hint=f"known models: {', '.join(sorted(models))}"
        )
    return models[key]


def model_by_number(number: int, vendor: str | None = None) -> ModelTable:
    for model in all_models().values():
        if model.model_number == number and (vendor in (None, "sim") or model.vendor == vendor):
            return model
    raise UnknownModelError(f"unknown servo model number {number}")
