"""``armctl record DATASET_DIR``: episodes recorded straight into a LeRobot v3.0 dataset.

A session is ``--episodes N`` episodes of at most ``--episode-s S`` seconds each, with ``--reset-s
R`` between them to put the scene back (the follower holds its last goal, nothing is recorded).
During teleop each episode is a teleop session of its own (``armctl.teleop.loop.Teleop``: the
follower first moves to the leader's pose by a planned move, then follows); hand-guided, the arm's
torque is off and it is read at the dataset's rate.

Frames: the follower is read back at the dataset's fps; frame k of an episode takes the
reading nearest to the episode's first reading + k / fps (exact ticks, never interpolated), and
its ``action`` is the goal the follower had been sent then (teleop) or the next frame's reading
(hand-guided). Cameras (``armctl.record.camera``) match their frames to the same instants.

Keys (a terminal only; LeRobot's are the arrows and Esc, ``utils/control_utils.py``
``init_keyboard_listener``): right arrow or ``n``: end this episode (kept) or the reset now;
left arrow or ``r``: throw this episode away and record it again; Esc or ``q``: keep this
episode and stop. Ctrl-C stops too, keeping the episodes finished before it (the one in progress
is lost, by design: it is incomplete). A fault (a servo gone, a camera that stops delivering)
ends the session the same way, said.
"""

# lazy imports: termios and tty are POSIX-only, needed only to read keys from a terminal

from __future__ import annotations

import contextlib
import math
import os
import queue
import select
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl.errors import ArmError, ConfigError
from armctl.record.camera import CameraError
from armctl.record.dataset import (
    MAX_EPISODE_S,
    DatasetWriteError,
    DatasetWriter,
    Episode,
    write_failed,
)
from armctl.record.lerobot import nearest_rows
from armctl.record.units import check_ticks

if TYPE_CHECKING:
    from armctl.config.loader import ArmConfig
    from armctl.record.camera_episode import Camera
    from armctl.record.units import UnitMap

NEXT, RERECORD, STOP = "next", "rerecord", "stop"
KEYS_HELP = "keys: right arrow or n = next episode, left arrow or r = re-record, Esc or q = stop"


class KeyReader:
    """Keys from a terminal (cbreak mode, restored on exit) into ``events``; nothing when stdin
    is not a terminal (a pipe is never read: it may be another program's)."""

    def __init__(self, events: queue.Queue[str]) -> None:
        self.events = events
        self._stop = threading.Event()
        self._old: Any = None
        self._thread: threading.Thread | None = None

    def __enter__(self) -> KeyReader:
        if not sys.stdin.isatty():
            return self
        import termios
        import tty

        fd = sys.stdin.fileno()
        self._old = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        self._thread = threading.Thread(target=self._run, args=(fd,), daemon=True,
                                        name="record-keys")
        self._thread.start()
        return self

    def _run(self, fd: int) -> None:
        while not self._stop.is_set():
            r, _, _ = select.select([fd], [], [], 0.1)
            if not r:
                continue
            b = os.read(fd, 1)
            if b == b"\x1b":
                r, _, _ = select.select([fd], [], [], 0.05)
                seq = os.read(fd, 2) if r else b""
                ev = {b"[C": NEXT, b"[D": RERECORD}.get(seq, STOP if not seq else None)
            else:
                ev = {b"n": NEXT, b"r": RERECORD, b"q": STOP}.get(b.lower())
            if ev is not None:
                self.events.put(ev)

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
        if self._old is not None:
            import termios

            termios.tcsetattr(sys.stdin.fileno(), termios.TCSADRAIN, self._old)


@dataclass(frozen=True)
class SessionSettings:
    episodes: int = 1
    episode_s: float = 30.0
    reset_s: float = 10.0
    task: str = "teleoperated with armctl"
    fps: int = 30

    def check(self) -> None:
        if not 1 <= self.episodes <= 100_000:
            raise ConfigError(f"episodes must be from 1 to 100000, not {self.episodes}",
                              param="episodes")
        if not (math.isfinite(self.episode_s) and 0 < self.episode_s <= MAX_EPISODE_S):
            raise ConfigError(f"episode_s must be above 0 and at most {MAX_EPISODE_S:g} s "
                              f"(LeRobot's float32 timestamps), not {self.episode_s:g}",
                              param="episode_s")
        if not (math.isfinite(self.reset_s) and 0 <= self.reset_s <= 3600):
            raise ConfigError(f"reset_s must be from 0 to 3600 s, not {self.reset_s:g}",
                              param="reset_s")
        if not self.task.strip():
            raise ConfigError("task must not be empty", hint="describe what is done, in words",
                              param="task")


