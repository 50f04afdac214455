"""``teleop`` and ``record``: a leader arm drives a follower, and sessions (teleop or
hand-guided) are recorded to CSV. The logic is in ``armctl.teleop.loop`` and
``armctl.record.take``; this module opens the arms, shows the status line and writes the
files. Playing recordings back and exporting them: ``armctl.cli.commands_replay``."""

from __future__ import annotations

import contextlib
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from armctl.arm.connect import trace_printer
from armctl.arm.core import Arm
from armctl.bounds import CONTROL_HZ, LEADER_TIMEOUT_MS, SESSION_S
from armctl.calibration.gate import require_calibrated
from armctl.cli.app import State, app, emit, state, user_errors
from armctl.cli.checks import bounded, output_file
from armctl.cli.commands_dataset import is_dataset
from armctl.cli.commands_remote import teleop_remote
from armctl.cli.common import announce, load_config
from armctl.cli.pairs import StatusLine, enter_arm, open_pair
from armctl.clock import RealClock
from armctl.errors import ArmError, ConfigError, UsageError
from armctl.plan.model import joint_map
from armctl.record.recorder import Recorder
from armctl.record.take import LEADER_PREFIX, columns

if TYPE_CHECKING:
    from armctl.arm.core import Arm
    from armctl.config.loader import ArmConfig
    from armctl.record.recorder import Recorder
    from armctl.teleop.loop import Summary


def _recording_file(value: Path) -> Path:
    """FILE of ``record``: refused while the command line is parsed (exit 2), before any arm is
    opened or its torque switched off, if it cannot be written there. A dataset (a directory,
    or no ``.csv`` suffix) is checked by ``armctl.cli.commands_dataset``."""

    return value if is_dataset(value) else output_file(value)


_LEADER = typer.Option(None, "--leader", help="The leader arm's config (TOML); its torque "
                       "goes off and a person moves it.")
_FOLLOWER = typer.Option(None, "--follower", help="The follower arm's config (TOML).")
_LEADER_PORT = typer.Option(None, "--leader-port", help="The leader's serial device "
                            "(overrides its config's port).")
_FOLLOWER_PORT = typer.Option(None, "--follower-port", help="The follower's serial device "
                              "(overrides its config's port).")
_HZ = typer.Option(None, "--hz", help="Follower goal rate, Hz (default: as fast as both "
                   "buses allow).", callback=bounded("--hz", CONTROL_HZ))
_SECONDS = typer.Option(None, "--seconds", help="Stop by itself after this many seconds "
                        "(exit 0); default: until Ctrl-C.",
                        callback=bounded("--seconds", SESSION_S))
_DRY = typer.Option(False, "--dry-run", "-n", help="Both arms on the simulated bus, the "
                    "leader moved by a scripted hand: see it work without hardware.")
_THREADS = typer.Option(False, "--threads", help="Read the leader on its own thread, pipelined "
                        "with the follower's writes (default: one thread drives both buses in "
                        "turn, which measured faster; see docs/benchmarks.md).")
_TIMEOUT = typer.Option(None, "--leader-timeout-ms", help="Hold the follower after the leader "
                        "has been unreadable this long (default: the follower config's "
                        "teleop.leader_timeout_ms, else 100).",
                        callback=bounded("--leader-timeout-ms", LEADER_TIMEOUT_MS))


def _summary(st: State, s: Summary, extra: dict[str, Any] | None = None) -> None:
    data: dict[str, Any] = {
        "cycles": s.cycles, "seconds": round(s.seconds, 3), "rate_hz": round(s.rate_hz, 1),
        "latency_p50_ms": round(s.latency_p50_ms, 3),
        "latency_p99_ms": round(s.latency_p99_ms, 3), "leader_holds": s.holds,
        "saturated_cycles": s.saturated,
    }
    data.update(extra or {})
    text = (f"teleop: {s.cycles} cycles in {s.seconds:.1f} s ({s.rate_hz:.0f} Hz), "
            f"leader->follower latency p50 {s.latency_p50_ms:.2f} ms, "
            f"p99 {s.latency_p99_ms:.2f} ms")
    if s.holds:
        text += f"; held {s.holds} time(s) for a silent leader"
    joints = {n: c for n, c in s.saturated.items() if n != "workspace"}
    if joints:
        text += "; held at a range edge: " + ", ".join(
            f"{n} ({c} cycles)" for n, c in joints.items())
    if "workspace" in s.saturated:  # Teleop counts the workspace holds under this key
        text += f"; held at the workspace edge ({s.saturated['workspace']} cycles)"
    for k, v in (extra or {}).items():
        text += f"\n{k}: {v}"
    emit(st, data, text)


