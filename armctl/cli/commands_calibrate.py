"""``armctl calibrate``: the interactive calibration, ``--check``, and ``--import-lerobot``.

Only typer is imported at start-up; the flow, the bus and tomlkit load when the command runs.
``make_operator`` and ``open_bus`` are module-level so a test can put a hand on the emulated
servos (and capture the bus) while every answer still comes through stdin.
"""

from __future__ import annotations

import sys
from importlib import resources  # here: +3 ms measured, for the demo arm only
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from armctl.arm import connect  # connect.make_bus: found when called (the tests' wire)
from armctl.arm.connect import trace_printer
from armctl.calibration import lerobot, lerobot_export
from armctl.calibration.check import check, report
from armctl.calibration.console import ConsoleOperator
from armctl.calibration.flow import Calibration
from armctl.calibration.gate import (
    calibrate_command,
    needs_calibrating,
    ranges_known,
    require_calibrated,
)
from armctl.calibration.result import JointResult, apply_to_text, describe, diff, validate
from armctl.cli.app import app, emit, known_joints, state, user_errors
from armctl.cli.common import announce, load_config
from armctl.config import loader, locate
from armctl.errors import ArmError, CalibrationError, UsageError
from armctl.fileio import UnreadableFile, atomic_write, read_text, write_error

# lazy imports: `armctl --help` must not import numpy (+100 ms measured, docs/benchmarks.md)

if TYPE_CHECKING:
    from collections.abc import Callable

    from armctl.bus.base import Bus
    from armctl.calibration.console import Operator
    from armctl.calibration.result import JointResult
    from armctl.cli.app import State
    from armctl.config.loader import ArmConfig


def make_operator(assume_yes: bool, to_stderr: bool = False) -> Operator:
    """The person at the keyboard (stdin); with ``--json`` the conversation goes to stderr."""

    def write(text: str) -> None:
        typer.echo(text, err=to_stderr)

    return ConsoleOperator(sys.stdin, write, tty=sys.stdin.isatty(), assume_yes=assume_yes)


def open_bus(cfg: ArmConfig, st: State) -> Bus:
    return connect.make_bus(cfg, port=st.port, simulate=st.dry_run,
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
    hand: bool = typer.Option(
        False, "--hand", help="With --dry-run (or a sim config): a scripted hand moves the "
        "emulated joints and presses Enter, to try the whole flow without an arm (a real "
        "arm's config is saved only with --output)."),
    hand_at: str | None = typer.Option(
        None, "--hand-at", metavar="SOCKET", help="The scripted hand of `armctl sim-bus "
        "--hand` (the socket it prints), with --port its pty: the whole flow over a real "
        "serial port; saved only with --output."),
) -> None:
    """Find each joint's zero, direction and range by moving the arm by hand, and save them."""

    st = state(ctx)
    cfg = load_config(st)
    known_joints(joint or [], [j.name for j in cfg.joints])
    announce(cfg, st)
    if check:
        _check(cfg, st)
        return
    if export_lerobot is not None:  # reads the config only: no bus, no question
        require_calibrated(cfg, "LeRobot would get its nominal values",
                           allowed=st.allow_uncalibrated, port=st.port)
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
    simulated = st.dry_run or cfg.bus.backend == "sim"
    if hand_at is not None and (simulated or hand or import_lerobot is not None):
        raise UsageError("--hand-at moves the arm sim-bus --hand serves: it needs --port (its "
                         "pty), not --dry-run, --hand or --import-lerobot",
                         hint="e.g. armctl --config NAME --port /dev/pts/N calibrate --hand-at "
                         "SOCKET --output FILE")
    if hand and (not simulated or import_lerobot is not None):
        raise UsageError("--hand moves emulated servos: it needs --dry-run (or a sim config), "
                         "and has nothing to do with --import-lerobot",
                         hint="add --dry-run, e.g. armctl --config NAME --dry-run calibrate "
                         "--hand")
    # a scripted hand on a real arm's config (a dry run, or sim-bus's arm behind a pty):
    # made-up values never go into that config, only to --output
    made_up = (hand and st.dry_run and cfg.bus.backend != "sim") or hand_at is not None
    saving = not (made_up and output is None)
    if saving:
        _refuse_packaged(target)
    source_text = _source_text(cfg)
    if import_lerobot is not None:
        _import(cfg, import_lerobot, source_text, target, yes, st)
        return
    if st.dry_run and cfg.bus.backend != "sim" and not hand:
        raise CalibrationError(
            "--dry-run would calibrate a simulated copy of a real arm, and nobody moves it",
            hint="add --hand for a scripted hand (saved only with --output FILE), drop "
            "--dry-run to calibrate the arm, or use --check --dry-run",
        )

    bus = open_bus(cfg, st)
    if hand or hand_at is not None:
        from armctl.calibration.hand import HandOperator

        operator: Operator = HandOperator(
            cfg, bus, lambda text: typer.echo(text, err=st.json), save=saving, remote=hand_at)
        if not saving:
            typer.echo(f"armctl: dry run with a scripted hand: the result is shown, not saved "
                       f"into {cfg.path} (pass --output FILE to keep it)", err=True)
    else:
        operator = make_operator(yes, st.json)
    with bus:
        outcome = Calibration(cfg, bus, operator, source_text=source_text, output=target,
                              joints=joint or None,
                              write_servo_limits=write_servo_limits,
                              zero_only=zero_only).run()
    if st.json:
        emit(st, {"saved": outcome.saved, "output": outcome.output, "backup": outcome.backup,
                  "joints": {n: _result_dict(r) for n, r in outcome.results.items()}}, "")
    if not outcome.saved and saving:
        raise typer.Exit(1)


