"""A joint's calibration, how it reads in degrees, and how it goes into a config file.

The config file is edited, not rewritten: ``tomlkit`` changes only the calibrated keys of the
calibrated joints (``zero_ticks``, ``direction``, ``min_deg``, ``max_deg``, ``homing_offset``, and
``needs_calibration`` once the whole arm is done), so the user's comments, key order and every
other value survive byte for byte. The edited text is loaded with the strict config loader before
anything is written: a calibration that would leave an unloadable config (a gripper's open angle
outside the new range, say) is refused with the loader's own message.

Degrees are rounded to 0.01 (0.11 ticks on a 4096-tick servo) towards the inside of the recorded
range, so the saved range never exceeds what the user showed.
"""

# lazy imports: tomlkit (+8 ms CPU) only where a calibration is written into a config's
# text; recording and export-lerobot read calibrations through this module
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

import math
import re
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from armctl.config import loader as config
from armctl.config.geometry import urdf_limits
from armctl.errors import CalibrationError, ConfigError
from armctl.plan.joints import degrees_at, ticks_at, ticks_per_rad

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

if TYPE_CHECKING:
    from armctl.config.loader import ArmConfig, JointConfig
    from armctl.plan.joints import Joint

_DEG_DECIMALS = 2


@dataclass(frozen=True)
class JointResult:
    name: str
    servo_id: int
    zero_ticks: int
    direction: int
    lo_ticks: int  # the recorded range, in the ticks the servo reports (with ``homing_offset``)
    hi_ticks: int
    ticks_per_turn: float
    homing_offset: int | None  # the servo's offset the ticks assume (None: not managed)
    old_homing_offset: int | None = None  # what the servo had before (None: no register)
    # gripper: open/closed angles to write (None: leave the config's as they are)
    open_deg: float | None = None
    closed_deg: float | None = None

    def angle_deg(self, ticks: float) -> float:
        return degrees_at(ticks, self.zero_ticks, self.direction, self.ticks_per_turn)

    def ticks_at_deg(self, deg: float) -> float:
        """Ticks (unrounded) at ``deg`` degrees, with this result's zero and direction."""

        return ticks_at(math.radians(deg), float(self.zero_ticks), float(self.direction),
                        ticks_per_rad(self.ticks_per_turn))

    @property
    def min_deg(self) -> float:
        a = min(self.angle_deg(self.lo_ticks), self.angle_deg(self.hi_ticks))
        return _round_in(a, up=True)

    @property
    def max_deg(self) -> float:
        a = max(self.angle_deg(self.lo_ticks), self.angle_deg(self.hi_ticks))
        return _round_in(a, up=False)

    @property
    def offset_changed(self) -> bool:
        return self.homing_offset != self.old_homing_offset


def _round_in(value: float, *, up: bool) -> float:
    scale = 10**_DEG_DECIMALS
    # a hair of slack so 12.3 computed as 12.299999999 does not round to 12.29
    v = value * scale
    r = math.ceil(v - 1e-6) if up else math.floor(v + 1e-6)
    return r / scale


def _deg(rad: float) -> float:
    return round(math.degrees(rad), 3)


def describe(results: Mapping[str, JointResult]) -> str:
    lines = [f"  {'joint':<14} {'id':>3} {'zero':>6} {'dir':>4} {'min deg':>9} {'max deg':>9}"
             f" {'ticks':>11} {'offset':>7}"]
    for r in results.values():
        off = "-" if r.homing_offset is None else str(r.homing_offset)
        lines.append(
            f"  {r.name:<14} {r.servo_id:>3} {r.zero_ticks:>6} {r.direction:>+4d} "
            f"{r.min_deg:>9.2f} {r.max_deg:>9.2f} {r.lo_ticks:>5}..{r.hi_ticks:<5} {off:>7}"
        )
    return "\n".join(lines)


def diff(cfg: ArmConfig, results: Mapping[str, JointResult]) -> list[str]:
    """One line per changed value: ``joint: key old -> new``."""
    out: list[str] = []
    for r in results.values():
        j = cfg.joint(r.name)
        pairs: list[tuple[str, Any, Any]] = [
            ("zero_ticks", j.zero_ticks, r.zero_ticks),
            ("direction", j.direction, r.direction),
            ("min_deg", _deg(j.min_rad), r.min_deg),
            ("max_deg", _deg(j.max_rad), r.max_deg),
        ]
        if j.homing_offset is not None or r.homing_offset not in (None, 0):
            pairs.append(("homing_offset", j.homing_offset, r.homing_offset))
        for key, rad, new_deg in (("open_deg", j.open_rad, r.open_deg),
                                  ("closed_deg", j.closed_rad, r.closed_deg)):
            if rad is not None and new_deg is not None:
                pairs.append((key, _deg(rad), round(new_deg, _DEG_DECIMALS)))
        for key, old, new in pairs:
            same = (math.isclose(old, new, abs_tol=1e-9)
                    if isinstance(old, float) and isinstance(new, float) else old == new)
            if not same:
                out.append(f"  {r.name}: {key} {_fmt(old)} -> {_fmt(new)}")
    return out


def _fmt(v: Any) -> str:
    if v is None:
        return "(none)"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _number(v: float) -> int | float:
    return int(v) if float(v).is_integer() else float(v)


def _description_limits(doc: Any, path: Path | None) -> dict[str, tuple[float, float]]:
    """With ``[geometry] urdf``, each URDF joint's limits (deg): a config range may not go past
    them (``armctl.config.geometry``)."""
    geo = doc.get("geometry")
    urdf = geo.get("urdf") if geo is not None else None
    if not isinstance(urdf, str):
        return {}

    return urdf_limits(urdf, path)


