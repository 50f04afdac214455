"""The calibration gate: the one place that decides whether an arm is calibrated, refuses what an
uncalibrated arm must not do, and says what to do about it.

A config marked ``needs_calibration = true`` (the packaged templates, a LeRobot import before its
zero pose is recorded) has nominal zero ticks, directions and ranges: every angle computed from
them, and every range check built on them, may be wrong. So a move could go anywhere, a teleop
session would mirror wrong angles, a recording would store them. Every such refusal goes through
``require_calibrated``: one wording ("NAME is not calibrated ...: what it would do; calibrate it
first: the command"), one exit code (7, ``CalibrationError``), one answer to "which command
calibrates this arm" (``calibrate_command``). Reporters (the CLI's warning, ``calibrate
--check``'s table) ask ``needs_calibrating``.

The library's words name no command-line option: a refusal the caller may override carries
``override="allow_uncalibrated"`` (the Python switch, ``Arm.allow_uncalibrated``), and the CLI
adds its own spelling of it (``--allow-uncalibrated``) where it reports the error.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from armctl.config import locate
from armctl.errors import CalibrationError

if TYPE_CHECKING:
    from armctl.config.loader import ArmConfig

#: the switch that lets an uncalibrated arm move anyway (``Arm.allow_uncalibrated``); carried by
#: the refusal as ``CalibrationError.override`` so a front end can name its own spelling of it
OVERRIDE = "allow_uncalibrated"


def needs_calibrating(cfg: ArmConfig) -> bool:
    """Whether ``cfg`` says its arm is not calibrated yet (``needs_calibration = true``)."""
    return cfg.needs_calibration


def ranges_known(cfg: ArmConfig) -> bool:
    """Whether ``cfg``'s joint ranges are this arm's: recorded by a calibration (the arm is not
    marked as needing one) or imported (every joint carries the homing offset a calibration or
    a LeRobot import writes; the packaged templates carry none). ``calibrate --zero-only`` keeps
    the ranges, so only over known ones may it clear ``needs_calibration``: a nominal config's
    placeholder ranges would otherwise pass the gate."""
    if not cfg.needs_calibration:
        return True
    return bool(cfg.joints) and all(j.homing_offset is not None for j in cfg.joints)


def calibrate_command(cfg: ArmConfig, port: str | None = None) -> str:
    """The command that calibrates ``cfg`` from the state it is in: what the gate's refusals
    and the warnings tell the user to run.

    A LeRobot import leaves every joint with a homing offset and its zero in the middle of its
    range (LeRobot's convention), and the arm marked as needing calibration: what it lacks is the
    zero pose, which ``calibrate --zero-only`` records. Anything else needs ``calibrate``.
    """
    if cfg.path is not None and locate.is_packaged(cfg.path):  # calibrate refuses to save
        # into the templates
        kind = next((k for k, t in locate.TEMPLATES.items() if t.file == cfg.path.name),
                    "so101-follower")
        return f"armctl init {kind} NAME, then armctl --config NAME calibrate"
    where = f"armctl --config {cfg.path}" if cfg.path is not None else "armctl"
    if cfg.bus.backend != "sim" and not cfg.bus.port:  # as printed, it must find the arm
        where += f" --port {port or 'DEVICE'}"
    # imported: every joint has its homing offset and the arm still needs calibrating (a range
    # wider than a URDF's limits is narrowed on import, so its middle is no test of an import)
    if cfg.needs_calibration and ranges_known(cfg):
        return f"{where} calibrate --zero-only"
    return f"{where} calibrate"


def require_calibrated(cfg: ArmConfig, refused: str, *, role: str | None = None,
                       allowed: bool = False, overridable: bool = True,
                       port: str | None = None) -> None:
    """Refuse (``CalibrationError``, exit 7) if ``cfg``'s arm is not calibrated.

    ``refused``: what is refused and why, in a few words ("refusing to move it", "its angles
    would be recorded wrong"). ``role`` names the arm of a pair ("leader"). ``allowed``: the
    caller's explicit pass (a dry run, where nothing real moves, or ``allow_uncalibrated``).
    ``overridable``: whether such a pass exists here (teleop has none: it mirrors calibrated
    angles only); the refusal then carries ``override`` for the front end to name. ``port``:
    the port the calibrate command should name when the config has none.
    """
    if allowed or not needs_calibrating(cfg):
        return
    who = cfg.name if role is None else f"the {role} arm {cfg.name!r}"
    raise CalibrationError(
        f"{who} is not calibrated (its config marks it as needing calibration: "
        f"needs_calibration = true): {refused}",
        hint=f"calibrate it first: {calibrate_command(cfg, port)}",
        override=OVERRIDE if overridable else None,
    )


__all__ = ["OVERRIDE", "calibrate_command", "needs_calibrating", "ranges_known",
           "require_calibrated"]
