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

from armctl.errors import ServoError, UnknownModelError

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
    ticks_per_turn: int  # ticks in 360 degrees (AX-12A: 1024 ticks over 300 deg -> 1228.8)
    position_min: int
    position_max: int
    big_endian: bool = False  # SCS
    voltage_min: float | None = None  # volts, recommended operating range
    voltage_max: float | None = None
    temperature_max: float | None = None  # deg C
    # raw units of the profile / goal-speed registers, in ticks per second (for motion planning)
    velocity_unit: float | None = None
    registers: Mapping[str, Register] = field(default_factory=dict)
    error_bits: Mapping[int, str] = field(default_factory=dict)  # status-packet error byte
    hardware_error_bits: Mapping[int, str] = field(default_factory=dict)
    sources: tuple[str, ...] = ()


def _models_dir() -> Any:
    return resources.files("armctl.bus").joinpath("models")


def _parse(name: str, data: dict[str, Any]) -> ModelTable:
    regs = {
        rname: Register(name=rname, **spec) for rname, spec in data.pop("registers", {}).items()
    }
    error_bits = {int(k): v for k, v in data.pop("error_bits", {}).items()}
    hw_bits = {int(k): v for k, v in data.pop("hardware_error_bits", {}).items()}
    data["protocols"] = tuple(float(p) for p in data.get("protocols", (1.0,)))
    data["sources"] = tuple(data.get("sources", ()))
    return ModelTable(
        name=name, registers=regs, error_bits=error_bits, hardware_error_bits=hw_bits, **data
    )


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
