"""Cameras for datasets: V4L2 devices through PyAV (the ``av`` package, FFmpeg's ``v4l2`` input),
a simulated camera (a synthetic moving pattern), and each episode's frames encoded as LeRobot
stores them.

``--camera NAME=DEVICE[:WIDTHxHEIGHT@FPS]``: ``front=/dev/video0:640x480@30``; DEVICE ``sim`` is
a simulated camera (a synthetic moving pattern), ``mujoco`` a MuJoCo render of the recorded arm
posed by its readings (the physics extra). Every frame is stamped on arrival with the clock the
joint samples use (``armctl.clock``), kept in a short buffer, and frame k of an episode is the
camera's frame nearest to the episode's start + k / fps: its age (how far it is from that
instant) is measured and reported, and a camera silent past its deadline (a multiple of its
measured frame interval, with a floor; the time this process was held up aside:
``armctl.record.camera_episode``) stopped delivering, which ends the episode naming the
camera. A camera frame used for two dataset frames (the camera slower than the dataset, or one
frame late) counts as a dropped frame.

Encoding: LeRobot's defaults (``src/lerobot/configs/video.py`` ``VideoEncoderConfig``):
``libsvtav1``, ``yuv420p``, ``g`` 2, ``crf`` 30, ``preset`` 12; the PyAV wheel's FFmpeg has
``libsvtav1``. Where a build lacks it, ``h264`` (libx264) with the same g and crf is used, and
``meta/info.json`` says which (``video.codec``). Frames are encoded while the episode runs, by a
child process fed through a pipe (``armctl.record.encoder``: FFmpeg's encoders hold the
interpreter lock, and the teleop loop must not wait for it), so memory stays bounded by the short
buffer whatever the episode's length.
"""

# lazy imports: av (PyAV) is the optional [lerobot] extra (+49 ms CPU): cameras are
# parsed, listed (V4L2) and simulated without it
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

import contextlib
import os
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from armctl.errors import ArmError, UsageError
from armctl.physics import require_mujoco
from armctl.physics.mjcf import build_mjcf
from armctl.record.v4l2 import enumerate_devices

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
        raise UsageError(f"camera {text!r} is not NAME=DEVICE[:WIDTHxHEIGHT@FPS]",
                         hint="e.g. camera=front=/dev/video0:640x480@30, or front=sim",
                         param="camera")
    dev = m["device"]
    default = SIM_DEFAULT_MODE if dev in (SIM_DEVICE, MUJOCO_DEVICE) else DEFAULT_MODE
    w, h, fps = ((int(m["w"]), int(m["h"]), int(m["fps"])) if m["w"] else default)
    if not (16 <= w <= 7680 and 16 <= h <= 4320 and w % 2 == 0 and h % 2 == 0):
        raise UsageError(f"camera {m['name']}: {w}x{h} is not a usable frame size",
                         hint="even sizes from 16x16 to 7680x4320 (yuv420p halves the chroma)",
                         param="camera")
    if not 1 <= fps <= 240:
        raise UsageError(f"camera {m['name']}: {fps} fps is not a frame rate (1..240)",
                         param="camera")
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
                              hint="set MUJOCO_GL=egl or osmesa, or use a NAME=sim camera"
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
            raise UsageError(f"camera {arg.name}=mujoco renders the recorded arm; it needs "
                             "an arm", param="camera")
        return MujocoCamera(arg, clock, cfg, pose)
    return V4L2Camera(arg, clock)


def check_cameras(args: list[CameraArg]) -> None:
    names = [a.name for a in args]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise UsageError(f"camera {dup} is given twice", hint="give each one a name of its own",
                         param="camera")


# -------------------------------------------------------------------------------- listing
def list_devices() -> list[dict[str, Any]]:
    """The V4L2 capture devices with their modes (``VIDIOC_ENUM_FMT`` /
    ``VIDIOC_ENUM_FRAMESIZES`` / ``VIDIOC_ENUM_FRAMEINTERVALS``, read with ioctl; no frame is
    captured)."""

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
    "CameraArg",
    "CameraError",
    "SimCamera",
    "check_cameras",
    "list_devices",
    "make_source",
    "open_check",
    "parse_camera",
    "pick_encoder",
]


