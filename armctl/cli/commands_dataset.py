"""LeRobot datasets on the command line: ``record DATASET_DIR`` (called by ``record`` when its
target is a directory, or a name without ``.csv``), ``replay DATASET --episode K`` (called by
``replay``), and ``cameras``. The logic is in ``armctl.record.session`` / ``dataset`` /
``camera``; this module checks everything that can refuse before an arm is opened or its
torque switched off, opens the arms and cameras, and reports."""

from __future__ import annotations

import contextlib
import queue
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import typer

from armctl.arm.connect import trace_printer
from armctl.arm.core import Arm
from armctl.bounds import DATASET_FPS
from armctl.calibration.gate import require_calibrated
from armctl.calibration.lerobot_export import lerobot_calibration
from armctl.cli.app import State, app, emit, state, user_errors
from armctl.cli.common import announce, load_config
from armctl.cli.pairs import StatusLine, enter_arm, open_pair
from armctl.cli.playback import play
from armctl.clock import RealClock
from armctl.errors import ArmError, ConfigError, UsageError
from armctl.plan.model import joint_map

# the camera's source and the key reader are looked up on their modules when used, as the lazy
# imports did: the tests put a scripted camera and scripted keys there
from armctl.record import camera as camera_mod
from armctl.record import session as session_mod
from armctl.record.camera import (
    ENCODER,
    check_cameras,
    list_devices,
    open_check,
    parse_camera,
    pick_encoder,
)
from armctl.record.camera_episode import Camera
from armctl.record.dataset import DatasetWriter, VideoSpec
from armctl.record.dataset_read import read_episode
from armctl.record.lerobot import spec_for
from armctl.record.session import Session, SessionSettings, cameras_running
from armctl.record.take import Recording
from armctl.record.units import UNITS as UNIT_NAMES
from armctl.record.units import default_units, unit_map

# lazy imports: `armctl --help` must not import numpy (+100 ms measured, docs/benchmarks.md)

if TYPE_CHECKING:
    from armctl.config.loader import ArmConfig
    from armctl.record.camera import CameraArg


def is_dataset(path: Path) -> bool:
    """A directory, or a name without the ``.csv`` suffix, is a dataset."""
    return path.is_dir() or path.suffix.lower() != ".csv"


# ------------------------------------------------------------------------ the options
EPISODES = typer.Option(1, "--episodes", help="Dataset: how many episodes to record.")
EPISODE_S = typer.Option(30.0, "--episode-s", help="Dataset: the longest an episode lasts, s "
                         "(at most 1000; right arrow / n ends one sooner).")
RESET_S = typer.Option(10.0, "--reset-s", help="Dataset: time between episodes to put the "
                       "scene back, s (the follower holds; right arrow / n ends it).")
TASK = typer.Option("teleoperated with armctl", "--task", help="Dataset: the task, in words "
                    "(what a language-conditioned policy is told).")
FPS = typer.Option(30, "--fps", help="Dataset: frames per second.")
ROBOT_TYPE = typer.Option(None, "--robot-type", help="Dataset: LeRobot's robot type "
                          "(so101_follower, so100_follower, koch_follower; the joints must "
                          "carry its motor names).")
UNITS = typer.Option(None, "--units", help="Dataset: range (LeRobot's RANGE_M100_100, "
                     "gripper RANGE_0_100) or degrees (LeRobot's use_degrees); default: what "
                     "LeRobot's robot type records by default (so10x_follower: degrees, "
                     "koch_follower: range; other types: range).")
CAMERA = typer.Option(None, "--camera", help="Dataset: NAME=DEVICE[:WIDTHxHEIGHT@FPS] "
                      "(repeatable; DEVICE sim: a simulated camera; mujoco: a MuJoCo render "
                      "of the arm).")


DATASET_OPTIONS = {"episodes": "--episodes", "episode_s": "--episode-s", "reset_s": "--reset-s",
                   "task": "--task", "fps": "--fps", "robot_type": "--robot-type",
                   "units": "--units", "camera": "--camera"}


