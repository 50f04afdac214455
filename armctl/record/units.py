"""Joint positions in LeRobot's units, from the arm's calibration, so a policy trained on an armctl
dataset sends a LeRobot robot the numbers it expects (and the reverse, for replay).

LeRobot does not store degrees from a zero pose: its motor bus normalises the position a servo
reports (the homing offset already applied in the servo) with the motor's calibration
(``range_min``, ``range_max``, ``drive_mode``) in one of three modes. Transcribed from LeRobot's
``src/lerobot/motors/motors_bus.py`` (``MotorNormMode``, ``MotorsBus._normalize`` and
``_unnormalize``)::

    RANGE_M100_100  v = (clip(t, min, max) - min) / (max - min) * 200 - 100;  -v if drive_mode
    RANGE_0_100     v = (clip(t, min, max) - min) / (max - min) * 100;   100 - v if drive_mode
    DEGREES         v = (t - (min + max) / 2) * 360 / (resolution - 1)   (no drive mode, no clip)

``drive_mode`` counts only where the bus applies it in software: ``FeetechMotorsBus.
apply_drive_mode = True`` (``motors/feetech/feetech.py``), ``DynamixelMotorsBus.apply_drive_mode
= False`` (``motors/dynamixel/dynamixel.py``: a Dynamixel reverses in its own Drive Mode
register, so the ticks it reports are already reversed). ``resolution`` is the model's
(``model_resolution_table``: 4096 for the STS3215, XL430-W250 and XL330-M288).

Which mode each joint uses is the robot class's choice: ``so_follower.py`` (``so100_follower``,
``so101_follower``) and ``koch_follower.py`` use ``DEGREES`` for the body joints when
``use_degrees`` (``--units degrees``), else ``RANGE_M100_100``, and ``RANGE_0_100`` for the
gripper in both cases. (LeRobot's SO follower config now defaults to ``use_degrees = True``, its
Koch follower to ``False``: the recording says which units it used, and the dataset keeps them,
with the calibration, in ``meta/armctl.json``, a file LeRobot does not read.)

The calibration is the one ``armctl calibrate --export-lerobot`` writes
(``armctl.calibration.lerobot_export``), so both stacks agree on the arm. Positions off the
servo's encoder are refused here; positions outside the calibrated range are LeRobot's business
(it clips them, as above): the recorder checks the arm's ranges before it gets here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from armctl.bus.models import model_by_name
from armctl.calibration.lerobot_export import lerobot_calibration
from armctl.errors import ConfigError
from armctl.plan.model import joint_map, joint_of

if TYPE_CHECKING:
    from armctl.config.loader import ArmConfig

NormMode = Literal["range_m100_100", "range_0_100", "degrees"]
Units = Literal["range", "degrees"]
UNITS: tuple[str, ...] = ("range", "degrees")

#: LeRobot's motor names for its SO-100/101 and Koch followers, in their order (ids 1..6):
#: ``robots/so_follower/so_follower.py`` and ``robots/koch_follower/koch_follower.py``
LEROBOT_ARM_MOTORS = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll",
                      "gripper")
#: robot types whose motor names and modes LeRobot fixes (a dataset of one of these must have
#: exactly these joints, so that LeRobot's robot class can replay it)
ROBOT_TYPES: dict[str, tuple[str, ...]] = {
    "so100_follower": LEROBOT_ARM_MOTORS,
    "so101_follower": LEROBOT_ARM_MOTORS,
    "koch_follower": LEROBOT_ARM_MOTORS,
}
#: what LeRobot's robot config records by default (``use_degrees``): ``SOFollowerConfig.
#: use_degrees = True`` (``robots/so_follower/config_so_follower.py``, "for backward
#: compatibility with previous policies/dataset"), ``KochFollowerConfig.use_degrees = False``
DEFAULT_UNITS: dict[str, str] = {"so100_follower": "degrees", "so101_follower": "degrees",
                                 "koch_follower": "range"}


def default_units(robot_type: str | None) -> Units:
    """``--units`` when it is not given: LeRobot's default for the robot type (range for any
    other type)."""
    return "degrees" if DEFAULT_UNITS.get(robot_type or "") == "degrees" else "range"


@dataclass(frozen=True)
class MotorUnits:
    """One motor's LeRobot calibration and the mode its robot class normalises it in."""

    name: str
    servo_id: int
    mode: NormMode
    range_min: int
    range_max: int
    drive_mode: int
    apply_drive_mode: bool  # the bus applies drive_mode in software (Feetech), or not (Dynamixel)
    resolution: int  # ticks per turn, LeRobot's ``model_resolution_table``
    homing_offset: int = 0

    @property
    def reversed(self) -> bool:
        return bool(self.apply_drive_mode and self.drive_mode)