@dataclass
class Result:
    root: str
    added: int = 0
    total_episodes: int = 0
    total_frames: int = 0
    frames: list[int] = field(default_factory=list)
    rerecorded: int = 0
    stopped: str = "done"  # done | key | interrupted | fault
    cameras: dict[str, dict[str, Any]] = field(default_factory=dict)
    max_sample_age_ms: float = 0.0

    def text(self) -> str:
        s = (f"dataset {self.root}: {self.added} episode(s) added ({sum(self.frames)} frames); "
             f"it holds {self.total_episodes} episode(s), {self.total_frames} frames")
        if self.rerecorded:
            s += f"; {self.rerecorded} re-recorded"
        if self.frames:
            s += (f"\njoint readings up to {self.max_sample_age_ms:.0f} ms from their frame's "
                  "instant")
        for name, c in self.cameras.items():
            s += (f"\ncamera {name}: {c['dropped']} dropped frame(s), frames up to "
                  f"{c['max_age_ms']:.0f} ms from their instant")
        return s


@dataclass
class _Take:
    """One episode's readings as they come (bounded: at most MAX_EPISODE_S at the fps)."""

    t: list[float] = field(default_factory=list)
    present: list[np.ndarray] = field(default_factory=list)
    goal: list[np.ndarray | None] = field(default_factory=list)


#: what runs one episode: (stop, on_sample(t, present_ticks, goal_ticks or None), seconds)
EpisodeRunner = Callable[[threading.Event, Callable[[float, np.ndarray, Any], None], float],
                         None]