def refuse_dataset_options(ctx: typer.Context) -> None:
    """A dataset option given for a CSV recording is refused, not ignored (``--camera`` on a
    CSV take would otherwise record no camera without a word)."""
    for name, option in DATASET_OPTIONS.items():
        source = ctx.get_parameter_source(name)  # typer's click, whichever it vendors
        if source is not None and source.name == "COMMANDLINE":
            raise UsageError(f"{option} applies to a dataset, not a CSV recording",
                             hint="record to a directory (a name without .csv) for a LeRobot "
                                  "dataset")


def _settings(episodes: int, episode_s: float, reset_s: float, task: str, fps: int) -> Any:
    problem = DATASET_FPS.problem(fps)
    if problem:
        raise UsageError(f"--fps {problem}")
    s = SessionSettings(episodes, episode_s, reset_s, task, fps)
    try:
        s.check()
    except ArmError as exc:
        raise UsageError(exc.message, hint=exc.hint or None, param=exc.params) from None
    return s


def record_dataset(st: State, root: Path, *, leader: Path | None, follower: Path | None,
                   leader_port: str | None, follower_port: str | None, hz: float | None,
                   dry: bool, threads: bool, episodes: int, episode_s: float, reset_s: float,
                   task: str, fps: int, robot_type: str | None, units: str | None,
                   cameras: list[str] | None) -> None:
    """``armctl record DATASET_DIR``; every refusal comes before any port is opened."""

    settings = _settings(episodes, episode_s, reset_s, task, fps)
    units = units or default_units(robot_type)
    if units not in UNIT_NAMES:
        raise UsageError(f"--units must be one of {', '.join(UNIT_NAMES)}, not {units!r}")
    args = [parse_camera(c) for c in cameras or []]
    check_cameras(args)
    dry = dry or st.dry_run
    teleop = leader is not None or follower is not None or (dry and st.config is None)
    pair = None
    if teleop:  # the arms are made here (their configs checked), their ports opened later
        pair = open_pair(st, leader, follower, leader_port, follower_port, dry)
        cfg = pair[1].config
    else:
        given = [o for o, v in (("--leader-port", leader_port),
                                ("--follower-port", follower_port), ("--threads", threads),
                                ("--hz", hz)) if v]
        if given:
            raise UsageError(f"{given[0]} applies to a teleop recording only",
                             hint="add --leader and --follower (a hand-guided dataset is read "
                                  "at --fps)")

        cfg = load_config(st)
        _check_hand_calibrated(st, cfg, dry)
    pose = Pose()
    writer, um, cams = _prepare(root, cfg, settings, robot_type, units, args, pose)
    try:
        for a in args:
            open_check(a)
        if pair is not None:
            _teleop(st, writer, um, cfg, settings, cams, pair, hz, dry, threads, pose)
        else:
            _by_hand(st, writer, um, cfg, settings, cams, dry, pose)
    finally:
        writer.close()


def _check_hand_calibrated(st: State, cfg: ArmConfig, dry: bool) -> None:
    require_calibrated(cfg, "its values would be recorded wrong",
                       allowed=dry or st.allow_uncalibrated, port=st.port)


class Pose:
    """The follower's latest reading (radians), for a camera that renders the arm."""

    def __init__(self) -> None:
        self.q: Any = None

    def get(self) -> Any:
        return self.q


def _prepare(root: Path, cfg: ArmConfig, settings: Any, robot_type: str | None, units: str,
             args: list[CameraArg], pose: Pose) -> tuple[Any, Any, list[Any]]:

    um = unit_map(cfg, robot_type, units)  # type: ignore[arg-type]
    specs: dict[str, Any] = {}
    cams = []
    clock = RealClock()
    if args:
        encoder, codec = pick_encoder()
        for a in args:
            enc = {k: v for k, v in ENCODER.items() if encoder == "libsvtav1" or k != "preset"}
            specs[a.key] = VideoSpec(a.height, a.width, codec, "yuv420p", enc)
            cams.append(Camera(a, camera_mod.make_source(a, clock.now, cfg, pose.get), settings.fps,
                               encoder))
    writer = DatasetWriter(root, spec_for(cfg, um, settings.fps, specs))
    return writer, um, cams


