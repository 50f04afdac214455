"""Kinematics core: planar chains, yaw-plus-planar 3-D arms and real serial chains from a URDF
(``chain``, ``urdf``, ``serial.ChainArm``), forward and inverse, single and batch.

numpy; no I/O but ``native``'s one look at the build. The single solve's modules run compiled
where a C compiler was at hand at install (``native``: mypyc, from the same source; the same
answers bit for bit).

SI units: metres and radians; angles relative (each segment to the one before),
root to tip. Errors are ``armctl.errors.UnreachableError`` / ``JointLimitError`` (both
``ValueError``s).

The models load (with numpy) when first used: what a model offers (``protocol``: the
``KinematicModel`` Protocol, the elbow choices) is cheap to import, for config parsing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from armctl.kinematics import native
from armctl.kinematics.protocol import ELBOWS, Elbow, KinematicModel

native.install()  # before any model loads: a compiled module only if built from this source

if TYPE_CHECKING:
    from armctl.kinematics.planar import METHODS, PlanarChain
    from armctl.kinematics.serial import ChainArm
    from armctl.kinematics.yaw import YawArm

# lazy imports: the models pull in numpy (~0.1 s), which config parsing must not pay
__all__ = ["ELBOWS", "METHODS", "ChainArm", "Elbow", "KinematicModel", "PlanarChain", "YawArm"]

def __getattr__(name: str) -> Any:
    """The models, imported (with numpy) on first use."""
    if name in ("METHODS", "PlanarChain"):
        from armctl.kinematics import planar

        return getattr(planar, name)
    if name == "YawArm":
        from armctl.kinematics.yaw import YawArm

        return YawArm
    if name == "ChainArm":
        from armctl.kinematics.serial import ChainArm

        return ChainArm
    raise AttributeError(f"module 'armctl.kinematics' has no attribute {name!r}")
