"""Register values as the caller gives them: whole numbers only, never truncated."""

from __future__ import annotations

import operator

from armctl.errors import ServoError


def as_int(value: object, name: str, servo_id: int) -> int:
    """Registers hold integers: refuse a float (3.7 ticks) rather than truncate it silently."""
    try:
        return operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise ServoError(
            f"value {value!r} for {name} of servo {servo_id} is not an integer",
            servo_id=servo_id,
            hint="registers hold whole ticks; round explicitly",
        ) from None