def normalize(m: MotorUnits, ticks: np.ndarray) -> np.ndarray:
    """Present positions (ticks, homing offset applied) -> LeRobot's value, elementwise, exactly
    as ``MotorsBus._normalize`` computes it (float64; LeRobot's floats are Python floats)."""
    t = np.asarray(ticks, dtype=np.float64)
    lo, hi = float(m.range_min), float(m.range_max)
    if m.mode == "degrees":
        mid = (lo + hi) / 2
        return (t - mid) * 360 / (m.resolution - 1)
    bounded = np.minimum(hi, np.maximum(lo, t))
    if m.mode == "range_m100_100":
        norm = ((bounded - lo) / (hi - lo)) * 200 - 100
        return -norm if m.reversed else norm
    norm = ((bounded - lo) / (hi - lo)) * 100
    return 100 - norm if m.reversed else norm


def unnormalize(m: MotorUnits, values: np.ndarray) -> np.ndarray:
    """LeRobot's value -> ticks (float), the inverse formula of ``MotorsBus._unnormalize``
    before its ``int()``: the caller rounds to the nearest tick, where LeRobot truncates (a
    value that came from tick ``t`` can come back as ``t - 0.9999999``, which ``int()`` makes
    one tick low). Values outside LeRobot's bounds are not clipped here: they are refused by
    the caller (``Units.to_ticks``)."""
    v = np.asarray(values, dtype=np.float64)
    lo, hi = float(m.range_min), float(m.range_max)
    if m.mode == "degrees":
        mid = (lo + hi) / 2
        return v * (m.resolution - 1) / 360 + mid
    if m.mode == "range_m100_100":
        v = -v if m.reversed else v
        return ((v + 100) / 200) * (hi - lo) + lo
    v = 100 - v if m.reversed else v
    return (v / 100) * (hi - lo) + lo


def _bounds(m: MotorUnits) -> tuple[float, float]:
    """The values ``_unnormalize`` accepts unclipped, for this motor."""
    if m.mode == "range_m100_100":
        return -100.0, 100.0
    if m.mode == "range_0_100":
        return 0.0, 100.0
    half = (m.range_max - m.range_min) / 2 * 360 / (m.resolution - 1)
    return -half, half


class UnitMap:
    """All joints of an arm, in its joint order: (frames, n) arrays of ticks <-> LeRobot values."""

    def __init__(self, motors: Sequence[MotorUnits], robot_type: str | None, units: Units) -> None:
        self.motors = tuple(motors)
        self.robot_type = robot_type
        self.units = units
        self.names = tuple(m.name for m in self.motors)

    @property
    def feature_names(self) -> list[str]:
        """``<motor>.pos``, as LeRobot's robot classes name them (``_motors_ft``)."""
        return [f"{n}.pos" for n in self.names]

    @property
    def modes(self) -> dict[str, str]:
        return {m.name: m.mode for m in self.motors}

    def from_ticks(self, ticks: np.ndarray) -> np.ndarray:
        t = np.atleast_2d(np.asarray(ticks, dtype=np.float64))
        out = np.empty_like(t)
        for k, m in enumerate(self.motors):
            out[:, k] = normalize(m, t[:, k])
        return out

    def to_ticks(self, values: np.ndarray, where: str = "the dataset") -> np.ndarray:
        """LeRobot values (frames, n) -> integer ticks, each refused (never clipped) when it is
        not a finite number inside the bounds LeRobot's own ``_unnormalize`` would clip to."""
        v = np.atleast_2d(np.asarray(values, dtype=np.float64))
        if v.shape[1] != len(self.motors):
            raise ConfigError(f"{where} has {v.shape[1]} joint values a frame, the arm "
                              f"{len(self.motors)} ({', '.join(self.names)})")
        out = np.empty(v.shape, dtype=np.int64)
        for k, m in enumerate(self.motors):
            col = v[:, k]
            lo, hi = _bounds(m)
            bad = ~np.isfinite(col) | (col < lo - 1e-9) | (col > hi + 1e-9)
            if bad.any():
                row = int(np.nonzero(bad)[0][0])
                raise ConfigError(
                    f"{where}: {m.name}.pos is {col[row]:.6g} at frame {row}, outside "
                    f"{lo:g}..{hi:g} ({m.mode}); nothing was moved",
                    hint="the dataset is not of this arm, or was recorded otherwise (pass its "
                    "units=...)",
                    param="units")
            out[:, k] = np.rint(unnormalize(m, col)).astype(np.int64)
        return out


