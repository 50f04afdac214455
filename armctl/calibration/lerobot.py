"""LeRobot calibration files in and out, for the many SO-101 and Koch arms calibrated that way.

The file (``~/.cache/huggingface/lerobot/calibration/robots/<type>/<id>.json``) maps each motor name
to LeRobot's ``MotorCalibration``: ``id``, ``drive_mode``, ``homing_offset``, ``range_min``,
``range_max``. What those mean, from LeRobot's ``motors_bus.py``/``feetech.py``/``dynamixel.py``:

* ``homing_offset`` is the value LeRobot wrote into the servo's Homing_Offset register (Feetech:
  ``present = raw - offset``, set so the middle pose reads 2047; Dynamixel: ``present = raw +
  offset``). armctl's ``homing_offset`` key means the same register, so it is copied as is, and
  ``range_min``/``range_max`` are present positions with that offset in force: armctl ticks too.
* The zero: in LeRobot's ``DEGREES`` mode an angle is ``(present - mid) * 360 / (resolution - 1)``
  with ``mid = (range_min + range_max) / 2``, and ``RANGE_M100_100`` also puts 0 at ``mid``. So the
  imported ``zero_ticks`` is the middle of the range, rounded to a tick (up to half a tick from
  LeRobot's fractional mid). That is LeRobot's 0, which for the SO-101 matches the
  ``so101_new_calib`` URDF; it is not necessarily the config's ``zero_pose``: ``armctl
  calibrate`` measures that pose if the two differ. (LeRobot's scale is 360/4095 degrees a tick,
  armctl's 360/4096: 0.04 degrees apart at 180 degrees.)
* ``drive_mode``: Feetech has no direction register, and LeRobot flips the sign in software
  (``apply_drive_mode = True``), so ``drive_mode = 1`` imports as ``direction = -1``. Dynamixel
  reverses in the servo itself (Drive Mode bit 0; LeRobot sets ``apply_drive_mode = False`` and
  reads the register back), so the readings are already reversed: ``direction = +1``, with a note
  that the servo must keep that bit (armctl does not manage Drive Mode).

Export writes the same format from a config (``drive_mode`` 1 for a Feetech joint with direction
-1; the range in ticks); the zero cannot be carried, since LeRobot's is always mid-range.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from armctl.bus.models import model_by_name
from armctl.calibration.result import JointResult, result_from_config
from armctl.errors import CalibrationError
from armctl.fileio import UnreadableFile, read_text
from armctl.plan.model import joint_of

if TYPE_CHECKING:
    from armctl.config.loader import ArmConfig, JointConfig

FIELDS = ("id", "drive_mode", "homing_offset", "range_min", "range_max")


def read_file(path: str | Path) -> dict[str, dict[str, int]]:
    p = Path(path).expanduser()
    try:
        raw = json.loads(read_text(p))
    except UnreadableFile as exc:
        raise CalibrationError(f"{p}: {exc.message}", hint=exc.hint or None) from None
    except json.JSONDecodeError as exc:
        raise CalibrationError(f"{p}: not valid JSON: {exc}") from None
    except RecursionError:
        raise CalibrationError(f"{p}: nested too deeply to be a LeRobot calibration",
                               hint="LeRobot's files are two levels deep") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise CalibrationError(f"{p}: not a usable JSON file: {exc}") from None
    return parse(raw, where=str(p))


def parse(raw: Any, where: str = "LeRobot calibration") -> dict[str, dict[str, int]]:
    if not isinstance(raw, dict) or not raw:
        raise CalibrationError(f"{where}: expected an object of motors (name -> calibration)")
    out: dict[str, dict[str, int]] = {}
    for name, entry in raw.items():
        if not isinstance(entry, dict):
            raise CalibrationError(f"{where}: {name}: expected an object with {', '.join(FIELDS)}")
        missing = [f for f in FIELDS if f not in entry]
        if missing:
            raise CalibrationError(f"{where}: {name}: missing {', '.join(missing)}")
        vals: dict[str, int] = {}
        for f in FIELDS:
            v = entry[f]
            if isinstance(v, bool) or not isinstance(v, int):
                raise CalibrationError(f"{where}: {name}.{f}: expected an integer, got {v!r}")
            vals[f] = v
        if not 0 <= vals["id"] <= 252:
            raise CalibrationError(f"{where}: {name}.id: {vals['id']} is not a servo id (0..252)")
        if not 0 <= vals["drive_mode"] <= 255:
            raise CalibrationError(f"{where}: {name}.drive_mode: {vals['drive_mode']} is not a "
                                   "drive mode (0..255)")
        if vals["range_min"] >= vals["range_max"]:
            raise CalibrationError(f"{where}: {name}: range_min must be below range_max",
                                   hint="recalibrate with LeRobot; its range is empty")
        out[str(name)] = vals
    return out


def to_results(cfg: ArmConfig, data: dict[str, dict[str, int]]
               ) -> tuple[dict[str, JointResult], list[str]]:
    """The calibration per config joint, and notes for the user (unmatched motors, Drive Mode)."""

    notes: list[str] = []
    by_id = {v["id"]: k for k, v in data.items()}
    used: set[str] = set()
    results: dict[str, JointResult] = {}
    for j in cfg.joints:
        key = j.name if j.name in data else by_id.get(j.servo_id)
        if key is None:
            notes.append(f"{j.name}: not in the LeRobot file; left as it was (`armctl calibrate "
                         f"--joint {j.name}` calibrates it)")
            continue
        e = data[key]
        if e["id"] != j.servo_id:
            raise CalibrationError(
                f"motor {key!r} has id {e['id']} in the LeRobot file but joint {j.name!r} is "
                f"servo {j.servo_id} in the config",
                hint="fix the ids so they agree, then import again",
            )
        used.add(key)
        model = model_by_name(j.model)
        spec = joint_of(j)
        lo, hi = e["range_min"], e["range_max"]
        if lo < spec.tick_min or hi > spec.tick_max:
            raise CalibrationError(
                f"{j.name}: LeRobot range {lo}..{hi} is outside the servo's "
                f"{spec.tick_min}..{spec.tick_max} (recorded in a multi-turn mode?)",
                hint="calibrate this arm with armctl calibrate instead",
            )
        reg = model.registers.get("homing_offset")
        if reg is not None:
            h_lo, h_hi = reg.bounds()
            if not h_lo <= e["homing_offset"] <= h_hi:
                raise CalibrationError(f"{j.name}: homing_offset {e['homing_offset']} is outside "
                                       f"the {model.name}'s {h_lo}..{h_hi}")
        if model.vendor == "feetech":
            direction = -1 if e["drive_mode"] else 1
        else:
            direction = 1
            if e["drive_mode"] & 1:
                notes.append(f"{j.name}: drive_mode {e['drive_mode']} reverses servo "
                             f"{j.servo_id} in its own Drive Mode register; keep it set, or "
                             f"recalibrate: `armctl calibrate --joint {j.name}`")
        homing = e["homing_offset"] if "homing_offset" in model.registers else None
        r = JointResult(
            name=j.name, servo_id=j.servo_id,
            zero_ticks=math.floor((lo + hi) / 2 + 0.5), direction=direction,
            lo_ticks=lo, hi_ticks=hi,
            ticks_per_turn=spec.ticks_per_turn,
            homing_offset=homing, old_homing_offset=j.homing_offset,
        )
        if j.role == "gripper":
            r = _gripper_from_range(j, r, notes)
        results[j.name] = r
    for key in sorted(set(data) - used):
        notes.append(f"motor {key!r} (id {data[key]['id']}) matches no joint; ignored")
    if not results:
        raise CalibrationError("no motor in the LeRobot file matches a joint of this config",
                               hint="motor names or ids must match the config's joints")
    return results, notes


def _gripper_from_range(j: JointConfig, r: JointResult, notes: list[str]) -> JointResult:
    """A gripper's open and closed angles from the ends of LeRobot's range.

    LeRobot records a gripper's range (its ``RANGE_0_100`` mode maps range_min..range_max to
    0..100, 0 closed) and knows no open/closed angles; the config's own angles are relative to
    its old zero and rarely fit the imported range (an SO-101's ``open_deg = 80`` is outside a
    typical imported -70..70). Closed is the end the config's closed angle lies towards, open the
    other, each 1 degree inside the end stop (less for a small range), so that ``gripper close``
    does not press the jaws into the stop.
    """

    lo, hi = r.min_deg, r.max_deg
    inset = min(1.0, (hi - lo) / 10)
    open_high = True
    if j.open_rad is not None and j.closed_rad is not None:
        open_high = j.open_rad >= j.closed_rad
    top, bottom = round(hi - inset, 2), round(lo + inset, 2)
    open_deg, closed_deg = (top, bottom) if open_high else (bottom, top)
    notes.append(f"{j.name}: open {open_deg:g} deg and closed {closed_deg:g} deg, from the ends "
                 "of LeRobot's range; try them with armctl gripper open / close (--dry-run "
                 "first)")
    return dataclasses.replace(r, open_deg=open_deg, closed_deg=closed_deg)


def export(cfg: ArmConfig) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for j in cfg.joints:
        model = model_by_name(j.model)
        r = result_from_config(j, joint_of(j))
        out[j.name] = {
            "id": j.servo_id,
            "drive_mode": 1 if (model.vendor == "feetech" and j.direction < 0) else 0,
            "homing_offset": j.homing_offset or 0,
            "range_min": r.lo_ticks,
            "range_max": r.hi_ticks,
        }
    return out


__all__ = ["export", "parse", "read_file", "to_results"]
