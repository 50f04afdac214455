"""armctl: put the tip of a small servo arm where you say, safely.

The top-level package stays cheap to import (the CLI is started many times a minute): heavy parts
(numpy, the vendor SDKs) load only when the attribute that needs them is first used.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

__all__ = ["Arm", "PlanarChain", "YawArm", "__version__"]

if TYPE_CHECKING:
    from armctl.arm.core import Arm
    from armctl.kinematics import PlanarChain, YawArm

_LAZY = {
    "Arm": "armctl.arm.core",
    "PlanarChain": "armctl.kinematics",
    "YawArm": "armctl.kinematics",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'armctl' has no attribute {name!r}")

    return getattr(importlib.import_module(module), name)
