"""A camera's episodes: frames picked from its buffer on the episode's grid (the joint readings'
clock), encoded as they come due (by ``EpisodeVideo``'s child process), the drops and ages
counted, and a camera that stops delivering said by name. The sources, the ``--camera`` syntax
and the encoder's settings: ``armctl.record.camera``.

When a camera has stopped follows what is measured, not a fixed time: its deadline is
``DEADLINE_INTERVALS`` times its measured frame interval (the median of its last frames' spacing:
a 1 fps camera is not late after 0.5 s), never less than ``DEADLINE_FLOOR_S``. And the time this
process was held up does not count as the camera's silence: a thread that only sleeps, in short
steps, measures how late it wakes (``HoldMeter``: a machine too busy to run the process, or the
process stopped and continued), and a silence, or a gap in the frames, that such a hold explains
is not the camera's fault: the frames missed count as dropped, their distance from their
instants is reported. A camera that really stops stays silent while the process runs, and ends
the episode past its deadline.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import subprocess
import sys
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from armctl.errors import ArmError
from armctl.record.camera import CameraArg, CameraError, Source
from armctl.record.stats import image_stats

#: a camera silent for this many of its measured frame intervals (or its nearest frame this far
#: from a frame's instant), the time this process was held up aside, has stopped
DEADLINE_INTERVALS = 4.0
#: ... and never sooner than this (a 30 fps camera: 15 frame intervals)
DEADLINE_FLOOR_S = 0.5
#: the frame interval is the median spacing of the camera's last this many frames
INTERVAL_FRAMES = 64
#: how long a measured hold-up of this process is remembered (longer than the gaps and
#: silences it is asked about: a camera's buffer, a deadline)
HELD_MEMORY_S = 120.0
#: the hold meter's step, and how late a wake counts as a hold (a scheduler's usual latency
#: is well below it)
HOLD_STEP_S = 0.02
HOLD_MIN_S = 0.005


class HoldMeter:
    """Measures when this process was held up: a daemon thread sleeps ``HOLD_STEP_S`` at a time
    and records each wake later than ``HOLD_MIN_S`` past its step as a hold (from when it should
    have woken to when it did). Nothing of this process ran in such a hold that needed a
    processor, so no camera frame could be stamped in it either."""

    def __init__(self, clock: Callable[[], float]) -> None:
        self.clock = clock
        self._lock = threading.Lock()
        self._held: deque[tuple[float, float]] = deque()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="camera-hold-meter",
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)

    def _run(self) -> None:
        while True:
            start = self.clock()
            if self._stop.wait(HOLD_STEP_S):
                return
            end = self.clock()
            if end - start > HOLD_STEP_S + HOLD_MIN_S:
                self.held(start + HOLD_STEP_S, end)

    def held(self, start: float, end: float) -> None:
        """This process was held up from ``start`` to ``end``."""
        if end <= start:
            return
        with self._lock:
            self._held.append((start, end))
            while self._held and self._held[0][1] < end - HELD_MEMORY_S:
                self._held.popleft()

    def between(self, start: float, end: float) -> float:
        """How much of ``start``..``end`` this process was held up (seconds)."""
        with self._lock:
            return sum(max(0.0, min(b, end) - max(a, start)) for a, b in self._held
                       if b > start and a < end)


@dataclass
class CameraReport:
    name: str
    frames: int = 0  # dataset frames written
    dropped: int = 0  # camera frames used twice (or more) in a row
    max_age_ms: float = 0.0  # the oldest frame matched to a dataset frame


class EpisodeVideo:
    """One episode's video of one camera, encoded frame by frame into ``path`` by a child
    process (``armctl.record.encoder``: FFmpeg's encoders hold the interpreter lock, which the
    teleop loop must not wait for). Frames go to it through a pipe; ``close`` waits for it and
    raises ``OSError`` with its reason when it could not write the file."""

    def __init__(self, path: Path, arg: CameraArg, fps: int, encoder: str) -> None:
        self.path = path
        self.fps = fps
        self.shape = (arg.height, arg.width, 3)
        env = {**os.environ, "SVT_LOG": os.environ.get("SVT_LOG", "1")}
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        # its messages go to a file, not a pipe: a chatty FFmpeg must never block on a full
        # pipe while this process blocks writing it frames
        self._log = path.with_name(path.name + ".log")
        with open(self._log, "wb") as log:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "armctl.record.encoder", str(path), str(arg.width),
                 str(arg.height), str(fps), encoder],
                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=log, env=env)
        self.count = 0
        # the frames that go into the stats, LeRobot's way: compute_stats.sample_indices needs
        # the length, unknown while recording, so a strided sample is kept and thinned later
        self.samples: list[tuple[int, np.ndarray]] = []
        self._stride = 1

    def add(self, frame: np.ndarray) -> None:
        if frame.shape != self.shape:
            raise ValueError(f"a {frame.shape} frame for a {self.shape} video")
        stdin = self._proc.stdin
        assert stdin is not None
        try:
            stdin.write(np.ascontiguousarray(frame, dtype=np.uint8).tobytes())
        except (BrokenPipeError, OSError):
            raise OSError(self._failure()) from None
        if self.count % self._stride == 0:
            self.samples.append((self.count, _downsample(frame)))
            if len(self.samples) >= 2000:  # bounded: keep every other one
                self.samples = self.samples[::2]
                self._stride *= 2
        self.count += 1

    def _failure(self) -> str:
        with contextlib.suppress(Exception):
            self._proc.wait(10)
        err = b""
        with contextlib.suppress(OSError), open(self._log, "rb") as fh:
            fh.seek(max(0, os.path.getsize(self._log) - 4096))
            err = fh.read()
        lines = [ln for ln in err.decode(errors="replace").splitlines() if ln.strip()]
        return lines[-1] if lines else f"the encoder stopped (exit {self._proc.returncode})"

    def close(self) -> None:
        """Flush and wait for the encoder; ``OSError`` with its reason if the file is not
        whole."""
        stdin = self._proc.stdin
        with contextlib.suppress(BrokenPipeError, OSError):
            if stdin is not None:
                stdin.close()
        try:
            code = self._proc.wait(60 + self.count / max(self.fps, 1))
        except Exception:
            self._proc.kill()
            self._proc.wait(5)
            raise OSError("the video encoder did not finish") from None
        if code != 0:
            raise OSError(self._failure())
        with contextlib.suppress(OSError):
            self._log.unlink()

    def kill(self) -> None:
        """Drop the episode's video (re-record, Ctrl-C): the encoder is stopped at once."""
        with contextlib.suppress(Exception):
            self._proc.kill()
            self._proc.wait(5)
        with contextlib.suppress(Exception):
            if self._proc.stdin is not None:
                self._proc.stdin.close()
        with contextlib.suppress(OSError):
            self._log.unlink()

    def stats(self) -> dict[str, np.ndarray]:
        """LeRobot's image stats of the episode (``compute_stats.sample_images``: about
        ``estimate_num_samples`` frames spread over it, downsampled, per channel in [0, 1])."""

        want = _sample_indices(self.count)
        have = np.array([k for k, _ in self.samples])
        picks = sorted({int(np.argmin(np.abs(have - k))) for k in want})
        return image_stats(np.stack([self.samples[i][1] for i in picks]))