def _refuse_packaged(target: Path) -> None:
    """Never save into armctl's packaged templates (also reached through the repository's
    ``config/`` link): they are every user's starting point, and an upgrade replaces them."""

    if not locate.is_packaged(target):
        return
    kinds = [k for k, t in locate.TEMPLATES.items() if t.file == Path(target).name]
    kind = kinds[0] if kinds else "so101-follower"
    raise CalibrationError(
        f"{target} is one of armctl's packaged templates; a calibration is not saved there",
        hint=f"make your own copy with `armctl init {kind} NAME` and run `armctl --config NAME "
        "calibrate`, or pass --output FILE")


def _source_text(cfg: ArmConfig) -> str:
    if cfg.path is not None:
        try:
            return read_text(cfg.path)  # the same checks as when it was loaded
        except UnreadableFile as exc:
            raise CalibrationError(f"{cfg.path}: {exc.message}", hint=exc.hint or None,
                                   param=exc.params) from None

    return resources.files("armctl").joinpath("data/demo-arm.toml").read_text(encoding="utf-8")


def _check(cfg: ArmConfig, st: State) -> None:
    bus = open_bus(cfg, st)
    with bus:
        checks = check(cfg, bus)
    bad = [c for c in checks if not c.ok]

    uncalibrated = needs_calibrating(cfg)

    def text() -> str:
        out = report(checks)
        if uncalibrated and ranges_known(cfg):  # imported: only the zero pose is missing
            out += (f"\n{cfg.name} is NOT CALIBRATED yet: ranges, directions and homing "
                    "offsets were imported, the zero pose is not recorded")
        elif uncalibrated:
            out += (f"\n{cfg.name} is NOT CALIBRATED: its config says needs_calibration = true "
                    "(zero, directions and ranges are nominal, not this arm's)")
        return out

    emit(st, {"arm": cfg.name, "ok": not bad and not uncalibrated, "calibrated": not uncalibrated,
              "joints": [c.as_dict() for c in checks]}, text)
    # the check passes only on a calibrated arm, --allow-uncalibrated or not (what is missing:
    # the report above)
    require_calibrated(cfg, "the check passes on a calibrated arm only", overridable=False,
                       port=st.port)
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
    operator = make_operator(yes, st.json)
    say = operator.say
    results, notes = lerobot.to_results(cfg, lerobot.read_file(src))
    # LeRobot's zero is the middle of each range, not this config's zero pose, which the
    # kinematics assume: the import keeps the arm marked as needing calibration until
    # `calibrate --zero-only` has recorded the real zero pose.
    text = apply_to_text(source_text, results, all_joints=False, path=target, every_offset=True)
    validate(text, target, changed=results)
    say(f"From {src} (LeRobot): ranges, directions and offsets imported; zero = the middle "
        "of each recorded range (LeRobot's convention)")
    say(describe(results))
    changes = diff(cfg, results)
    say("Changes from the config:\n" + ("\n".join(changes) if changes else "  (none)"))
    for n in notes:
        say(f"  note: {n}")
    _compare_offsets(cfg, results, st, say)
    if not operator.confirm(f"Save to {target}?"):
        say("Not saved.")
        raise typer.Exit(1)
    try:
        backup = atomic_write(target, text, backup=True)
    except OSError as exc:  # a full disk (exit 8), a place that takes no file (exit 3)
        raise write_error("could not save", exc, target,
                          hint="nothing was saved; the config is as it was") from None
    say(f"Saved {target}" + (f" (previous version: {backup})" if backup else ""))
    pose = cfg.zero_pose or "every joint at 0 degrees"

    saved_cfg = loader.load(target)
    say(f"Next: `{calibrate_command(saved_cfg, st.port)}` to record this config's zero pose "
        f"({pose}); until then the arm stays marked as needing calibration.")
    if st.json:
        emit(st, {"saved": True, "output": target, "backup": backup, "notes": notes,
                  "joints": {n: _result_dict(r) for n, r in results.items()}}, "")


