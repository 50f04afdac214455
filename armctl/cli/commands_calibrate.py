"""``armctl calibrate``: the interactive calibration, ``--check``, and ``--import-lerobot``.

Only typer is imported at start-up; the flow, the bus and tomlkit load when the command runs.
``make_operator`` and ``open_bus`` are module-level so a test can put a hand on the emulated
servos (and capture the bus) while every answer still comes through stdin.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from armctl.cli.app import app, emit, known_joints, state, user_errors
from armctl.errors import CalibrationError

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.calibration.console import Operator
    from armctl.cli.app import State
    from armctl.config.loader import ArmConfig


def make_operator(assume_yes: bool, to_stderr: bool = False) -> Operator:
    """The person at the keyboard (stdin); with ``--json`` the conversation goes to stderr."""
    from armctl.calibration.console import ConsoleOperator

    def write(text: str) -> None:
        typer.echo(text, err=to_stderr)

    return ConsoleOperator(sys.stdin, write, tty=sys.stdin.isatty(), assume_yes=assume_yes)


def open_bus(cfg: ArmConfig, st: State) -> Bus:
    from armctl.arm.connect import make_bus, trace_printer

    return make_bus(cfg, port=st.port, simulate=st.dry_run,
                    trace=trace_printer(cfg) if st.trace else None)


@app.command("calibrate")
@user_errors
def calibrate(
    ctx: typer.Context,
    joint: list[str] | None = typer.Option(
        None, "--joint", "-j", help="Calibrate only this joint (repeat for several); the others "
        "keep their values."),
    yes: bool = typer.Option(False, "--yes", "-y", help="Answer every question yes (scripted "
                             "use); Enter prompts still read a line each."),
    check: bool = typer.Option(False, "--check", help="Compare the servos with the config "
                               "(answering? model? inside the recorded range?); change nothing."),
    zero_only: bool = typer.Option(
        False, "--zero-only", help="Record only the zero pose; keep each joint's direction "
        "and its range in ticks (e.g. after --import-lerobot)."),
    import_lerobot: Path | None = typer.Option(
        None, "--import-lerobot", metavar="FILE", help="Import a LeRobot calibration JSON "
        "instead of measuring."),
    export_lerobot: Path | None = typer.Option(
        None, "--export-lerobot", metavar="FILE", help="Write this config's calibration as a "
        "LeRobot calibration JSON (for LeRobot's robot classes); change nothing else."),
    write_servo_limits: bool = typer.Option(
        False, "--write-servo-limits", help="After saving, also write each range into the "
        "servo's own limit registers (asks first; verified by read-back)."),
    output: Path | None = typer.Option(
        None, "--output", "-o", metavar="FILE", help="Where to save (default: the config file "
        "itself, keeping the previous version as FILE.bak)."),
) -> None:
    """Find each joint's zero, direction and range by moving the arm by hand, and save them."""
    from armctl.cli.common import announce, load_config

    st = state(ctx)
    cfg = load_config(st)
    known_joints(joint or [], [j.name for j in cfg.joints])
    announce(cfg, st)
    if check:
        _check(cfg, st)
        return
    if export_lerobot is not None:  # reads the config only: no bus, no question
        from armctl.calibration import lerobot_export

        if cfg.needs_calibration and not st.allow_uncalibrated:
            raise CalibrationError(
                f"{cfg.name} is not calibrated (needs_calibration = true): LeRobot would get "
                "its nominal values", hint="calibrate it first (or --allow-uncalibrated)")
        written = lerobot_export.write(cfg, export_lerobot)
        emit(st, {"output": str(written), "motors": list(lerobot_export.lerobot_calibration(cfg))},
             f"wrote LeRobot's calibration of {cfg.name} to {written}")
        return
    if cfg.builtin and output is None:
        raise CalibrationError(
            "the built-in demo arm cannot be overwritten",
            hint="pass --output FILE to save the calibrated copy, or --config FILE",
        )
    target = output if output is not None else cfg.path
    assert target is not None
    source_text = _source_text(cfg)
    if import_lerobot is not None:
        _import(cfg, import_lerobot, source_text, target, yes, st)
        return
    if st.dry_run and cfg.bus.backend != "sim":
        raise CalibrationError(
            "--dry-run would calibrate a simulated copy of a real arm and save made-up values",
            hint="drop --dry-run to calibrate the arm, or use --check --dry-run",
        )
    from armctl.calibration.flow import Calibration

    operator = make_operator(yes, st.json)
    bus = open_bus(cfg, st)
    with bus:
        outcome = Calibration(cfg, bus, operator, source_text=source_text, output=target,
                              joints=joint or None,
                              write_servo_limits=write_servo_limits,
                              zero_only=zero_only).run()
    if st.json:
        emit(st, {"saved": outcome.saved, "output": outcome.output, "backup": outcome.backup,
                  "joints": {n: _result_dict(r) for n, r in outcome.results.items()}}, "")
    if not outcome.saved:
        raise typer.Exit(1)