def _within_description(key: str, value: float, lim: tuple[float, float] | None) -> Any:
    """A recorded end stop, kept inside the description's limit: the model knows the arm only
    that far. Narrowing the usable range is the safe side; it is written with a comment saying
    what was recorded, so the calibration's diff and the file both show it."""
    import tomlkit

    if lim is None:
        return _number(value)
    scale = 10 ** _DEG_DECIMALS
    if key == "min_deg" and value < lim[0]:
        bound = math.ceil(lim[0] * scale - 1e-6) / scale
    elif key == "max_deg" and value > lim[1]:
        bound = math.floor(lim[1] * scale + 1e-6) / scale
    else:
        return _number(value)
    item = tomlkit.item(_number(bound))
    item.comment(f"recorded {value:g}; the URDF's limit is {bound:g}")
    return item


def apply_to_text(text: str, results: Mapping[str, JointResult], *, all_joints: bool,
                  path: Path | None = None, every_offset: bool = False) -> str:
    """``text`` (a config) with the calibrated keys of ``results`` changed and nothing else.
    ``every_offset``: write each homing offset even where it is 0 (an import: the offsets are
    how ``check.ranges_known`` tells imported ranges from a template's placeholders)."""
    import tomlkit

    try:
        doc = tomlkit.parse(text)
    except Exception as exc:  # tomlkit raises its own ParseError hierarchy
        raise ConfigError(f"not valid TOML: {exc}", path=str(path) if path else None) from None
    joints = doc.get("joints")
    if joints is None:
        raise ConfigError("no [[joints]] in the config", path=str(path) if path else None)
    limits = _description_limits(doc, path)
    seen: set[str] = set()
    for tbl in joints:
        name = str(tbl.get("name", ""))
        r = results.get(name)
        if r is None:
            continue
        seen.add(name)
        tbl["zero_ticks"] = r.zero_ticks
        tbl["direction"] = r.direction
        lim = None if str(tbl.get("role", "")) == "gripper" else limits.get(name)
        for key, value in (("min_deg", r.min_deg), ("max_deg", r.max_deg)):
            tbl[key] = _within_description(key, value, lim)
        for key in ("open_deg", "closed_deg"):
            v = getattr(r, key)
            if v is not None and key in tbl:
                tbl[key] = _number(round(v, _DEG_DECIMALS))
        if r.homing_offset is not None and (r.homing_offset != 0 or "homing_offset" in tbl
                                            or every_offset):
            tbl["homing_offset"] = r.homing_offset
        elif r.homing_offset is None and "homing_offset" in tbl:
            del tbl["homing_offset"]
    missing = sorted(set(results) - seen)
    if missing:
        raise CalibrationError(f"the config file has no joint named {missing[0]!r}")
    if all_joints and "needs_calibration" in doc:
        doc["needs_calibration"] = False
    out: str = tomlkit.dumps(doc)
    return out


def validate(text: str, path: Path | None, changed: Iterable[str] | None = None) -> ArmConfig:
    """Load the new text with the strict loader; refuse (config untouched) if it does not load.

    The refusal speaks of what this calibration changed (``changed``: the joints calibrated)
    and of the one value that no longer fits, by the joint's name, with the fix for that value:
    not a list of everything that might in general go wrong."""

    try:
        return config.loads(text, path=path)
    except ConfigError as exc:
        key = exc.key or ""
        reason = exc.message.split(f"{key}: ", 1)[-1] if key else exc.message
        where = _name_the_joint(text, key)
        names = sorted(changed) if changed is not None else []
        joint = where.split(".", 1)[0]
        if joint in names:
            names = [joint]  # the one whose new values do not fit, not every joint calibrated
        subject = (f"the new calibration of {', '.join(names)}" if names
                   else "the new calibration")
        leaf = key.rsplit(".", 1)[-1]
        if leaf in ("open_deg", "closed_deg"):
            hint = (f"nothing was saved; set {where} inside the new range in the config "
                    "(or record a wider range), then try again")
        elif leaf == "rest_pose_deg":
            hint = ("nothing was saved; change motion.rest_pose_deg in the config to fit the "
                    "new range, then try again")
        else:
            hint = "nothing was saved; calibrate again"
        raise CalibrationError(f"{subject} does not fit the config: {where}: {reason}",
                               hint=hint) from None


def _name_the_joint(text: str, key: str) -> str:
    """``joints[5].open_deg`` as ``gripper.open_deg`` (the loader numbers the joints)."""

    m = re.match(r"joints\[(\d+)\](.*)", key)
    if not m:
        return key or "the config"
    try:
        name = tomllib.loads(text)["joints"][int(m.group(1))]["name"]
    except (ValueError, KeyError, IndexError, TypeError, RecursionError):
        return key
    return f"{name}{m.group(2)}" if isinstance(name, str) else key


def result_from_config(j: JointConfig, spec: Joint) -> JointResult:
    """The calibration a config records for a joint (for export and comparisons); ``spec`` is
    the joint resolved (``armctl.model.joint_of``)."""
    a, b = spec.ticks(j.min_rad), spec.ticks(j.max_rad)
    return JointResult(
        name=j.name, servo_id=j.servo_id, zero_ticks=j.zero_ticks, direction=j.direction,
        lo_ticks=round(min(a, b)), hi_ticks=round(max(a, b)),
        ticks_per_turn=spec.ticks_per_turn,
        homing_offset=j.homing_offset, old_homing_offset=j.homing_offset,
    )


__all__ = ["JointResult", "apply_to_text", "describe", "diff", "result_from_config", "validate"]