def _compare_offsets(cfg: ArmConfig, results: dict[str, JointResult], st: State,
                     say: Callable[[str], None]) -> None:
    """The file's homing offsets against the servos', before anything is saved. The imported
    ranges are ticks as the servos reported them with the file's offsets: a servo holding
    another offset (re-homed since, or another arm's file) reads other ticks for the same pose,
    so the import is refused there (the later ``--zero-only`` would refuse it anyway)."""

    wanted = {r.servo_id: (n, r.homing_offset) for n, r in results.items()
              if r.homing_offset is not None}
    if not wanted:
        return
    if st.dry_run or cfg.bus.backend == "sim":  # emulated servos hold the config's offsets
        say("  homing offsets: not compared (simulated servos)")
        return
    if not (st.port or cfg.bus.port):
        say("  homing offsets: not compared with the servos (no port): add --port DEVICE to "
            "compare them before saving")
        return
    try:
        bus = open_bus(cfg, st)
        with bus:
            held = {sid: bus.read(sid, "homing_offset") for sid in wanted}
    except ArmError as exc:
        say(f"  homing offsets: not compared with the servos ({exc.message})")
        return
    same = [f"{n} {off}" for sid, (n, off) in wanted.items() if held[sid] == off]
    differ = [f"{n} (servo {sid}): servo {held[sid]}, file {off}"
              for sid, (n, off) in wanted.items() if held[sid] != off]
    if not differ:
        say(f"  homing offsets: all {len(same)} match the servos ({', '.join(same)})")
        return

    raise CalibrationError(
        f"the file's homing offsets do not match the servos for {len(differ)} joint(s): "
        + "; ".join(differ) + " (re-homed since, or another arm's file); nothing was saved",
        hint=f"calibrate fully: {calibrate_command(cfg, st.port).removesuffix(' --zero-only')}"
        ", or import the file recorded on these servos")


def _result_dict(r: object) -> dict[str, object]:
    assert isinstance(r, JointResult)
    return {"servo_id": r.servo_id, "zero_ticks": r.zero_ticks, "direction": r.direction,
            "min_deg": r.min_deg, "max_deg": r.max_deg, "range_ticks": [r.lo_ticks, r.hi_ticks],
            "homing_offset": r.homing_offset}
