"""What the arm room's streams and grasps need of the arm they drive: the ``Arm``'s public
face, as a Protocol.

``arm.core`` builds ``Follow`` and runs ``grasp``; they in turn read the arm's model, bus and
clock and start and stop it through its public methods (``take_control``, ``mark_interrupted``).
Typing them against this Protocol instead of the ``Arm`` class keeps the room free of import
circles (``core`` imports them; they import only this), and says in one place what a stream or a
grasp may touch.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    import numpy as np

    from armctl.bus.base import Bus
    from armctl.choices import Elbow
    from armctl.clock import Clock
    from armctl.config.loader import ArmConfig
    from armctl.kinematics.protocol import KinematicModel
    from armctl.plan.joints import JointMap
    from armctl.plan.model import ArmModel


class Watching(Protocol):
    """The arm's watch (an ``armctl.arm.watch.Watch``), as a stream or a grasp calls it: once
    a control period, after a reset for each new move or stream."""

    def cycle(self, goals: Mapping[int, int] | None = None,
              present: Mapping[int, int] | None = None, *, arriving: bool = False) -> None: ...
    def reset(self, total: int | None = 0) -> None: ...


class Controlled(Protocol):
    """An arm a stream or a grasp drives (an ``armctl.arm.core.Arm``)."""

    @property
    def config(self) -> ArmConfig: ...
    @property
    def bus(self) -> Bus: ...
    @property
    def clock(self) -> Clock: ...
    @property
    def model(self) -> ArmModel: ...
    @property
    def joints(self) -> JointMap: ...
    @property
    def names(self) -> Sequence[str]: ...
    @property
    def kinematics(self) -> KinematicModel: ...
    @property
    def vmax(self) -> np.ndarray: ...
    @property
    def amax(self) -> np.ndarray: ...
    @property
    def dt(self) -> float: ...
    @property
    def watch(self) -> Watching: ...

    grasp_hold: dict[int, int] | None
    #: called once a control step of a move or a grasp (step number, the joint goals): a
    #: hook that raises ``KeyboardInterrupt`` stops it there, holding, as Ctrl-C does
    on_step: Callable[[int, np.ndarray], None] | None

    def chain_angles(self, q: np.ndarray) -> np.ndarray: ...
    def solve(self, target: Sequence[float] | np.ndarray, current: np.ndarray | None = None,
              *, pitch: float | None = None, elbow: Elbow = "nearest",
              track: bool = False) -> np.ndarray: ...
    def read_vector(self) -> np.ndarray: ...
    def require_calibrated(self) -> None: ...
    def take_control(self, hold: Mapping[int, int], *, speed_caps: bool = True) -> None: ...
    def mark_interrupted(self) -> None: ...
    def hold(self, seconds: float) -> None: ...
