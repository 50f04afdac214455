"""Cameras for datasets: V4L2 devices through PyAV (the ``av`` package, FFmpeg's ``v4l2`` input),
a simulated camera (a synthetic moving pattern), and each episode's frames encoded as LeRobot
stores them.

``--camera NAME=DEVICE[:WIDTHxHEIGHT@FPS]``: ``front=/dev/video0:640x480@30``; DEVICE ``sim`` is
a simulated camera (a synthetic moving pattern), ``mujoco`` a MuJoCo render of the recorded arm
posed by its readings (the physics extra). Every frame is stamped on arrival with the clock the
joint samples use (``armctl.clock``), kept in a short buffer, and frame k of an episode is the
camera's frame nearest to the episode's start + k / fps: its age (how far it is from that
instant) is measured and reported, and a frame older than ``max_age`` means the camera stopped
delivering, which ends the episode naming the camera. A camera frame used for two dataset frames
(the camera slower than the dataset, or one frame late) counts as a dropped frame.

Encoding: LeRobot's defaults (``src/lerobot/configs/video.py`` ``VideoEncoderConfig``):
``libsvtav1``, ``yuv420p``, ``g`` 2, ``crf`` 30, ``preset`` 12; the PyAV wheel's FFmpeg has
``libsvtav1``. Where a build lacks it, ``h264`` (libx264) with the same g and crf is used, and
``meta/info.json`` says which (``video.codec``). Frames are encoded while the episode runs, by a
child process fed through a pipe (``armctl.record.encoder``: FFmpeg's encoders hold the
interpreter lock, and the teleop loop must not wait for it), so memory stays bounded by the short
buffer whatever the episode's length.
"""

from __future__ import annotations

import contextlib
import os
import re
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from armctl.errors import ArmError, UsageError

CAMERA_RE = re.compile(r"^(?P<name>[A-Za-z0-9_]+)=(?P<device>[^:]+)"
                       r"(?::(?P<w>\d{1,5})x(?P<h>\d{1,5})@(?P<fps>\d{1,4}))?$")
SIM_DEVICE = "sim"
MUJOCO_DEVICE = "mujoco"
DEFAULT_MODE = (640, 480, 30)
SIM_DEFAULT_MODE = (160, 120, 30)
#: LeRobot's VideoEncoderConfig defaults (libsvtav1); the fallback encoder keeps g and crf
ENCODER = {"g": 2, "crf": 30, "preset": 12, "fast_decode": 0, "video_backend": "pyav",
           "extra_options": {}}


class CameraError(ArmError):
    """A camera that cannot be opened, does not offer a mode, or stopped delivering."""

    exit_code = 6


@dataclass(frozen=True)
class CameraArg:
    name: str
    device: str
    width: int
    height: int
    fps: int

    @property
    def key(self) -> str:
        return f"observation.images.{self.name}"


def parse_camera(text: str) -> CameraArg:
    """``NAME=DEVICE[:WIDTHxHEIGHT@FPS]``, refused in one line (exit 2) when malformed."""
    m = CAMERA_RE.match(text.strip())
    if not m:
        raise UsageError(f"--camera {text!r} is not NAME=DEVICE[:WIDTHxHEIGHT@FPS]",
                         hint="e.g. --camera front=/dev/video0:640x480@30, or front=sim")
    dev = m["device"]
    default = SIM_DEFAULT_MODE if dev in (SIM_DEVICE, MUJOCO_DEVICE) else DEFAULT_MODE
    w, h, fps = ((int(m["w"]), int(m["h"]), int(m["fps"])) if m["w"] else default)
    if not (16 <= w <= 7680 and 16 <= h <= 4320 and w % 2 == 0 and h % 2 == 0):
        raise UsageError(f"--camera {m['name']}: {w}x{h} is not a usable frame size",
                         hint="even sizes from 16x16 to 7680x4320 (yuv420p halves the chroma)")
    if not 1 <= fps <= 240:
        raise UsageError(f"--camera {m['name']}: {fps} fps is not a camera rate (1..240)")
    return CameraArg(m["name"], dev, w, h, fps)


