"""Physics for the simulated arm: a MuJoCo model of the arm behind the emulated servos.

The kinematic simulator (armctl.bus.sim) moves every horn ideally and reports no load. With the
``physics`` extra installed, ``PhysicalWorld`` (armctl.physics.world) attaches a rigid-body model
generated from the arm description (armctl.physics.mjcf) to the simulated wire: gravity, link and
servo masses, each servo's position controller with its stall torque as the force limit, contact
of the gripper's jaws with an object, a thermal model and supply sag. The wire then reports load,
current, temperature and voltage as a real servo would, and the emulated firmware's protection
(overload / overheat flags, torque cut) trips past its thresholds.

Why MuJoCo: it is the field's standard engine (LeRobot, dm_control and the published SO-101 and
Koch MJCF models use it), a PyPI wheel with no system dependencies, and it gives contacts (the
gripper's jaws on an object, a link on an obstacle) and inverse dynamics (the dry run's load
prediction) that a hand-written servo model would not. Measured (scripts/bench_physics.py, on
this shared 2-core machine): 6-25 us per 2 ms step, about 100x real time for a 6-joint arm; and
because the world fast-forwards while the arm is at rest, a simulated ten-minute grasp hold takes
0.3 s.

Nothing here is imported by armctl at start-up; ``mujoco`` itself is imported only when a world
is built.
"""

# lazy imports: mujoco is the optional [physics] extra (+243 ms CPU): this package imports
# without it and require_mujoco says how to install it
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

from types import ModuleType

from armctl.errors import UnsupportedError

INSTALL_HINT = "needs the physics extra: pip install -e '.[physics]'"


def require_mujoco() -> ModuleType:
    """The ``mujoco`` module, or a one-line error saying how to install it."""
    try:
        import mujoco
    except ImportError:
        raise UnsupportedError(
            "the physical simulation needs MuJoCo, which is not installed",
            hint="pip install -e '.[physics]' (or pip install 'armctl[physics]')",
        ) from None
    return mujoco


def available() -> bool:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True