def _finish(st: State, session: Any, how: str | None = None) -> None:
    r = session.result
    if how:
        r.stopped = how
    data = {"dataset": r.root, "added": r.added, "total_episodes": r.total_episodes,
            "total_frames": r.total_frames, "frames": r.frames, "rerecorded": r.rerecorded,
            "stopped": r.stopped, "cameras": r.cameras,
            "max_sample_age_ms": round(r.max_sample_age_ms, 1)}
    if how:
        typer.echo(r.text(), err=True)
        if st.json:
            emit(st, data, "")
    else:
        emit(st, data, r.text())


def _teleop(st: State, writer: Any, um: Any, cfg: ArmConfig, settings: Any, cams: list[Any],
            pair: tuple[Any, Any], hz: float | None, dry: bool, threads: bool,
            pose: Pose) -> None:

    from armctl.teleop.loop import ScriptedHand, Teleop

    la, fa = pair
    events: queue.Queue[str] = queue.Queue()
    clock = fa.clock
    session = Session(writer, cfg, um, settings, clock=clock.now, cameras=cams, events=events,
                      say=lambda s: typer.echo(s, err=True))
    with contextlib.ExitStack() as stack:
        stack.enter_context(cameras_running(cams))  # a camera that does not deliver: refused
        enter_arm(stack, "leader", la)
        enter_arm(stack, "follower", fa)
        stack.enter_context(session_mod.KeyReader(events))
        hook = ScriptedHand(la) if dry else None
        if dry and fa.bus.sim is not None:
            fa.bus.sim.record_trace = False
        ids = list(fa.joints.ids)

        def run_episode(stop: threading.Event, on_sample: Any, seconds: float) -> None:
            line = StatusLine()
            tele: Teleop | None = None

            def sample(t: float, ql: Any, qf: Any) -> None:
                assert tele is not None
                pose.q = np.array(qf)
                present = np.rint(fa.joints.raw_ticks(qf))
                goals = tele.stream.last_goals
                goal = (np.array([goals[i] for i in ids], dtype=float)
                        if all(i in goals for i in ids) else present)
                on_sample(clock.now(), present, goal)

            tele = Teleop(la, fa, hz=hz, threaded=threads, on_status=line, on_sample=sample,
                          leader_hook=hook, readback_hz=float(settings.fps))
            try:
                s = tele.run(seconds, stop)
            finally:
                line.end()
            typer.echo(f"teleop: {s.rate_hz:.0f} Hz, leader->follower latency p50 "
                       f"{s.latency_p50_ms:.2f} ms, p99 {s.latency_p99_ms:.2f} ms", err=True)

        def hold(seconds: float, stop: threading.Event) -> None:
            stop.wait(seconds)  # no goal is written: the follower holds its last one

        _run(st, session, run_episode, hold)


def _run(st: State, session: Any, run_episode: Any, hold: Any) -> None:
    try:
        session.run(run_episode, hold)
    except KeyboardInterrupt:
        _finish(st, session, "interrupted")
        raise
    except ArmError:
        _finish(st, session, "fault")
        raise
    _finish(st, session)