def _source_text(cfg: ArmConfig) -> str:
    if cfg.path is not None:
        from armctl.fileio import UnreadableFile, read_text

        try:
            return read_text(cfg.path)  # the same checks as when it was loaded
        except UnreadableFile as exc:
            raise CalibrationError(f"{cfg.path}: {exc.message}", hint=exc.hint or None) from None
    from importlib import resources

    return resources.files("armctl").joinpath("data/demo-arm.toml").read_text(encoding="utf-8")


def _check(cfg: ArmConfig, st: State) -> None:
    from armctl.calibration.check import check, report

    bus = open_bus(cfg, st)
    with bus:
        checks = check(cfg, bus)
    bad = [c for c in checks if not c.ok]
    uncalibrated = cfg.needs_calibration
    where = f" --config {cfg.path}" if cfg.path else ""

    def text() -> str:
        out = report(checks)
        if uncalibrated:
            out += (f"\n{cfg.name} is NOT CALIBRATED: its config says needs_calibration = true "
                    "(zero, directions and ranges are nominal, not this arm's)")
        return out

    emit(st, {"arm": cfg.name, "ok": not bad and not uncalibrated, "calibrated": not uncalibrated,
              "joints": [c.as_dict() for c in checks]}, text)
    if uncalibrated:
        raise CalibrationError(
            f"{cfg.name} is not calibrated (needs_calibration = true in its config)",
            hint=f"calibrate it: armctl{where} calibrate",
        )
    if bad:
        # a servo whose offset changed, or a reading outside the range: the ranges in ticks no
        # longer apply, so only a full calibration fixes it (never --zero-only)
        where = f"armctl --config {cfg.path}" if cfg.path is not None else "armctl"
        raise CalibrationError(
            f"{len(bad)} of {len(checks)} joint(s) do not match the config",
            hint=f"recalibrate: {where} calibrate",
        )



def _import(cfg: ArmConfig, src: Path, source_text: str, target: Path, yes: bool,
            st: State) -> None:
    from armctl.calibration import lerobot
    from armctl.calibration.result import apply_to_text, describe, diff, validate
    from armctl.fileio import atomic_write

    operator = make_operator(yes, st.json)
    say = operator.say
    results, notes = lerobot.to_results(cfg, lerobot.read_file(src))
    # LeRobot's zero is the middle of each range, not this config's zero pose, which the
    # kinematics assume: the import keeps the arm marked as needing calibration until
    # `calibrate --zero-only` has recorded the real zero pose.
    text = apply_to_text(source_text, results, all_joints=False, path=target)
    validate(text, target, changed=results)
    say(f"From {src} (LeRobot): ranges, directions and offsets imported; zero = the middle "
        "of each recorded range (LeRobot's convention)")
    say(describe(results))
    changes = diff(cfg, results)
    say("Changes from the config:\n" + ("\n".join(changes) if changes else "  (none)"))
    for n in notes:
        say(f"  note: {n}")
    if not operator.confirm(f"Save to {target}?"):
        say("Not saved.")
        raise typer.Exit(1)
    backup = atomic_write(target, text, backup=True)
    say(f"Saved {target}" + (f" (previous version: {backup})" if backup else ""))
    pose = cfg.zero_pose or "every joint at 0 degrees"
    say(f"Next: `armctl --config {target} calibrate --zero-only` to record this config's zero "
        f"pose ({pose}); until then the arm stays marked as needing calibration.")
    if st.json:
        emit(st, {"saved": True, "output": target, "backup": backup, "notes": notes,
                  "joints": {n: _result_dict(r) for n, r in results.items()}}, "")


def _result_dict(r: object) -> dict[str, object]:
    from armctl.calibration.result import JointResult

    assert isinstance(r, JointResult)
    return {"servo_id": r.servo_id, "zero_ticks": r.zero_ticks, "direction": r.direction,
            "min_deg": r.min_deg, "max_deg": r.max_deg, "range_ticks": [r.lo_ticks, r.hi_ticks],
            "homing_offset": r.homing_offset}
