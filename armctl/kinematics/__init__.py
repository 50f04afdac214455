"""Kinematics core: planar chains and yaw-plus-planar 3-D arms, forward and inverse, single and
batch.

Pure numpy, no I/O. SI units: metres and radians; angles relative (each segment to the one before),
root to tip. Errors are ``armctl.errors.UnreachableError`` / ``JointLimitError`` (both
``ValueError``s).
"""

from armctl.kinematics.planar import METHODS, PlanarChain
from armctl.kinematics.two_link import ELBOWS
from armctl.kinematics.yaw import YawArm

__all__ = ["ELBOWS", "METHODS", "PlanarChain", "YawArm"]