def _by_hand(st: State, writer: Any, um: Any, cfg: ArmConfig, settings: Any,
             cams: list[Any], dry: bool, pose: Pose) -> None:

    from armctl.teleop.loop import ScriptedHand

    sub = State(config=st.config, dry_run=dry, json=st.json, trace=st.trace)
    announce(cfg, sub)
    clock = RealClock()
    events: queue.Queue[str] = queue.Queue()
    session = Session(writer, cfg, um, settings, clock=clock.now, cameras=cams, events=events,
                      say=lambda s: typer.echo(s, err=True))
    with contextlib.ExitStack() as stack:
        stack.enter_context(cameras_running(cams))
        arm = stack.enter_context(Arm.from_config(
            cfg, port=st.port, dry_run=dry, clock=clock,
            trace=trace_printer(cfg) if st.trace else None))
        stack.enter_context(session_mod.KeyReader(events))
        hand = ScriptedHand(arm) if arm.simulated else None
        ids = list(arm.joints.ids)
        arm.bus.set_torque(ids, False)  # after every check that can refuse
        typer.echo(f"record: {cfg.name} torque off; move it by hand", err=True)
        period = 1.0 / settings.fps

        def run_episode(stop: threading.Event, on_sample: Any, seconds: float) -> None:
            t0 = clock.now()
            nxt = t0
            while not stop.is_set() and clock.now() - t0 < seconds:
                now = clock.now()
                if hand is not None:
                    hand(now)
                ticks = arm.bus.read_positions(ids)
                present = np.array([ticks[i] for i in ids], dtype=float)
                pose.q = arm.joints.to_angles(present)
                on_sample(now, present, None)
                nxt += period
                if nxt < clock.now() - period:
                    nxt = clock.now() + period
                clock.sleep(max(0.0, nxt - clock.now()))

        def hold(seconds: float, stop: threading.Event) -> None:
            stop.wait(seconds)

        _run(st, session, run_episode, hold)


# --------------------------------------------------------------------------------- replay
def replay_dataset(st: State, root: Path, episode: int, speed: float, plot: Path | None) -> None:
    """``armctl replay DATASET --episode K``: the episode's actions mapped back to ticks through
    the arm's calibration and LeRobot's formulas (``Units.to_ticks``, values outside LeRobot's
    bounds refused, never clipped), then replayed as a recording is: planned approach, re-timed
    within every joint's limits, checked whole first."""

    cfg = load_config(st)
    ex, action, times = read_episode(root, episode)
    meta = ex.armctl or {}
    units = meta.get("units")
    if units not in ("range", "degrees"):
        raise ConfigError("the dataset does not say in which units its joints are (no "
                          "meta/armctl.json: not recorded by armctl)", path=str(root),
                          hint="armctl replays the datasets it recorded")
    um = unit_map(cfg, ex.info.get("robot_type"), units)
    names = list((ex.info.get("features") or {}).get("action", {}).get("names") or [])
    if names != um.feature_names:
        raise ConfigError(f"the dataset's joints are {', '.join(names)}, this arm's "
                          f"{', '.join(um.feature_names)}", path=str(root),
                          hint="replay it on the arm it was recorded with (--config)")
    if meta.get("modes") != um.modes:
        raise ConfigError("the dataset's normalisation modes are not this arm's",
                          path=str(root))
    ticks = um.to_ticks(action, where=f"episode {episode}")
    angles = joint_map(cfg.joints).to_angles(ticks)
    rec = Recording(times, tuple(j.name for j in cfg.joints), angles, root)
    if meta.get("calibration") not in (None, _calibration(cfg)):
        typer.echo("armctl: note: the dataset was recorded with another calibration of the "
                   "arm; its values are mapped through this one, as LeRobot would", err=True)

    play(st, rec, f"episode {episode} of {root}", speed, plot)


def _calibration(cfg: ArmConfig) -> Any:
    return lerobot_calibration(cfg)


# -------------------------------------------------------------------------------- cameras
@app.command("cameras")
@user_errors
def cameras(ctx: typer.Context) -> None:
    """List the V4L2 cameras and the modes they offer (for --camera NAME=DEVICE:WxH@FPS)."""

    st = state(ctx)
    devices = list_devices()
    lines = []
    for d in devices:
        if d.get("error"):
            lines.append(f"{d['device']}: cannot be opened: {d['error']}")
            continue
        lines.append(f"{d['device']}: {d.get('card', '?')} ({d.get('driver', '?')})")
        for m in d["modes"]:
            if m.get("width") is None:
                lines.append(f"  {m['format']}: {m.get('note', '')}")
            else:
                rates = ", ".join(f"{f:g}" for f in m["fps"]) or "?"
                lines.append(f"  {m['format']} {m['width']}x{m['height']} @ {rates} fps")
    if not devices:
        lines.append("no V4L2 camera found (/dev/video*); --camera NAME=sim records a "
                     "simulated one")
    emit(st, {"cameras": devices}, "\n".join(lines))


__all__ = ["is_dataset", "record_dataset", "replay_dataset"]

