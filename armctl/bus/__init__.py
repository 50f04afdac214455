"""Servo buses, chosen by name the way python-can picks an interface.

``create_bus("dynamixel", port=..., ...)`` imports the backend (and its vendor SDK) only when
asked for, so a missing or broken SDK fails only for the backend that needs it, and
``armctl --help`` never pays for either.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from armctl.errors import ConfigError

if TYPE_CHECKING:
    from armctl.bus.base import Bus

#: The backends, by name: "module:callable"; the callable takes the keyword arguments of
#: ``create_bus``. The one list of backend names (the config checks ``bus.backend`` against it).
BACKENDS: dict[str, str] = {
    "dynamixel": "armctl.bus.sdk.dynamixel:DynamixelBus",
    "feetech": "armctl.bus.sdk.feetech:FeetechBus",
    "sim": "armctl.bus.simbus:create_sim_bus",
}
#: the servo families: the backends that drive real servos (``sim`` emulates one of them)
FAMILIES: tuple[str, ...] = tuple(name for name in BACKENDS if name != "sim")


def create_bus(backend: str, **kwargs: Any) -> Bus:
    """Build (not open) a bus. ``sim`` also takes ``family`` ("dynamixel" or "feetech")."""
    target = BACKENDS.get(backend)
    if target is None:
        raise ConfigError(
            f"unknown bus backend {backend!r}",
            key="bus.backend",
            hint=f"use one of: {', '.join(sorted(BACKENDS))}",
        )
    module_name, _, attr = target.partition(":")
    factory = getattr(importlib.import_module(module_name), attr)
    bus: Bus = factory(**kwargs)
    return bus


__all__ = ["BACKENDS", "FAMILIES", "create_bus"]