def pick_encoder() -> tuple[str, str]:
    """(the FFmpeg encoder, the stream's codec name as LeRobot's get_video_info reads it)."""
    import av

    available = av.codecs_available
    if "libsvtav1" in available:
        return "libsvtav1", "av1"
    if "libx264" in available:
        return "libx264", "h264"
    if "libaom-av1" in available:
        return "libaom-av1", "av1"
    raise CameraError("this PyAV build has no AV1 or H.264 encoder",
                      hint="pip install --upgrade av (its wheels include libsvtav1)")


# ------------------------------------------------------------------------------- sources
class Source:
    """A camera delivering RGB frames (H, W, 3) uint8, each stamped ``clock()`` on arrival."""

    def __init__(self, arg: CameraArg, clock: Callable[[], float]) -> None:
        self.arg = arg
        self.clock = clock

    def open(self) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def frames(self) -> Any:  # an iterator of (t, frame); ends when the camera stops
        raise NotImplementedError  # pragma: no cover

    def close(self) -> None:
        pass


class SimCamera(Source):
    """A synthetic moving pattern (a bright square sweeping a gradient, a frame counter in its
    brightness) at the camera's rate; ``stop_after`` s: it stops delivering then (tests)."""

    def __init__(self, arg: CameraArg, clock: Callable[[], float],
                 stop_after: float | None = None) -> None:
        super().__init__(arg, clock)
        self.stop_after = stop_after
        self._closed = threading.Event()
        h, w = arg.height, arg.width
        yy, xx = np.mgrid[0:h, 0:w]
        self._base = np.stack([(xx * 255 // max(w - 1, 1)), (yy * 255 // max(h - 1, 1)),
                               np.full_like(xx, 96)], axis=-1).astype(np.uint8)

    def open(self) -> None:
        self._t0 = self.clock()

    def frame(self, k: int) -> np.ndarray:
        f = self._base.copy()
        h, w = self.arg.height, self.arg.width
        s = max(4, min(h, w) // 4)
        x = (k * 3) % max(w - s, 1)
        y = (k * 2) % max(h - s, 1)
        f[y:y + s, x:x + s] = (255, 255 - (k * 5) % 256, (k * 7) % 256)
        return f

    def frames(self) -> Any:
        period = 1.0 / self.arg.fps
        k = 0
        while not self._closed.is_set():
            due = self._t0 + k * period
            if self.stop_after is not None and due - self._t0 >= self.stop_after:
                self._closed.wait()  # a camera that stopped: silent, not gone
                return
            wait = due - self.clock()
            if wait > 0:
                time.sleep(wait)
            yield self.clock(), self.frame(k)
            k += 1

    def close(self) -> None:
        self._closed.set()


class V4L2Camera(Source):
    """A V4L2 device through PyAV (``av.open(device, format="v4l2")``), in the mode asked for;
    a mode the device does not offer is refused when it opens."""

    def open(self) -> None:
        import av

        a = self.arg
        if not os.path.exists(a.device):
            raise CameraError(f"camera {a.name}: no device {a.device}",
                              hint="armctl cameras lists the devices and their modes")
        try:
            self._c = av.open(a.device, format="v4l2", options={
                "video_size": f"{a.width}x{a.height}", "framerate": str(a.fps)})
        except (av.error.FFmpegError, OSError) as exc:
            raise CameraError(f"camera {a.name} ({a.device}) does not open in "
                              f"{a.width}x{a.height}@{a.fps}: {exc}",
                              hint="armctl cameras lists the modes it offers") from None
        s = self._c.streams.video[0]
        if (s.codec_context.width, s.codec_context.height) != (a.width, a.height):
            self._c.close()
            raise CameraError(f"camera {a.name} ({a.device}) gave "
                              f"{s.codec_context.width}x{s.codec_context.height}, not the "
                              f"{a.width}x{a.height} asked for",
                              hint="armctl cameras lists the modes it offers")

    def frames(self) -> Any:
        import av

        try:
            for frame in self._c.decode(video=0):
                yield self.clock(), frame.to_ndarray(format="rgb24")
        except (av.error.FFmpegError, OSError):
            return  # unplugged: the recorder sees no more frames

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._c.close()


class MujocoCamera(Source):
    """A MuJoCo render of the arm from a fixed viewpoint, posed by the follower's latest
    reading (``pose()``: radians in the config's joint order, None before the first): the arm's
    MJCF as the physical simulation builds it (``armctl.physics.mjcf``), rendered offscreen (EGL
    where there is no display) on this camera's thread, at its rate. Needs the physics extra."""

    def __init__(self, arg: CameraArg, clock: Callable[[], float], cfg: Any,
                 pose: Callable[[], np.ndarray | None]) -> None:
        super().__init__(arg, clock)
        self.cfg = cfg
        self.pose = pose
        self._closed = threading.Event()

    def open(self) -> None:
        if not os.environ.get("DISPLAY"):
            os.environ.setdefault("MUJOCO_GL", "egl")
        from armctl.physics import require_mujoco
        from armctl.physics.mjcf import build_mjcf

        mj = require_mujoco()
        self.mj = mj
        # the physics' scene, seen: a floor and a light (the render only; nothing collides)
        xml = build_mjcf(self.cfg).replace("<worldbody>", (
            '<worldbody><light pos="0.3 -0.3 1.2" dir="-0.2 0.2 -1" directional="true" '
            'castshadow="false"/>'
            '<geom name="render_floor" type="plane" size="1 1 0.01" rgba="0.75 0.75 0.7 1" '
            'contype="0" conaffinity="0"/>'), 1)
        self.model = mj.MjModel.from_xml_string(xml)
        self.model.vis.headlight.ambient[:] = (0.35, 0.35, 0.35)
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, self.arg.width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight,
                                               self.arg.height)
        self.data = mj.MjData(self.model)
        self.qadr = [int(self.model.jnt_qposadr[mj.mj_name2id(
            self.model, mj.mjtObj.mjOBJ_JOINT, j.name)]) for j in self.cfg.joints]

    def frames(self) -> Any:
        mj = self.mj
        try:
            renderer = mj.Renderer(self.model, self.arg.height, self.arg.width)
        except Exception as exc:  # no OpenGL: said by the first-frame wait
            raise CameraError(f"camera {self.arg.name}: MuJoCo cannot render here: "
                              f"{str(exc).splitlines()[0][:160]}",
                              hint="set MUJOCO_GL=egl or osmesa, or use --camera NAME=sim"
                              ) from None
        view = mj.MjvCamera()
        view.lookat[:] = (0.15, 0.0, 0.12)
        view.distance, view.azimuth, view.elevation = 0.6, 135.0, -25.0
        period = 1.0 / self.arg.fps
        t0 = self.clock()
        k = 0
        try:
            while not self._closed.is_set():
                wait = t0 + k * period - self.clock()
                if wait > 0:
                    time.sleep(wait)
                q = self.pose()
                if q is not None:
                    for adr, v in zip(self.qadr, q, strict=True):
                        self.data.qpos[adr] = v
                mj.mj_forward(self.model, self.data)
                renderer.update_scene(self.data, camera=view)
                yield self.clock(), renderer.render().copy()
                k += 1
        finally:
            renderer.close()

    def close(self) -> None:
        self._closed.set()


def make_source(arg: CameraArg, clock: Callable[[], float], cfg: Any = None,
                pose: Callable[[], np.ndarray | None] | None = None) -> Source:
    """The camera ``arg`` names: ``sim`` (a pattern), ``mujoco`` (a render of ``cfg``'s arm
    posed by ``pose``), else a V4L2 device."""
    if arg.device == SIM_DEVICE:
        return SimCamera(arg, clock)
    if arg.device == MUJOCO_DEVICE:
        if cfg is None or pose is None:
            raise UsageError(f"--camera {arg.name}=mujoco renders the recorded arm; it needs "
                             "an arm")
        return MujocoCamera(arg, clock, cfg, pose)
    return V4L2Camera(arg, clock)


# ------------------------------------------------------------------------------ recording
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
        import subprocess
        import sys

        self.path = path
        self.fps = fps
        self.shape = (arg.height, arg.width, 3)
        env = {**os.environ, "SVT_LOG": os.environ.get("SVT_LOG", "1")}
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "armctl.record.encoder", str(path), str(arg.width),
             str(arg.height), str(fps), encoder],
            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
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
        with contextlib.suppress(Exception):
            assert self._proc.stderr is not None
            err = self._proc.stderr.read()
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
        if self._proc.stderr is not None:
            self._proc.stderr.close()

    def kill(self) -> None:
        """Drop the episode's video (re-record, Ctrl-C): the encoder is stopped at once."""
        with contextlib.suppress(Exception):
            self._proc.kill()
            self._proc.wait(5)
        for f in (self._proc.stdin, self._proc.stderr):
            with contextlib.suppress(Exception):
                if f is not None:
                    f.close()

    def stats(self) -> dict[str, np.ndarray]:
        """LeRobot's image stats of the episode (``compute_stats.sample_images``: about
        ``estimate_num_samples`` frames spread over it, downsampled, per channel in [0, 1])."""
        from armctl.record.dataset import image_stats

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
    max_age: float = 0.5
    buffer: deque[_Buffered] = field(default_factory=lambda: deque(maxlen=64))
    error: str | None = None

    def __post_init__(self) -> None:
        self._lock = threading.Condition()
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

    def start(self) -> None:
        self.source.open()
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
                self.last_arrival = t
                self._lock.notify_all()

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
        if t0 is not None:
            self.set_t0(t0)
        self.report = CameraReport(self.arg.name)
        self._episode = threading.Thread(target=self._run_episode, daemon=True,
                                         name=f"camera-{self.arg.name}-episode")
        self._episode.start()

    def set_t0(self, t0: float) -> None:
        self._t0 = t0
        self._t0_set.set()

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
                if wait > 0:
                    if self._stop.wait(min(wait, 0.05)):
                        return
                    continue
                with self._lock:
                    frames = list(self.buffer)
                best = min(frames, key=lambda b: abs(b.t - due)) if frames else None
                age = abs(best.t - due) if best is not None else float("inf")
                if best is None or age > self.max_age:
                    silent = clock() - self.last_arrival if self.last_arrival >= 0 else age
                    if silent <= self.max_age:  # frames come, this thread is behind them
                        self.error = (f"camera {self.arg.name}: its frames could not be "
                                      f"encoded as fast as they came ({clock() - due:.2f} s "
                                      "behind); try a smaller --camera mode")
                    else:
                        self.error = (f"camera {self.arg.name} ({self.arg.device}) stopped "
                                      f"delivering: no frame for {silent:.2f} s")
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
        self.source.close()
        if self._reader is not None:
            self._reader.join(2.0)