def _session(
    st: State, leader: Path | None, follower: Path | None, leader_port: str | None,
    follower_port: str | None, hz: float | None, seconds: float | None, dry: bool,
    timeout_ms: float | None, out: Path | None, threads: bool = False,
    overwrite: bool = False,
) -> None:

    dry = dry or st.dry_run
    la, fa = open_pair(st, leader, follower, leader_port, follower_port, dry)
    rec: Recorder | None = None
    if out is not None:
        # the file's checks (name free, not locked, creatable, writable) before either port
        # is opened and the leader's torque goes off
        rec = Recorder(out, columns(fa.names) + columns(la.names, LEADER_PREFIX),
                       overwrite=overwrite)
    try:
        _run_session(st, la, fa, seconds, dry, hz, threads, timeout_ms, rec)
    finally:
        if rec is not None and not rec.closed:
            rec.abort()


def _run_session(st: State, la: Arm, fa: Arm, seconds: float | None, dry: bool,
                 hz: float | None, threads: bool, timeout_ms: float | None,
                 rec: Recorder | None) -> None:
    from armctl.teleop.loop import ScriptedHand, Teleop

    line = StatusLine()
    with contextlib.ExitStack() as stack:
        enter_arm(stack, "leader", la)
        enter_arm(stack, "follower", fa)
        hook = ScriptedHand(la) if dry else None
        if dry and fa.bus.sim is not None:
            fa.bus.sim.record_trace = False  # an endless dry run must not grow a trace
        on_sample = None
        if rec is not None:
            def on_sample(t: float, ql: Any, qf: Any) -> None:
                assert rec is not None
                rec.add(t, [math.degrees(v) for v in qf] + [math.degrees(v) for v in ql])

        tele = Teleop(la, fa, hz=hz, threaded=threads, on_status=line, on_sample=on_sample,
                      leader_hook=hook,
                      leader_timeout=None if timeout_ms is None else timeout_ms / 1e3)
        typer.echo("teleop: leader torque off; the follower first moves to the leader's pose "
                   "(a planned, limited move), then follows" + ("" if seconds else
                   "; Ctrl-C stops"), err=True)
        try:
            summary = tele.run(seconds)
        except KeyboardInterrupt:
            line.end()
            extra = None
            if rec is not None:
                saved, problem = _keep_quietly(rec)
                extra = {"recording": problem or (f"{saved} ({rec.rows} samples)" if saved else
                         "none (interrupted before the first sample; no file written)")}
            _summary(st, tele.summary(), extra)
            raise
        except ArmError:
            line.end()
            if rec is not None:
                _keep_until_fault(rec)
            raise
        except BaseException:
            line.end()
            if rec is not None:
                rec.abort()
            raise
        line.end()
        extra = None
        if rec is not None:
            extra = {"recording": f"{rec.commit()} ({rec.rows} samples)"}
        _summary(st, summary, extra)


def _keep(rec: Recorder) -> Path | None:
    """A recording cut short (Ctrl-C, a fault) is kept as the whole file of a shorter session;
    one without a sample leaves no file at all (a header alone is no recording)."""
    if rec.rows == 0:
        rec.abort()
        return None
    return rec.commit()


def _keep_quietly(rec: Recorder) -> tuple[Path | None, str | None]:
    """``_keep`` where another error already ends the command (Ctrl-C, a fault): a file that
    cannot be kept too (the disk full at the last write) is said, truthfully, and does not
    replace that error or its exit code. (path kept or None, what went wrong or None)."""
    try:
        return _keep(rec), None
    except ArmError as exc:  # StorageError, or kept under another name (ConfigError)
        return None, exc.message


