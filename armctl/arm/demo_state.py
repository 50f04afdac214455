"""The built-in demo arm's pose, remembered between runs.

Every armctl run starts a fresh simulated bus, so without this the demo arm (no ``--config``)
would be back at its rest pose each time: ``armctl move-to-xy 150 80`` then ``armctl pose`` would
show the arm where it never went. A newcomer expects a virtual arm to stay where it was put, so
the demo arm's servo positions are kept in a small JSON file in the user's state directory:

* ``$ARMCTL_STATE_DIR`` if set (the tests point it at a temporary directory),
* else ``$XDG_STATE_HOME/armctl``, else ``~/.local/state/armctl`` (on Windows
  ``%LOCALAPPDATA%\\armctl``),

file ``demo-arm.json``, written atomically (``fileio.atomic_write``) when an arm on the demo closes.
A ``--dry-run`` never writes it. Reading it is ``connect.assumed_start``'s job: the demo arm's
simulated servos start at ``remembered()`` instead of the rest pose. The file is input like any
other: it is used only if it names this arm, every joint with its servo id, and ticks that are
integers inside the servo's encoder and the joint's range; anything else is ignored (with a
warning) and the arm starts at rest. Only the demo arm has this: a config's simulated arm
(``backend = "sim"``) always starts at rest, as its tests expect.
"""

from __future__ import annotations

import json
import logging
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from armctl.fileio import atomic_write

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.config.loader import ArmConfig
    from armctl.plan.joints import JointMap

log = logging.getLogger(__name__)

ENV = "ARMCTL_STATE_DIR"
FILENAME = "demo-arm.json"
_SLACK_DEG = 1.0  # a servo at its range's end may rest a tick or two past it


def state_dir() -> Path:
    env = os.environ.get(ENV)
    if env:
        return Path(env).expanduser()
    if sys.platform == "win32":  # pragma: no cover - not run on the CI
        base = os.environ.get("LOCALAPPDATA")
        if base:
            return Path(base) / "armctl"
    xdg = os.environ.get("XDG_STATE_HOME")
    if xdg and Path(xdg).is_absolute():  # the XDG spec: a relative value is to be ignored
        return Path(xdg) / "armctl"
    return Path.home() / ".local" / "state" / "armctl"


def state_file() -> Path:
    return state_dir() / FILENAME


def _servos(bus: Bus) -> dict[int, Any]:
    wire = bus.sim
    return dict(wire.servos) if wire is not None else {}


def remembered(cfg: ArmConfig, joints: JointMap) -> dict[int, int] | None:
    """Servo id -> present-position ticks where the last run left the demo arm, or None (no
    file, or one that is not a valid pose of this arm, ``joints`` its resolved joints: then with
    a warning)."""
    path = state_file()
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        log.warning("armctl: ignoring the demo arm's saved pose %s (%s); starting at rest",
                    path, exc)
        return None
    ticks = _valid(raw, cfg, joints)
    if ticks is None:
        log.warning("armctl: ignoring the demo arm's saved pose %s (not this arm's, or out of "
                    "range); starting at rest", path)
    return ticks


def _valid(raw: Any, cfg: ArmConfig, jm: JointMap) -> dict[int, int] | None:
    """servo id -> ticks, if ``raw`` is a saved pose of exactly this arm (``jm``: its joints,
    resolved); else None."""
    if not isinstance(raw, dict) or raw.get("arm") != cfg.name:
        return None
    joints = raw.get("joints")
    if not isinstance(joints, dict) or set(joints) != {j.name for j in cfg.joints}:
        return None
    out: dict[int, int] = {}
    for j, spec in zip(cfg.joints, jm.joints, strict=True):
        entry = joints[j.name]
        if not isinstance(entry, dict):
            return None
        sid, t = entry.get("id"), entry.get("ticks")
        if sid != j.servo_id or isinstance(t, bool) or not isinstance(t, int):
            return None
        if not spec.tick_min <= t <= spec.tick_max:
            return None
        angle = spec.angle(t)
        slack = math.radians(_SLACK_DEG)
        if not (j.min_rad - slack <= angle <= j.max_rad + slack):
            return None
        out[sid] = t
    return out


def save(bus: Bus, cfg: ArmConfig) -> None:
    """Remember where the demo arm's servos are now. A failure to save is a warning: the
    command itself has done its job."""

    servos = _servos(bus)
    try:
        joints = {j.name: {"id": j.servo_id,
                           "ticks": int(servos[j.servo_id].get("present_position"))}
                  for j in cfg.joints}
    except KeyError:  # a servo removed (setup-ids --dry-run plays with the wire)
        return
    text = json.dumps({"arm": cfg.name, "joints": joints}, indent=2) + "\n"
    path = state_file()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, text, backup=False)
    except OSError as exc:
        log.warning("armctl: could not save the demo arm's pose to %s: %s", path, exc)


__all__ = ["ENV", "remembered", "save", "state_dir", "state_file"]