def _reason(exc: Exception) -> str:
    """An FFmpeg/OS error in a few words (its strerror, not the temporary file's path)."""
    return str(getattr(exc, "strerror", None) or exc).splitlines()[0][:200]


def check_cameras(args: list[CameraArg]) -> None:
    names = [a.name for a in args]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise UsageError(f"--camera {dup} is given twice", hint="name each camera once")


# -------------------------------------------------------------------------------- listing
def list_devices() -> list[dict[str, Any]]:
    """The V4L2 capture devices with their modes (``VIDIOC_ENUM_FMT`` /
    ``VIDIOC_ENUM_FRAMESIZES`` / ``VIDIOC_ENUM_FRAMEINTERVALS``, read with ioctl; no frame is
    captured)."""
    from armctl.record.v4l2 import enumerate_devices

    return enumerate_devices()


def open_check(arg: CameraArg) -> None:
    """A mode the device does not offer is refused before anything runs (``armctl cameras``
    enumerates them): only where the device can be enumerated."""
    if arg.device in (SIM_DEVICE, MUJOCO_DEVICE):
        return
    devices = {d["device"]: d for d in list_devices()}
    real = os.path.realpath(arg.device)
    d = devices.get(arg.device) or devices.get(real)
    if d is None:
        raise CameraError(f"camera {arg.name}: {arg.device} is not a V4L2 capture device",
                          hint="armctl cameras lists the devices")
    modes = {(m["width"], m["height"], f) for m in d["modes"] for f in m["fps"]}
    if modes and (arg.width, arg.height, arg.fps) not in modes:
        said = ", ".join(sorted({f"{w}x{h}@{f:g}" for w, h, f in modes}))[:300]
        raise CameraError(f"camera {arg.name} ({arg.device}) does not offer "
                          f"{arg.width}x{arg.height}@{arg.fps}; it offers {said}",
                          hint="pick one of its modes")


__all__ = [
    "Camera",
    "CameraArg",
    "CameraError",
    "CameraReport",
    "EpisodeVideo",
    "SimCamera",
    "check_cameras",
    "list_devices",
    "make_source",
    "open_check",
    "parse_camera",
    "pick_encoder",
]


