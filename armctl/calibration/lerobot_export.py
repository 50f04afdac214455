"""An armctl calibration as LeRobot's calibration JSON, so a LeRobot install drives (and records)
the arm with the same numbers as armctl (``armctl calibrate --export-lerobot FILE``).

The file is what LeRobot's ``Robot._save_calibration`` writes (``src/lerobot/robots/robot.py``:
``draccus.dump(self.calibration, f, indent=4)``, i.e. ``json.dump`` of a ``dict[str,
MotorCalibration]`` with an indent of 4 and no newline at the end), a motor per joint with the
fields of ``MotorCalibration`` (``src/lerobot/motors/motors_bus.py``) in its order: ``id``,
``drive_mode``, ``homing_offset``, ``range_min``, ``range_max``.

* ``homing_offset``: the servo's register, which armctl's ``homing_offset`` key means too; 0 where
  armctl does not manage it.
* ``range_min`` / ``range_max``: the recorded end stops (``min_deg`` / ``max_deg``) in the ticks
  the servo reports, which is what LeRobot records (present positions, offset applied).
* ``drive_mode``: 1 for a Feetech joint with ``direction = -1`` (LeRobot's Feetech bus reverses
  in software); 0 for a Dynamixel, whose reversal lives in its own Drive Mode register, which
  armctl does not manage (an imported ``drive_mode`` 1 cannot be written back: see
  ``armctl.calibration.lerobot``).

LeRobot's zero is always the middle of the range: armctl's ``zero_ticks`` does not travel. Import
(``armctl calibrate --import-lerobot``) and then export give the same bytes back: the import puts
the zero at the middle and rounds the range to 0.01 degree inwards (0.11 tick), which rounds back
to the same ticks.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from armctl.calibration.lerobot import export
from armctl.errors import ConfigError
from armctl.fileio import atomic_write

if TYPE_CHECKING:
    from armctl.config.loader import ArmConfig


def lerobot_calibration(cfg: ArmConfig) -> dict[str, dict[str, int]]:
    """The arm's calibration, motor name -> LeRobot's ``MotorCalibration`` fields: the very
    mapping the import is checked against (``calibration.lerobot.export``)."""

    return export(cfg)


def to_json(cfg: ArmConfig) -> str:
    """The file's text, byte for byte as ``draccus.dump(..., indent=4)`` writes it."""
    return json.dumps(lerobot_calibration(cfg), indent=4)


def write(cfg: ArmConfig, path: str | Path) -> Path:
    """Write the file atomically (the previous version kept as ``FILE.bak``); its path.

    Refused (``ConfigError``, nothing written) when ``path`` is not a regular file or a new name
    in an existing directory."""

    p = Path(path).expanduser()
    if len(p.name.encode()) > 255:
        raise ConfigError("cannot write the LeRobot calibration: the file name is longer than "
                          "255 bytes", path=str(p)[:80] + "...", hint="use a shorter name")
    if p.exists() and not p.is_file():
        raise ConfigError("cannot write the LeRobot calibration: not a regular file",
                          path=str(p), hint="name a .json file")
    text = to_json(cfg)
    try:
        atomic_write(p, text)
    except OSError as exc:
        raise ConfigError(f"cannot write the LeRobot calibration: {exc.strerror or exc}",
                          path=str(p), hint="choose a writable place; nothing was written"
                          ) from None
    return p


__all__ = ["lerobot_calibration", "to_json", "write"]