class Session:
    """Episodes into ``writer``; ``run_episode`` drives the arm (teleop or by hand),
    ``hold(seconds, stop)`` the reset between episodes."""

    def __init__(self, writer: DatasetWriter, cfg: ArmConfig, um: UnitMap,
                 settings: SessionSettings, *, clock: Callable[[], float],
                 cameras: list[Camera] | None = None,
                 events: queue.Queue[str] | None = None,
                 say: Callable[[str], None] = lambda s: None) -> None:
        settings.check()
        self.writer = writer
        self.cfg = cfg
        self.um = um
        self.settings = settings
        self.clock = clock
        self.cameras = cameras or []
        self.events: queue.Queue[str] = events if events is not None else queue.Queue()
        self.say = say
        self.result = Result(str(writer.root), total_episodes=writer.total_episodes,
                             total_frames=writer.total_frames)
        for c in self.cameras:
            self.result.cameras[c.arg.name] = {"dropped": 0, "max_age_ms": 0.0, "frames": 0}

    # --------------------------------------------------------------------------- events
    def _poll(self) -> str | None:
        try:
            return self.events.get_nowait()
        except queue.Empty:
            return None

    def _camera_error(self) -> str | None:
        return next((c.error for c in self.cameras if c.error), None)

    def _camera_fault(self, msg: str) -> ArmError:
        if any(c.write_failed for c in self.cameras):
            return DatasetWriteError(f"{msg}; the finished episodes are kept",
                                     hint="free space (or choose another place) and record "
                                          "again")
        return _camera_stopped(msg)

    # ------------------------------------------------------------------------------ run
    def run(self, run_episode: EpisodeRunner,
            hold: Callable[[float, threading.Event], None]) -> Result:
        s = self.settings
        done = 0
        while done < s.episodes:
            self.say(f"episode {self.writer.total_episodes} ({done + 1} of {s.episodes}): "
                     f"recording up to {s.episode_s:g} s; {KEYS_HELP}")
            outcome, take = self._episode(run_episode)
            if outcome == RERECORD:
                self.result.rerecorded += 1
                self.say("episode thrown away; recording it again")
                continue
            if not take.t:  # stopped before its first reading: nothing to keep
                self.result.stopped = "key" if outcome == STOP else "done"
                break
            self._commit(take)
            done += 1
            err = self._camera_error()
            if err is not None:
                self.result.stopped = "fault"
                raise self._camera_fault(err)
            if outcome == STOP:
                self.result.stopped = "key"
                break
            if done < s.episodes and s.reset_s > 0:
                self.say(f"reset: {s.reset_s:g} s to put the scene back (the follower holds); "
                         "right arrow or n ends it")
                if self._reset(hold) == STOP:
                    self.result.stopped = "key"
                    break
        return self.result

    def _reset(self, hold: Callable[[float, threading.Event], None]) -> str | None:
        stop = threading.Event()
        seen: list[str] = []

        def watch() -> None:
            while not stop.is_set():
                try:
                    ev = self.events.get(timeout=0.05)
                except queue.Empty:
                    continue
                if ev in (NEXT, STOP):
                    seen.append(ev)
                    stop.set()

        t = threading.Thread(target=watch, daemon=True)
        t.start()
        try:
            hold(self.settings.reset_s, stop)
        finally:
            stop.set()
            t.join(1.0)
        return seen[0] if seen else None

    def _episode(self, run_episode: EpisodeRunner) -> tuple[str | None, _Take]:
        take = _Take()
        stop = threading.Event()
        outcome: list[str] = []
        for c in self.cameras:
            c.begin(None, self.writer.video_staging(c.arg.key))
        fps = self.settings.fps

        def on_sample(t: float, present: np.ndarray, goal: Any) -> None:
            if not take.t:
                for c in self.cameras:
                    c.set_t0(t)
            take.t.append(t)
            for c in self.cameras:  # its frames up to here may be encoded
                c.reached(t)
            take.present.append(np.asarray(present, dtype=np.float64))
            take.goal.append(None if goal is None else np.asarray(goal, dtype=np.float64))
            ev = self._poll()
            if ev is not None:
                outcome.append(ev)
                stop.set()
            if self._camera_error() is not None:
                stop.set()
            if len(take.t) > (MAX_EPISODE_S + 1) * fps * 4:  # bounded, whatever the rates
                stop.set()

        try:
            run_episode(stop, on_sample, self.settings.episode_s)
        except BaseException:
            for c in self.cameras:
                c.abandon()
            raise
        ev = outcome[0] if outcome else None
        if ev == RERECORD or not take.t:
            for c in self.cameras:
                c.abandon()
            return (RERECORD if ev == RERECORD else ev), take
        n = self._frames(take)
        for c in self.cameras:
            video = c.finish(n, timeout=10.0 + n / fps)
            rep = self.result.cameras[c.arg.name]
            rep["dropped"] += c.report.dropped
            rep["max_age_ms"] = max(rep["max_age_ms"], c.report.max_age_ms)
            rep["frames"] += video.count
        return ev, take

    def _frames(self, take: _Take) -> int:
        t = np.asarray(take.t) - take.t[0]
        return math.floor(t[-1] * self.settings.fps + 1e-9) + 1

    def _commit(self, take: _Take) -> None:
        fps = self.settings.fps
        t = np.asarray(take.t) - take.t[0]
        rows = nearest_rows(t, fps)
        n = len(rows)
        age = np.abs(t[rows] - np.arange(n) / fps)
        self.result.max_sample_age_ms = max(self.result.max_sample_age_ms,
                                            float(age.max()) * 1e3)
        present = np.vstack(take.present)[rows]
        check_ticks(self.cfg, present, "the follower's reading")
        if any(g is None for g in take.goal):
            action = np.vstack([present[1:], present[-1:]])
        else:
            action = np.vstack(take.goal)[rows]  # type: ignore[arg-type]
            check_ticks(self.cfg, action, "the follower's goal")
        videos: dict[str, Any] = {}
        stats: dict[str, Any] = {}
        for c in self.cameras:
            video = c.last_video
            if c.error is not None or video is None or video.count != n:
                raise self._camera_fault(c.error or f"camera {c.arg.name} fell short")
            videos[c.arg.key] = video.path
            stats[c.arg.key] = video.stats()
        ep = Episode(state=self.um.from_ticks(present), action=self.um.from_ticks(action),
                     task=self.settings.task, videos=videos, video_stats=stats)
        try:
            index = self.writer.commit(ep)
        except OSError as exc:
            raise write_failed(exc, self.writer.root, self.writer.committed) from None
        self.result.added += 1
        self.result.frames.append(n)
        self.result.total_episodes = self.writer.total_episodes
        self.result.total_frames = self.writer.total_frames
        self.say(f"episode {index} saved: {n} frames")


def _camera_stopped(msg: str) -> ArmError:
    return CameraError(msg + "; the finished episodes are kept",
                       hint="check its cable and that no other program uses it")


@contextlib.contextmanager
def cameras_running(cameras: list[Camera], first_frame_s: float = 5.0) -> Iterator[None]:
    """Start every camera, wait for its first frame (refused, naming it, if none comes), and
    close them all on the way out."""
    started: list[Camera] = []
    try:
        for c in cameras:
            c.start()
            started.append(c)
        for c in cameras:
            c.wait_first_frame(first_frame_s)
        yield
    finally:
        for c in started:
            c.close()


__all__ = ["KEYS_HELP", "NEXT", "RERECORD", "STOP", "KeyReader", "Result", "Session",
           "SessionSettings", "cameras_running"]
