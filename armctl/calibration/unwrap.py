"""Readings that cross the encoder's wrap-around, and the homing offset that moves the wrap away.

Unwrapping: a servo reports its position modulo one encoder turn (0..4095). Sampled often enough
(less than half a turn between two samples, i.e. a hand cannot turn a joint 180 degrees in one
50 ms sample), the true motion is the shortest signed difference between consecutive readings, so
``Unwrapper`` turns 4090, 4095, 3, 10 into 4090, 4095, 4099, 4106 and the recorded range stays
contiguous. On a real Dynamixel X with torque off the present position is already continuous
(multi-turn); the unwrapper is then a no-op, which is why it is safe on every backend.

The wrap fix (why a homing offset, and when): goals in position mode are 0..4095 and armctl's
config refuses joint ranges outside the servo's position range, so a range recorded as
3900..4300 cannot be saved as ticks. The two vendors differ:

* **Feetech STS** (``present = (raw - offset) mod 4096``, offset -2047..2047): the wrap sits at
  ``raw == offset``, so an offset can move it anywhere. When the recorded range (with the servo's
  present offset) does not fit inside ``MARGIN..4095-MARGIN``, ``plan_homing`` picks the offset
  that centres the range at 2048 (the most room both ways, and what LeRobot's half-turn homing
  does for the middle pose). A range that fits is left alone: rewriting EEPROM on every
  calibration would gain nothing and would change what other tools read.
* **Dynamixel X** (``present = raw + offset``): the offset shifts the numbers, but in position
  mode the present position is reset to the single-turn absolute angle plus the offset at power-up
  and torque-on (e-manual, Present Position), and offsets outside -1024..1024 are ignored. An
  offset therefore cannot move the encoder's own wrap. If the range crosses *raw* 0/4095 no
  register setting can make it work in position mode: ``WrapError`` says to re-seat the horn
  (turned by a spline or two) and calibrate again. If only a previous offset pushes the range out
  of 0..4095, the plan resets the offset to 0.
* A model without a homing-offset register (AX-12A, SCS0009) can only be told the same: re-seat.

The caller writes a changed offset only after the user agreed to save, verifies it by read-back
and by the present position following it, and refuses to save a config whose ticks the servo
would not report (see ``armctl.calibration.flow``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from armctl.errors import CalibrationError

#: ticks kept free between a recorded range and the wrap, so a joint pushed a little past what
#: was recorded does not jump by a full turn (32 ticks = 2.8 degrees on a 4096-tick encoder)
MARGIN = 32
#: Dynamixel X in position mode ignores homing offsets outside this (e-manual, Homing Offset)
DYNAMIXEL_POSITION_MODE_OFFSET_LIMIT = 1024


class WrapError(CalibrationError):
    """A joint's range crosses the encoder's wrap and no homing offset can fix it."""


class Unwrapper:
    """Continuous position from wrapped readings (modulo ``modulus`` ticks)."""

    def __init__(self, first: int, modulus: int = 4096) -> None:
        if modulus <= 1:
            raise ValueError("modulus must be > 1")
        self.modulus = modulus
        self.value = int(first)
        self._last = int(first)

    def update(self, reading: int) -> int:
        m = self.modulus
        d = (int(reading) - self._last) % m
        if d >= m / 2:
            d -= m
        self._last = int(reading)
        self.value += d
        return self.value


class RangeTracker:
    """One joint's unwrapped position and the extremes seen since ``reset_range``."""

    def __init__(self, first: int, modulus: int = 4096) -> None:
        self.unwrap = Unwrapper(first, modulus)
        self.lo = self.hi = self.unwrap.value

    @property
    def value(self) -> int:
        return self.unwrap.value

    def update(self, reading: int) -> int:
        v = self.unwrap.update(reading)
        self.lo = min(self.lo, v)
        self.hi = max(self.hi, v)
        return v

    def reset_range(self) -> None:
        self.lo = self.hi = self.unwrap.value

    @property
    def span(self) -> int:
        return self.hi - self.lo


@dataclass(frozen=True)
class HomingPlan:
    """What the servo's homing offset must be, and how recorded ticks map to what it will report.

    ``shift`` is added to an unwrapped reading (taken with ``old_offset`` in force) to get the
    present position the servo reports with ``offset`` in force.
    """

    offset: int | None  # None: the model has no homing offset register
    old_offset: int | None
    shift: int
    near_wrap: bool = False  # Dynamixel: fits, but within MARGIN of the encoder's wrap

    @property
    def changed(self) -> bool:
        return self.offset != self.old_offset


