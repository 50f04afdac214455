"""``armctl scan``, ``status``, ``torque`` and ``sim-bus``: the servo bus, without any geometry.

They work from a config (its port, ids and joint names; the demo arm when there is none) or, with
``--backend``, from the options alone (``--port``, ``--baudrate``, ``--protocol``), for a bus whose
servos are not configured yet. Only typer is imported at start-up; the SDKs load on first use.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TYPE_CHECKING, Any

import typer

from armctl.arm import connect  # connect.make_bus: found when called (the tests' wire)
from armctl.bus.models import model_by_number
from armctl.bus.sim.hand import Hand, HandThread
from armctl.bus.sim.hand_remote import HandServer
from armctl.bus.sim.pty import PtyServer
from armctl.cli.app import app, emit, state, user_errors
from armctl.cli.bus_tool import (
    NO_BUS_OPTIONS,
    BusToolOptions,
    bus_tool_options,
    open_tool_bus,
)
from armctl.clock import RealClock
from armctl.config.resolve import resolve_config
from armctl.errors import (
    ArmError,
    BusError,
    PortUnavailableError,
    UnknownModelError,
    UnsupportedError,
    UsageError,
)

# lazy imports: the physics, the joint map and the scripted hand's spans load numpy (+100 ms
# measured), which scan, ping, status and torque without a config do not need

if TYPE_CHECKING:
    from armctl.bus.base import Bus, ServoStatus
    from armctl.cli.app import State

_IDS = typer.Option(None, "--ids", help="Servo ids to ask, e.g. 1-6 or 1,3,7 (default 0-252).")


def parse_ids(text: str) -> list[int]:
    """"1-6,9" -> [1, 2, 3, 4, 5, 6, 9]; refuses anything that is not an id 0..252."""

    out: list[int] = []
    for part in text.replace(" ", "").split(","):
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise UsageError(f"--ids: bad servo id list {text!r}",
                             hint="write ids like 1-6 or 1,3,7") from None
        if not (0 <= a <= 252 and 0 <= b <= 252 and a <= b):
            raise UsageError(f"--ids: servo ids must be 0..252, ascending, not {part!r}",
                             hint="write ids like 1-6 or 1,3,7")
        out.extend(range(a, b + 1))
    if not out:
        raise UsageError("--ids: no servo ids given", hint="write ids like 1-6 or 1,3,7")
    return sorted(set(out))


def _model_name(bus: Bus, number: int) -> str:
    try:
        return model_by_number(number, vendor=bus.backend).name
    except UnknownModelError:
        return f"unknown model {number}"


class ScanProgress:
    """A scan's progress on a terminal (stderr, one line rewritten in place): the speed being
    tried, how far through the ids, how many servos answered. A full scan of every speed takes
    a minute on a real adapter (a silent id costs a timeout), long enough to wonder if it hangs.
    Only on a tty: piped or logged stderr gets no carriage returns."""

    def __init__(self, out: Any, interval_s: float = 0.1) -> None:
        self.out = out
        self.interval_s = interval_s
        self._last = -1.0
        self._width = 0

    def show(self, speed: int, k: int, speeds: int, n: int, ids: int, found: int) -> None:
        now = time.monotonic()
        if n and now - self._last < self.interval_s:
            return
        self._last = now
        servos = "1 servo" if found == 1 else f"{found} servos"
        line = (f"scanning {speed} bps ({k + 1} of {speeds}): id {n + 1} of {ids}, "
                f"{servos} found")
        self._width = max(self._width, len(line))
        self.out.write("\r" + line.ljust(self._width))
        self.out.flush()

    def clear(self) -> None:
        if self._width:
            self.out.write("\r" + " " * self._width + "\r")
            self.out.flush()


@app.command("scan")
@user_errors
@bus_tool_options
def scan(
    ctx: typer.Context,
    tool: BusToolOptions = NO_BUS_OPTIONS,
    ids: str | None = _IDS,
    all_baudrates: bool = typer.Option(False, "--all-baudrates", help="Try every speed the "
                                       "servos can be set to (when the bus speed is unknown)."),
) -> None:
    """List the servos that answer: id, model, and (with --all-baudrates) the speed they use."""
    st = state(ctx)
    wanted = parse_ids(ids) if ids else list(range(0, 253))
    bus, names = open_tool_bus(st, tool)
    found: list[dict[str, Any]] = []
    progress = ScanProgress(sys.stderr) if sys.stderr.isatty() else None
    with bus:
        speeds = list(bus.BAUDRATES) if all_baudrates else [bus.baudrate]
        if all_baudrates and bus.baudrate in speeds:  # the configured speed first
            speeds.remove(bus.baudrate)
            speeds.insert(0, bus.baudrate)
        try:
            for k, speed in enumerate(speeds):
                if speed != bus.baudrate:
                    bus.set_baudrate(speed)
                if progress is None and len(speeds) > 1:
                    # not a terminal (a log, a pipe): no redrawn line, but a minute of silence
                    # reads as a hang; one line per speed on stderr (stdout stays the table)
                    print(f"scan: trying {speed} bps ({k + 1} of {len(speeds)}), "
                          f"{len(found)} found so far", file=sys.stderr, flush=True)
                for n, sid in enumerate(wanted):
                    if progress is not None:
                        progress.show(speed, k, len(speeds), n, len(wanted), len(found))
                    for hit, number in bus.scan([sid]).items():
                        found.append({"id": hit, "model": _model_name(bus, number),
                                      "model_number": number, "baudrate": speed,
                                      "joint": names.get(hit)})
        finally:
            if progress is not None:
                progress.clear()

    def text() -> str:
        if not found:
            where = "any speed" if all_baudrates else f"{speeds[0]} bps"
            return f"no servo answered on {bus.port} at {where}"
        lines = [f"{'id':>3}  {'model':<14} {'number':>6}  {'baud':>8}  joint"]
        for f in found:
            lines.append(f"{f['id']:>3}  {f['model']:<14} {f['model_number']:>6}  "
                         f"{f['baudrate']:>8}  {f['joint'] or '-'}")
        return "\n".join(lines)

    emit(st, found, text)


def _status_row(s: ServoStatus, joint: str | None, model: str) -> dict[str, Any]:
    return {
        "id": s.servo_id, "joint": joint, "model": model, "position": s.position,
        "voltage": s.voltage, "temperature": s.temperature, "load": s.load, "moving": s.moving,
        "torque": s.torque_enabled, "errors": list(s.error_flags),
    }


def _fmt(value: float | None, spec: str, unit: str) -> str:
    return "-" if value is None else f"{value:{spec}}{unit}"


@app.command("status")
@user_errors
@bus_tool_options
def status(
    ctx: typer.Context,
    tool: BusToolOptions = NO_BUS_OPTIONS,
    ids: str | None = _IDS,
    watch: bool = typer.Option(False, "--watch", "-w", help="A live table, read again every "
                               "--interval seconds until Ctrl-C."),
    interval: float = typer.Option(0.5, "--interval", help="--watch: seconds between reads "
                                   "(0.05..60)."),
    count: int = typer.Option(0, "--count", help="--watch: stop after this many tables "
                              "(0: until Ctrl-C)."),
) -> None:
    """One line per servo: position (ticks), voltage, temperature, load, torque, error flags.

    A servo that does not answer gets a line saying so; the exit code is then non-zero.
    With --watch the table is read again and redrawn until Ctrl-C."""

    st = state(ctx)
    if not (math.isfinite(interval) and 0.05 <= interval <= 60):
        raise UsageError(f"--interval must be 0.05..60 seconds, not {interval:g}")
    if count < 0:
        raise UsageError(f"--count must be 0 (no end) or more, not {count}")
    if (count or interval != 0.5) and not watch:
        raise UsageError("--interval and --count apply to --watch only", hint="add --watch")
    bus, names = open_tool_bus(st, tool)
    if st.physics:  # before the port opens: refused unless the bus is simulated
        from armctl.physics.world import (
            attach_configured,  # here: +100 ms measured (numpy: bus tools need none)
        )

        world = attach_configured(resolve_config(st.config), bus)
        world.engage_all()  # the simulated arm holds its pose, as a powered one would
    failed = None
    with bus:
        targets = parse_ids(ids) if ids else sorted(names)
        if not targets:
            raise UsageError("no servos to report on",
                             hint="pass --ids (armctl scan lists what is on the bus)")
        if not watch:
            rows, failed = _status_rows(bus, targets, names)
            emit(st, rows, lambda: _status_text(rows))
        else:
            failed = _watch_table(st, bus, targets, names, interval, count)
    if failed is not None:
        raise typer.Exit(failed.exit_code)


def _status_rows(bus: Bus, targets: list[int], names: dict[int, str]) -> tuple[
        list[dict[str, Any]], Any]:
    rows: list[dict[str, Any]] = []
    failed: ArmError | None = None
    for sid in targets:
        try:
            s = bus.read_status(sid)
            rows.append(_status_row(s, names.get(sid), bus.model_of(sid).name))
        except PortUnavailableError:
            raise
        except BusError as exc:
            failed = failed or exc
            rows.append({"id": sid, "joint": names.get(sid), "error": str(exc)})
    return rows, failed


def _status_text(rows: list[dict[str, Any]]) -> str:
    """The status table; the joint column as wide as the longest name (``shoulder_lift``
    overflowed a fixed 10 and pushed its row out of line)."""
    w = max([10, *(len(r["joint"] or "-") for r in rows)])
    lines = [f"{'id':>3}  {'joint':<{w}} {'position':>8} {'volt':>6} {'temp':>6} {'load':>7}"
             f"  torque  errors"]
    for r in rows:
        head = f"{r['id']:>3}  {r['joint'] or '-':<{w}}"
        if "error" in r:
            lines.append(f"{head} {r['error']}")
            continue
        torque = "-" if r["torque"] is None else ("on" if r["torque"] else "off")
        lines.append(
            f"{head} {r['position']:>8} {_fmt(r['voltage'], '5.1f', 'V'):>6} "
            f"{_fmt(r['temperature'], '4.0f', 'C'):>6} {_fmt(r['load'], '6.1f', '%'):>7}"
            f"  {torque:<6}  {', '.join(r['errors']) or 'ok'}"
        )
    return "\n".join(lines)


def _watch_table(st: State, bus: Bus, targets: list[int], names: dict[int, str],
                 interval: float, count: int) -> Any:
    """``status --watch``: redraw in place on a terminal, else one table after another (each
    headed by its time); with --json one line of rows per read. Ctrl-C ends it quietly."""

    clock = bus.clock
    live = sys.stdout.isatty() and not st.json
    t0 = clock.now()
    shown = 0
    failed = None
    try:
        while count == 0 or shown < count:
            rows, bad = _status_rows(bus, targets, names)
            failed = failed or bad
            stamp = clock.now() - t0
            if st.json:
                emit(st, {"t_s": round(stamp, 3), "servos": rows}, "")
            else:
                text = f"t = {stamp:7.1f} s  ({time.strftime('%H:%M:%S')})\n{_status_text(rows)}"
                typer.echo(("\x1b[H\x1b[J" + text) if live else text + "\n")
            shown += 1
            if count == 0 or shown < count:
                clock.sleep(interval)
    except KeyboardInterrupt:
        typer.echo("", err=True)
    return failed


@app.command("torque")
@user_errors
@bus_tool_options
def torque(
    ctx: typer.Context,
    switch: str = typer.Argument(..., metavar="on|off", help="on: hold position; off: limp."),
    joints: list[str] | None = typer.Argument(None, metavar="[JOINT...]",
                                              help="Joint names or servo ids (default: all)."),
    tool: BusToolOptions = NO_BUS_OPTIONS,
) -> None:
    """Switch torque on or off for some or all joints (off: support the arm first!)."""

    st = state(ctx)
    word = switch.strip().lower()
    if word not in ("on", "off"):
        raise UsageError(f"torque takes on or off, not {switch!r}",
                         hint="e.g. armctl torque off elbow")
    bus, names = open_tool_bus(st, tool)
    by_name = {name: sid for sid, name in names.items()}
    targets: list[int] = []
    for j in joints or []:
        if j in by_name:
            targets.append(by_name[j])
        elif j.isascii() and j.isdigit() and 0 <= int(j) <= 252:  # not "¹": str.isdigit()
            targets.append(int(j))
        else:
            known = ", ".join(sorted(by_name)) or "none configured"
            raise UsageError(f"unknown joint {j!r}", hint=f"joints: {known}; or a servo id")
    if not targets:
        targets = sorted(names)
    if not targets:
        raise UsageError("no servos to switch", hint="name the servo ids: armctl torque off 1 2")
    with bus:
        if word == "on":
            bus.engage(_hold_goals(st, bus, targets, not tool.without_config))
        else:
            bus.set_torque(targets, False)
    done = [{"id": sid, "joint": names.get(sid), "torque": word == "on"} for sid in targets]
    emit(st, done, lambda: f"torque {word}: " + ", ".join(
        f"{names[s]} ({s})" if s in names else f"servo {s}" for s in targets))


def _hold_goals(st: State, bus: Bus, targets: list[int], configured: bool) -> dict[int, int]:
    """Goals that hold each servo exactly where it is, so switching torque on never moves it
    (a servo drives to its old goal register otherwise). Configured joints resting well outside
    their range are refused instead: torque on there would hold the arm somewhere it must not be.
    """
    present = bus.read_positions(targets)
    if not configured:
        return present

    cfg = resolve_config(st.config)
    known = [j for j in cfg.joints if j.servo_id in present]
    if not known:
        return present
    from armctl.plan.model import joint_map  # here: +100 ms measured (numpy: bus tools need none)

    jm = joint_map(known)
    hold = dict(present)
    hold.update(jm.hold_ticks(jm.angles_from_dict(present)))
    return hold


@app.command("sim-bus")
@user_errors
def sim_bus(
    ctx: typer.Context,
    hand: bool = typer.Option(
        False, "--hand", help="A scripted hand moves the emulated joints (torque off only) as "
        "a person moves a leader arm: serve it as teleop's --leader-port, or record it. It "
        "also listens on a socket (printed) for calibrate --hand-at SOCKET."),
) -> None:
    """Emulate the config's servos (the demo arm's without --config) on a pseudo-terminal.

    Prints the tty path and serves until Ctrl-C: point ``armctl --port PATH`` (with a config for
    real hardware of the same servos) or the vendors' own tools at it."""

    if sys.platform == "win32":
        raise UnsupportedError("sim-bus needs pseudo-terminals, which Windows does not have",
                               hint="use --dry-run, or run sim-bus on Linux or macOS")

    st = state(ctx)
    cfg = resolve_config(st.config)
    bus = connect.make_bus(cfg, simulate=True, clock=RealClock())
    wire = bus.sim
    assert wire is not None  # simulate=True: always emulated
    server = PtyServer(wire)
    path = server.start()
    ids = ", ".join(f"{sid} ({wire.servos[sid].model.name})" for sid in sorted(wire.servos))
    mover = control = None
    if hand:
        wire.record_trace = False  # served until Ctrl-C: the trace must not grow for hours
        from armctl.calibration.hand import (
            spans,  # here: +100 ms measured (numpy: bus tools need none)
        )

        the_hand = Hand(wire, spans(cfg))
        control = HandServer(the_hand)
        mover = HandThread(the_hand, pause=control.pause)
    typer.echo(path)
    typer.echo(f"serving {cfg.bus.family} servos {ids} at {wire.baudrate} bps"
               + ("; a scripted hand moves every joint whose torque is off" if hand else "")
               + "; Ctrl-C stops", err=True)
    try:
        if control is not None and mover is not None:
            sock = control.start()
            typer.echo(f"hand: {sock} (calibrate --port {path} --hand-at {sock} --output FILE "
                       "tells it what to do)", err=True)
            mover.start()
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        typer.echo("sim-bus: stopped", err=True)
    finally:
        if mover is not None:
            mover.stop()
        if control is not None:
            control.stop()
        server.stop()