def _keep_until_fault(rec: Recorder) -> None:
    """A session ended by a fault (a servo gone, a port unplugged, the disk full): what was
    recorded up to it, and is on disk, is kept (minutes of teaching are not thrown away for a
    loose cable), and said; if nothing could be kept, that is said instead."""
    path, problem = _keep_quietly(rec)
    if problem is not None:
        typer.echo(f"armctl: {problem}", err=True)
    elif path is not None:
        typer.echo(f"armctl: the recording up to the fault is kept: {rec.rows} samples in "
                   f"{path}", err=True)
    else:
        typer.echo("armctl: nothing was recorded before the fault; no file written", err=True)


@app.command("teleop")
@user_errors
def teleop(
    ctx: typer.Context,
    leader: Path | None = _LEADER,
    follower: Path | None = _FOLLOWER,
    leader_port: str | None = _LEADER_PORT,
    follower_port: str | None = _FOLLOWER_PORT,
    hz: float | None = _HZ,
    seconds: float | None = _SECONDS,
    dry_run: bool = _DRY,
    leader_timeout_ms: float | None = _TIMEOUT,
    threads: bool = _THREADS,
    leader_remote: str | None = typer.Option(None, "--leader-remote", help="The leader is the "
                                             "arm served under this name (armctl serve)."),
    follower_remote: str | None = typer.Option(None, "--follower-remote", help="The follower "
                                               "is the arm served under this name."),
) -> None:
    """The follower arm mirrors the leader arm (moved by hand), joint by joint, within the
    follower's limits; held at a range edge where the leader goes beyond it."""
    if leader_remote or follower_remote:  # across processes or hosts: docs/remote.md
        teleop_remote(state(ctx), leader_remote, follower_remote, leader=leader,
                      follower=follower, leader_port=leader_port, follower_port=follower_port,
                      hz=hz, seconds=seconds, dry_run=dry_run,
                      leader_timeout_ms=leader_timeout_ms)
        return
    _session(state(ctx), leader, follower, leader_port, follower_port, hz, seconds, dry_run,
             leader_timeout_ms, None, threads)


from armctl.cli import commands_dataset as _ds  # noqa: E402  (the dataset options)

# lazy imports: `armctl --help` must not import numpy (+100 ms measured, docs/benchmarks.md)


@app.command("record")
@user_errors
def record(
    ctx: typer.Context,
    file: Path = typer.Argument(..., help="CSV file to write (t_s, then JOINT_deg columns), or "
                                "a LeRobot dataset directory (no .csv suffix: created or added "
                                "to; see docs/datasets.md).", callback=_recording_file),
    leader: Path | None = _LEADER,
    follower: Path | None = _FOLLOWER,
    leader_port: str | None = _LEADER_PORT,
    follower_port: str | None = _FOLLOWER_PORT,
    hz: float | None = typer.Option(None, "--hz", help="Teleop: the follower goal rate "
                                    "(default: as fast as possible). Hand-guided: samples per "
                                    "second (default: the config's control rate).",
                                    callback=bounded("--hz", CONTROL_HZ)),
    seconds: float | None = _SECONDS,
    dry_run: bool = typer.Option(False, "--dry-run", "-n", help="On the simulated bus: with "
                                 "--leader/--follower both arms, the leader moved by a scripted "
                                 "hand; else the arm --config names, moved by a scripted hand."),
    threads: bool = _THREADS,
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace FILE if it exists "
                                   "(default: refused, so a take is never lost to a re-run)."),
    episodes: int = _ds.EPISODES, episode_s: float = _ds.EPISODE_S, reset_s: float = _ds.RESET_S,
    task: str = _ds.TASK, fps: int = _ds.FPS, robot_type: str | None = _ds.ROBOT_TYPE,
    units: str | None = _ds.UNITS, camera: list[str] | None = _ds.CAMERA,
) -> None:
    """Record a session to FILE: during teleop (--leader/--follower: the follower's present
    angles and the leader's), or hand-guided (--config: that arm's torque off, moved by hand).
    To a DATASET_DIR: episodes of a LeRobot v3.0 dataset, with cameras (docs/datasets.md)."""
    st = state(ctx)
    if _ds.is_dataset(file):
        for option, value in (("--seconds", seconds), ("--overwrite", overwrite)):
            if value:
                raise UsageError(f"{option} applies to a CSV recording only", hint="a dataset "
                                 "takes --episodes and --episode-s, and is added to, never "
                                 "replaced")
        _ds.record_dataset(st, file, leader=leader, follower=follower, leader_port=leader_port,
                           follower_port=follower_port, hz=hz, dry=dry_run, threads=threads,
                           episodes=episodes, episode_s=episode_s, reset_s=reset_s, task=task,
                           fps=fps, robot_type=robot_type, units=units, cameras=camera)
        return
    _ds.refuse_dataset_options(ctx)
    # every check that can refuse (the options, the configs, calibration, the file: free,
    # creatable, writable) runs before any port is opened or any torque goes off
    if leader is not None or follower is not None:
        _session(st, leader, follower, leader_port, follower_port, None if hz is None else hz,
                 seconds, dry_run, None, file, threads, overwrite)
        return
    given = [o for o, v in (("--leader-port", leader_port), ("--follower-port", follower_port),
                            ("--threads", threads)) if v]
    if given:  # not silently ignored: the user meant something by it
        raise UsageError(f"{given[0]} applies to a teleop recording only",
                         hint="add --leader and --follower, or use --config (and --port) to "
                              "record one arm by hand")
    _record_by_hand(st, file, hz, seconds, dry_run or st.dry_run, overwrite)