def plan_homing(
    vendor: str,
    lo: int,
    hi: int,
    old_offset: int | None,
    *,
    modulus: int = 4096,
    offset_limit: int | None = None,
    joint: str = "joint",
) -> HomingPlan:
    """The homing offset that puts the unwrapped range ``lo..hi`` inside ``0..modulus-1``.

    ``old_offset`` is the offset in force while ``lo``/``hi`` were read (None: no such register).
    ``offset_limit`` is the register's magnitude limit (Feetech 2047); Dynamixel uses the
    position-mode limit. Raises ``WrapError`` when nothing can make the range fit.
    """
    if hi < lo:
        raise ValueError("hi < lo")
    top = modulus - 1
    span = hi - lo
    if span > top:
        raise WrapError(
            f"{joint}: the recorded range is {span} ticks, more than one encoder turn",
            hint="move the joint back and forth within less than one full turn",
        )
    if vendor == "dynamixel" and old_offset is not None:
        return _plan_dynamixel(lo, hi, old_offset, modulus, offset_limit, joint)
    # Here present = (raw - offset) mod modulus (no offset: present = raw): a range that fits
    # after a whole number of turns is reported that way by the servo.
    k = _fit(lo, hi, modulus, MARGIN)
    if k is not None:
        return HomingPlan(old_offset, old_offset, k * modulus)
    if old_offset is None:
        k = _fit(lo, hi, modulus, 0)
        if k is not None:
            return HomingPlan(None, None, k * modulus)
        raise WrapError(
            f"{joint}: its range crosses the encoder's 0/{top} wrap-around and this servo "
            "has no homing offset to move it",
            hint="take the horn off, re-seat it turned by a spline or two, and calibrate again",
        )
    if vendor == "feetech":
        limit = offset_limit if offset_limit is not None else modulus // 2 - 1
        raw_centre = (lo + hi) / 2 + old_offset  # raw = present + offset (mod modulus)
        new = _centred(raw_centre - modulus / 2, modulus)
        new = max(-limit, min(limit, new))
        shift = old_offset - new  # present' = present + old - new  (mod modulus)
        k = _fit(lo + shift, hi + shift, modulus, 0)
        if k is None:  # only if the limit clipped the offset and the range is nearly a turn
            raise WrapError(
                f"{joint}: no homing offset within +-{limit} puts its range inside 0..{top}",
                hint="move the joint through a smaller range, or re-seat the horn",
            )
        return HomingPlan(new, old_offset, shift + k * modulus)
    raise ValueError(f"unknown vendor {vendor!r}")


def _plan_dynamixel(lo: int, hi: int, old_offset: int, modulus: int, offset_limit: int | None,
                    joint: str) -> HomingPlan:
    """present = raw + offset; the wrap is the encoder's own (raw 0/modulus), wherever the
    unwrapped readings put it, because the servo re-reads the absolute angle at power-up."""
    top = modulus - 1
    rlo = lo - old_offset
    base = math.floor(rlo / modulus) * modulus
    rlo, rhi = rlo - base, hi - old_offset - base
    if rhi > top:
        raise WrapError(
            f"{joint}: its range crosses the encoder's own 0/{top} wrap-around (raw "
            f"{rlo}..{rhi - modulus} through {top}/0); a Dynamixel homing offset cannot move it "
            "in position mode",
            hint="take the horn off, re-seat it turned by a spline or two, and calibrate again",
        )
    limit = offset_limit if offset_limit is not None else DYNAMIXEL_POSITION_MODE_OFFSET_LIMIT
    near = rlo < MARGIN or rhi > top - MARGIN
    if rlo + old_offset >= 0 and rhi + old_offset <= top and abs(old_offset) <= limit:
        return HomingPlan(old_offset, old_offset, -base, near)
    # the previous offset pushes the range out of 0..top: the raw angle itself fits
    return HomingPlan(0, old_offset, -old_offset - base, near)


def _fit(lo: int, hi: int, modulus: int, margin: int) -> int | None:
    """The k for which ``lo + k*modulus .. hi + k*modulus`` lies in ``margin..modulus-1-margin``."""
    k = -math.floor(lo / modulus)
    for kk in (k, k - 1, k + 1):
        a, b = lo + kk * modulus, hi + kk * modulus
        if margin <= a and b <= modulus - 1 - margin:
            return kk
    return None


def _centred(x: float, modulus: int) -> int:
    """``x`` reduced to ``-modulus/2 .. modulus/2 - 1``, rounded."""
    v = round(x) % modulus
    return v - modulus if v >= modulus // 2 else v


__all__ = [
    "MARGIN",
    "HomingPlan",
    "RangeTracker",
    "Unwrapper",
    "WrapError",
    "plan_homing",
]