def _mode_for(role: str, units: Units) -> NormMode:
    if role == "gripper":
        return "range_0_100"
    return "degrees" if units == "degrees" else "range_m100_100"


def unit_map(cfg: ArmConfig, robot_type: str | None, units: Units) -> UnitMap:
    """The arm's units for ``robot_type``, from its calibration as exported for LeRobot.

    A LeRobot robot type fixes the motor names (``ROBOT_TYPES``): an arm whose joints are named
    otherwise is refused, naming the difference, since LeRobot's class could not use its data.
    Any other robot type (armctl's own arms) keeps the config's joint names, the gripper in
    ``RANGE_0_100`` and the others as ``units`` says.
    """

    if units not in UNITS:
        raise ConfigError(f"units must be one of {', '.join(UNITS)}, not {units!r}",
                          param="units")
    names = [j.name for j in cfg.joints]
    expected = ROBOT_TYPES.get(robot_type or "")
    if expected is not None and tuple(names) != expected:
        missing = [n for n in expected if n not in names]
        extra = [n for n in names if n not in expected]
        what = (f"has no joint {missing[0]!r}" if missing else
                f"has a joint {extra[0]!r} LeRobot's does not" if extra else
                "orders its joints differently")
        raise ConfigError(
            f"robot_type {robot_type}: the arm {what} (LeRobot's {robot_type} has "
            f"{', '.join(expected)}, in this order)",
            hint="rename the joints in the config, or pass another robot_type",
            param="robot_type")
    cal = lerobot_calibration(cfg)
    motors = []
    for j in cfg.joints:
        model = model_by_name(j.model)
        c = cal[j.name]
        resolution = round(model.ticks_per_turn)
        motors.append(MotorUnits(
            name=j.name, servo_id=j.servo_id, mode=_mode_for(j.role, units),
            range_min=c["range_min"], range_max=c["range_max"], drive_mode=c["drive_mode"],
            apply_drive_mode=model.vendor == "feetech", resolution=resolution,
            homing_offset=c["homing_offset"]))
    return UnitMap(motors, robot_type, units)


def ticks_from_angles(cfg: ArmConfig, angles: np.ndarray) -> np.ndarray:
    """The follower's angles (rad, (frames, n)) back to the ticks they were read as (armctl's
    angles of a reading are ``(ticks - zero) / (direction * scale)``: rounding recovers the
    integer tick exactly)."""

    jm = joint_map(cfg.joints)
    return np.rint(jm.raw_ticks(np.asarray(angles, dtype=np.float64)))


def describe(um: UnitMap) -> str:
    modes = sorted(set(um.modes.values()))
    return (f"{um.units} units ({', '.join(f'{n}: {m}' for n, m in um.modes.items())})"
            if len(modes) > 1 else f"{modes[0]}")


def check_ticks(cfg: ArmConfig, ticks: np.ndarray, where: str) -> None:
    """Ticks off the servo's encoder, or not finite, are no reading: refused."""

    t = np.atleast_2d(np.asarray(ticks, dtype=np.float64))
    for k, j in enumerate(cfg.joints):
        spec = joint_of(j)
        col = t[:, k]
        bad = ~np.isfinite(col) | (col < spec.tick_min) | (col > spec.tick_max)
        if bad.any():
            row = int(np.nonzero(bad)[0][0])
            raise ConfigError(f"{where}: {j.name} at frame {row} is off the servo's "
                              f"{spec.tick_min}..{spec.tick_max} ticks", hint="not a reading "
                              "of this arm; nothing was written")
