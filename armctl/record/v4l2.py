"""The V4L2 capture devices and their modes (``armctl cameras``), read with the kernel's own
enumeration ioctls; nothing is captured and no control is changed.

The structures are the kernel's ``include/uapi/linux/videodev2.h``: ``v4l2_capability`` (104
bytes, ``VIDIOC_QUERYCAP`` = _IOR('V', 0)), ``v4l2_fmtdesc`` (64, ``VIDIOC_ENUM_FMT`` =
_IOWR('V', 2)), ``v4l2_frmsizeenum`` (44, ``VIDIOC_ENUM_FRAMESIZES`` = _IOWR('V', 74)),
``v4l2_frmivalenum`` (52, ``VIDIOC_ENUM_FRAMEINTERVALS`` = _IOWR('V', 75)). Only discrete
sizes and intervals are listed (what UVC webcams report); a stepwise device is listed with its
formats and "any size" noted.
"""

# lazy imports: fcntl is POSIX-only, needed only where a V4L2 device is opened

from __future__ import annotations

import contextlib
import errno
import glob
import os
import stat
import struct
from typing import Any

V4L2_BUF_TYPE_VIDEO_CAPTURE = 1
V4L2_CAP_VIDEO_CAPTURE = 0x00000001
V4L2_CAP_DEVICE_CAPS = 0x80000000
V4L2_FRMSIZE_TYPE_DISCRETE = 1
V4L2_FRMIVAL_TYPE_DISCRETE = 1

CAP = struct.Struct("16s32s32sIII12x")  # 104
FMTDESC = struct.Struct("III32sII12x")  # 64
FRMSIZE = struct.Struct("IIIII16x8x")  # 44: index, pixel_format, type, discrete w, h
FRMIVAL = struct.Struct("IIIIIII16x8x")  # 52: index, fmt, w, h, type, discrete num, den


def _iowr(nr: int, size: int, read_only: bool = False) -> int:
    return ((2 if read_only else 3) << 30) | (size << 16) | (ord("V") << 8) | nr


VIDIOC_QUERYCAP = _iowr(0, CAP.size, read_only=True)
VIDIOC_ENUM_FMT = _iowr(2, FMTDESC.size)
VIDIOC_ENUM_FRAMESIZES = _iowr(74, FRMSIZE.size)
VIDIOC_ENUM_FRAMEINTERVALS = _iowr(75, FRMIVAL.size)


def _ioctl(fd: int, req: int, buf: bytearray) -> bool:
    import fcntl

    try:
        fcntl.ioctl(fd, req, buf, True)
    except OSError as exc:
        if exc.errno in (errno.EINVAL, errno.ENOTTY, errno.ENODATA):
            return False
        raise
    return True


def _fourcc(v: int) -> str:
    return "".join(chr((v >> (8 * i)) & 0xFF) for i in range(4)).strip()


def describe(fd: int) -> dict[str, Any] | None:
    buf = bytearray(CAP.size)
    if not _ioctl(fd, VIDIOC_QUERYCAP, buf):
        return None
    driver, card, bus, _version, caps, device_caps = CAP.unpack(buf)
    use = device_caps if caps & V4L2_CAP_DEVICE_CAPS else caps
    if not use & V4L2_CAP_VIDEO_CAPTURE:
        return None  # a metadata node of the same webcam, or an output device
    modes: list[dict[str, Any]] = []
    for i in range(64):
        b = bytearray(FMTDESC.pack(i, V4L2_BUF_TYPE_VIDEO_CAPTURE, 0, b"", 0, 0))
        if not _ioctl(fd, VIDIOC_ENUM_FMT, b):
            break
        _, _, _, desc, pixfmt, _ = FMTDESC.unpack(b)
        for j in range(256):
            s = bytearray(FRMSIZE.pack(j, pixfmt, 0, 0, 0))
            if not _ioctl(fd, VIDIOC_ENUM_FRAMESIZES, s):
                break
            _, _, kind, w, h = FRMSIZE.unpack(s)
            if kind != V4L2_FRMSIZE_TYPE_DISCRETE:
                modes.append({"format": _fourcc(pixfmt), "width": None, "height": None,
                              "fps": [], "note": "any size (stepwise)"})
                break
            rates: list[float] = []
            for k in range(64):
                iv = bytearray(FRMIVAL.pack(k, pixfmt, w, h, 0, 0, 0))
                if not _ioctl(fd, VIDIOC_ENUM_FRAMEINTERVALS, iv):
                    break
                _, _, _, _, ikind, num, den = FRMIVAL.unpack(iv)
                if ikind != V4L2_FRMIVAL_TYPE_DISCRETE or num == 0:
                    break
                rates.append(round(den / num, 3))
            modes.append({"format": _fourcc(pixfmt), "description":
                          desc.split(b"\0", 1)[0].decode(errors="replace"),
                          "width": w, "height": h, "fps": sorted(set(rates), reverse=True)})
    return {"driver": driver.split(b"\0", 1)[0].decode(errors="replace"),
            "card": card.split(b"\0", 1)[0].decode(errors="replace"),
            "bus": bus.split(b"\0", 1)[0].decode(errors="replace"), "modes": modes}


def enumerate_devices(pattern: str = "/dev/video*") -> list[dict[str, Any]]:
    out = []
    for dev in sorted(glob.glob(pattern), key=lambda p: (len(p), p)):
        try:
            if not stat.S_ISCHR(os.stat(dev).st_mode):
                continue
            fd = os.open(dev, os.O_RDWR | os.O_NONBLOCK)
        except OSError as exc:
            out.append({"device": dev, "error": exc.strerror or str(exc), "modes": []})
            continue
        try:
            info = describe(fd)
        except OSError as exc:
            info = {"error": exc.strerror or str(exc), "modes": []}
        finally:
            with contextlib.suppress(OSError):
                os.close(fd)
        if info is not None:
            out.append({"device": dev, **info})
    return out


__all__ = ["CAP", "FMTDESC", "FRMIVAL", "FRMSIZE", "enumerate_devices"]
