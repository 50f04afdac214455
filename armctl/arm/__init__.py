"""The arm room: an :class:`~armctl.arm.core.Arm` on a bus, and what it does over time.

``core`` (the Arm: connect, read, plan and run checked moves), ``follow`` (streamed targets),
``grasp`` (bounded grasping), ``watch`` (watched servos), ``connect`` (building an Arm from a
config and a bus), ``demo_state`` (the simulated arm's remembered pose between CLI runs).

It may import the plan room, ``kinematics``, ``bus``, ``config`` and the root leaves; never
``cli``, ``view``, ``teleop`` or ``record``. Submodules are imported by path (this package's
import stays free, so the CLI's start-up does not pay for numpy).
"""
