"""One episode's video encoded in a child process: ``python -m armctl.record.encoder PATH WIDTH
HEIGHT FPS ENCODER`` reads raw RGB frames (WIDTH x HEIGHT x 3 bytes each) from stdin until it
closes, encodes them with PyAV as LeRobot does (``armctl.record.camera.ENCODER``) and exits 0;
on any failure (a full disk: "File too large", "No space left on device") it prints one line
on stderr and exits 1.

Why a process: FFmpeg's encoders hold the interpreter lock while they work. Measured on this
machine with libsvtav1 at 640x480@30 in a thread: the main thread was held up more than 2 ms
about 100 times a second, up to 33 ms, and the teleop loop's p99 leader-to-follower latency rose
from 4.5 ms to 15 ms. In its own process the encoder takes none of the loop's time.
"""

# lazy imports: main ignores Ctrl-C before it loads av, numpy and the camera module
# (+244 ms CPU): a Ctrl-C during that start-up is the parent's to handle, not the child's
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

import os
import signal
import sys
from fractions import Fraction


def _read_exact(fd: int, n: int) -> bytes | None:
    chunks: list[bytes] = []
    got = 0
    while got < n:
        b = os.read(fd, n - got)
        if not b:
            return None if got == 0 else b"".join(chunks)
        chunks.append(b)
        got += len(b)
    return b"".join(chunks)


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    os.environ.setdefault("SVT_LOG", "1")
    path, width, height, fps, encoder = argv[0], int(argv[1]), int(argv[2]), int(argv[3]), argv[4]
    import av
    import numpy as np

    from armctl.record.camera import ENCODER

    size = width * height * 3
    try:
        with av.open(path, "w") as out:
            opts = {"g": str(ENCODER["g"]), "crf": str(ENCODER["crf"])}
            if encoder == "libsvtav1":
                opts["preset"] = str(ENCODER["preset"])
            stream: av.VideoStream = out.add_stream(encoder, fps, options=opts)  # type: ignore[assignment]
            stream.pix_fmt = "yuv420p"
            stream.width, stream.height = width, height
            k = 0
            fd = sys.stdin.fileno()
            while True:
                raw = _read_exact(fd, size)
                if raw is None:
                    break
                if len(raw) != size:
                    print(f"a partial frame ({len(raw)} of {size} bytes)", file=sys.stderr)
                    return 1
                img = np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 3)
                frame = av.VideoFrame.from_ndarray(img, format="rgb24")
                frame.pts = k
                frame.time_base = Fraction(1, fps)
                for p in stream.encode(frame):
                    out.mux(p)
                k += 1
            for p in stream.encode():
                out.mux(p)
    except Exception as exc:  # one line for the parent: FFmpeg's or the OS's reason
        reason = getattr(exc, "strerror", None) or str(exc)
        print(str(reason).splitlines()[0][:200], file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