def _sample_indices(n: int) -> list[int]:
    """``compute_stats.sample_indices`` / ``estimate_num_samples`` (100..10000, n ** 0.75)."""
    lo = min(100, n)
    num = max(lo, min(int(n ** 0.75), 10_000))
    out: list[int] = np.round(np.linspace(0, n - 1, num)).astype(int).tolist()
    return out


def _downsample(frame: np.ndarray) -> np.ndarray:
    """``compute_stats.auto_downsample_height_width``: to about 150 px past 300 px."""
    h, w = frame.shape[:2]
    if max(w, h) < 300:
        return frame.copy()
    f = int(w / 150) if w > h else int(h / 150)
    return frame[::f, ::f].copy()


@dataclass
class _Buffered:
    t: float
    frame: np.ndarray
    seq: int


@dataclass
class Camera:
    """A source read on its own thread into a short buffer, and each episode's frames picked
    from it on the episode's grid and encoded (on a second thread) as they come due."""

    arg: CameraArg
    source: Source
    fps: int  # the dataset's
    encoder: str
    deadline_floor: float = DEADLINE_FLOOR_S
    buffer: deque[_Buffered] = field(default_factory=lambda: deque(maxlen=64))
    error: str | None = None

    def __post_init__(self) -> None:
        self._lock = threading.Condition()
        self._spacing: deque[float] = deque(maxlen=INTERVAL_FRAMES)  # between frames, measured
        self.holds = HoldMeter(self.source.clock)
        self._seq = 0
        self._stop = threading.Event()
        self._reader: threading.Thread | None = None
        self._episode: threading.Thread | None = None
        self._video: EpisodeVideo | None = None
        self._target = -1  # frames the episode must have (-1: still running)
        self.report = CameraReport(self.arg.name)
        self.last_arrival = -1.0
        self.last_video: EpisodeVideo | None = None
        self.write_failed = False  # the error is the disk's, not the camera's
        self._t0_set = threading.Event()
        self._t0 = 0.0
        self._reached: float | None = None  # the episode's latest reading (None: not told)

    def start(self) -> None:
        self.source.open()
        self.holds.start()
        self._reader = threading.Thread(target=self._read, name=f"camera-{self.arg.name}",
                                        daemon=True)
        self._reader.start()

    def _read(self) -> None:
        try:
            self._read_frames()
        except ArmError as exc:
            self.error = exc.message
            with self._lock:
                self._lock.notify_all()

    def _read_frames(self) -> None:
        for t, frame in self.source.frames():
            if self._stop.is_set():
                break
            if frame.shape != (self.arg.height, self.arg.width, 3):
                self.error = (f"camera {self.arg.name} delivered {frame.shape[1]}x"
                              f"{frame.shape[0]} frames, not {self.arg.width}x{self.arg.height}")
                break
            with self._lock:
                self._seq += 1
                self.buffer.append(_Buffered(t, frame, self._seq))
                if self.last_arrival >= 0:
                    self._spacing.append(t - self.last_arrival)
                self.last_arrival = t
                self._lock.notify_all()

    # ------------------------------------------------------------------------ deadline
    def frame_interval(self) -> float:
        """The camera's measured frame interval: the median spacing of its last frames (its
        nominal one until it has delivered a few)."""
        with self._lock:
            spacing = list(self._spacing)
        return statistics.median(spacing) if len(spacing) >= 3 else 1.0 / self.arg.fps

    def deadline(self) -> float:
        """How long the camera may be silent, or its nearest frame be from a frame's instant,
        before it counts as stopped: ``DEADLINE_INTERVALS`` measured frame intervals, never
        less than ``deadline_floor``."""
        return max(self.deadline_floor, DEADLINE_INTERVALS * self.frame_interval())

    def held(self, start: float, end: float) -> None:
        """This process was held up from ``start`` to ``end`` (``HoldMeter``)."""
        self.holds.held(start, end)

    def held_between(self, start: float, end: float) -> float:
        """How much of ``start``..``end`` this process was held up (seconds)."""
        return self.holds.between(start, end)

    def wait_first_frame(self, timeout: float) -> None:
        """Before an episode starts: the camera delivers (else refused, naming it)."""
        with self._lock:
            self._lock.wait_for(lambda: bool(self.buffer) or self.error is not None, timeout)
        if self.error or not self.buffer:
            raise CameraError(self.error or f"camera {self.arg.name} ({self.arg.device}) "
                              f"delivered no frame in {timeout:g} s",
                              hint="is it in use by another program? armctl cameras")

    # ------------------------------------------------------------------------ episodes
    def begin(self, t0: float | None, path: Path) -> None:
        """Start an episode's video; frame k is due at ``t0`` + k / fps (``t0`` None: set by
        ``set_t0`` at the episode's first joint reading)."""
        self._video = EpisodeVideo(path, self.arg, self.fps, self.encoder)
        self.last_video = None
        self._target = -1
        self._t0_set = threading.Event()
        self._t0 = 0.0
        self._reached = None
        if t0 is not None:
            self.set_t0(t0)
        self.report = CameraReport(self.arg.name)
        self._episode = threading.Thread(target=self._run_episode, daemon=True,
                                         name=f"camera-{self.arg.name}-episode")
        self._episode.start()

    def set_t0(self, t0: float) -> None:
        self._t0 = t0
        self._t0_set.set()

    def reached(self, t: float) -> None:
        """The episode has a joint reading at ``t``: its frames up to ``t`` may be encoded. Once
        told, a frame past the latest reading waits for one (or for ``finish``): the episode's
        length is its readings', and a video ahead of them (the session's end seen late, on a
        busy machine) would have frames the episode does not."""
        self._reached = t

    def _run_episode(self) -> None:
        video = self._video
        assert video is not None
        clock = self.source.clock
        while not self._t0_set.wait(0.05):
            with self._lock:
                if self._target >= 0 or self._stop.is_set():
                    return
        last_seq = -1
        k = 0
        lag = 1.5 / self.arg.fps  # a frame due at t may arrive this much after t
        try:
            while True:
                with self._lock:
                    if 0 <= self._target <= k:
                        return
                due = self._t0 + k / self.fps
                wait = due + lag - clock()
                reached = self._reached
                if wait <= 0 and self._target < 0 and reached is not None \
                        and (reached - self._t0) * self.fps + 1e-9 < k:
                    wait = 0.005  # due, but the episode's readings are not there yet
                if wait > 0:
                    if self._stop.wait(min(wait, 0.05)):
                        return
                    continue
                with self._lock:
                    frames = list(self.buffer)
                best = min(frames, key=lambda b: abs(b.t - due)) if frames else None
                age = abs(best.t - due) if best is not None else float("inf")
                deadline = self.deadline()
                if best is None or age - self.held_between(min(best.t, due),
                                                           max(best.t, due)) > deadline:
                    self.error = self._late(frames, due, deadline)
                    return
                if best.seq == last_seq:
                    self.report.dropped += 1
                last_seq = best.seq
                self.report.max_age_ms = max(self.report.max_age_ms, age * 1e3)
                video.add(best.frame)
                self.report.frames = video.count
                k += 1
        except Exception as exc:  # an encoder failure (a full disk) ends the episode, said
            self.write_failed = True
            self.error = f"camera {self.arg.name}: its video cannot be written: {_reason(exc)}"

    def _late(self, frames: list[_Buffered], due: float, deadline: float) -> str:
        """Why no frame near enough to ``due`` is there (none is within ``deadline`` of it,
        this process's holds aside): the camera is silent, it was silent around ``due``, or the
        frames of ``due`` left the buffer before this thread took them."""
        now = self.source.clock()
        who = f"camera {self.arg.name} ({self.arg.device})"
        if self.last_arrival < 0:
            return f"{who} stopped delivering: no frame since the episode began"
        silent = now - self.last_arrival - self.held_between(self.last_arrival, now)
        if silent > deadline:
            return f"{who} stopped delivering: no frame for {silent:.2f} s"
        if len(frames) == self.buffer.maxlen and due < frames[0].t:
            return (f"camera {self.arg.name}: its frames could not be encoded as fast as they "
                    f"came ({now - due:.2f} s behind); try a smaller --camera mode")
        before = max((b.t for b in frames if b.t <= due), default=None)
        after = min((b.t for b in frames if b.t > due), default=None)
        if before is None or after is None:  # pragma: no cover - the cases above
            return f"{who} stopped delivering"
        gap = after - before - self.held_between(before, after)
        return f"{who} stopped delivering for {gap:.2f} s (its frames resumed since)"

    def finish(self, frames: int, timeout: float) -> EpisodeVideo:
        """End the episode at ``frames`` frames: waits for the camera's frames up to the last
        one (bounded by ``timeout``), closes the video and returns it."""
        with self._lock:
            self._target = frames
            self._lock.notify_all()
        assert self._episode is not None and self._video is not None
        self._episode.join(timeout)
        video = self._video
        if self._episode.is_alive():
            self.error = self.error or f"camera {self.arg.name}: encoding fell behind"
            self._stop.set()
            self._episode.join(5.0)
        try:
            video.close()
        except Exception as exc:  # the last packets cannot be written (a full disk)
            self.write_failed = True
            self.error = self.error or (f"camera {self.arg.name}: its video cannot be "
                                        f"written: {_reason(exc)}")
        self.last_video = video
        self._video = None
        if self.error is None and video.count != frames:
            self.error = f"camera {self.arg.name} has {video.count} frames, not {frames}"
        return video

    def abandon(self) -> None:
        """Drop the episode in progress (re-record, Ctrl-C)."""
        with self._lock:
            self._target = 0
        if self._episode is not None:
            self._episode.join(5.0)
        if self._video is not None:
            self._video.kill()
            with contextlib.suppress(OSError):
                self._video.path.unlink()
        self._video = None

    def close(self) -> None:
        self._stop.set()
        self.holds.stop()
        self.source.close()
        if self._reader is not None:
            self._reader.join(2.0)


def _reason(exc: Exception) -> str:
    """An FFmpeg/OS error in a few words (its strerror, not the temporary file's path)."""
    return str(getattr(exc, "strerror", None) or exc).splitlines()[0][:200]


__all__ = ["Camera", "CameraReport", "EpisodeVideo"]