def _record_by_hand(st: State, file: Path, hz: float | None, seconds: float | None,
                    dry: bool, overwrite: bool = False) -> None:

    problem = None if seconds is None else SESSION_S.problem(seconds)
    if problem:  # as --seconds' own check: for a caller that did not parse a command line
        raise ConfigError(f"--seconds {problem}")
    cfg = load_config(st)
    # the angles recorded would be nominal ones, which no calibrated arm can replay; and the
    # torque goes off: refused before the port is opened
    require_calibrated(cfg, "its angles would be recorded wrong",
                       allowed=dry or st.allow_uncalibrated, port=st.port)
    rate = cfg.motion.control_hz if hz is None else hz
    problem = CONTROL_HZ.problem(rate)  # the config's rate was checked against it on load
    if problem:
        raise ConfigError(f"--hz {problem}")
    # the file, last of the checks and before the port is opened: the torque goes off only
    # once it is known that the recording can be written (a name in /proc, a name taken, a
    # full disk are refused with the arm untouched)
    names = list(joint_map(cfg.joints).names)
    rec = Recorder(file, columns(names), overwrite=overwrite)
    try:
        _record_arm(st, cfg, rec, names, rate, seconds, dry)
    finally:
        if not rec.closed:
            rec.abort()


def _record_arm(st: State, cfg: ArmConfig, rec: Recorder, names: list[str], rate: float,
                seconds: float | None, dry: bool) -> None:
    from armctl.teleop.loop import ScriptedHand

    sub = State(config=st.config, dry_run=dry, json=st.json, trace=st.trace)
    announce(cfg, sub)
    clock = RealClock()
    with Arm.from_config(cfg, port=st.port, dry_run=dry, clock=clock,
                         trace=trace_printer(cfg) if st.trace else None) as arm:
        if list(arm.names) != names:  # pragma: no cover - one joint order everywhere
            raise AssertionError("the arm's joints are not the config's")
        hand = ScriptedHand(arm) if arm.simulated else None
        arm.bus.set_torque(list(arm.joints.ids), False)
        typer.echo(f"record: {cfg.name} torque off; move it by hand"
                   + ("" if seconds else "; Ctrl-C stops and saves"), err=True)
        t0 = clock.now()
        next_t = t0
        try:
            while seconds is None or clock.now() - t0 < seconds:
                now = clock.now()
                if hand is not None:
                    hand(now)
                q = arm.read_vector()
                rec.add(now - t0, [math.degrees(v) for v in q])
                next_t += 1.0 / rate
                clock.sleep(next_t - clock.now())
        except KeyboardInterrupt:
            saved, problem = _keep_quietly(rec)
            typer.echo(f"armctl: {problem}" if problem else
                       f"recorded {rec.rows} samples to {saved}" if saved else
                       "nothing recorded (interrupted before the first sample; no file written)",
                       err=True)
            raise
        except ArmError:
            _keep_until_fault(rec)
            raise
        except BaseException:
            rec.abort()
            raise
        path = rec.commit()
    emit(st, {"recording": str(path), "samples": rec.rows, "joints": list(arm.names)},
         f"recorded {rec.rows} samples of {', '.join(arm.names)} to {path}")


# for ``armctl.cli.commands_dataset`` (``record DATASET_DIR`` opens the arms the same way)
