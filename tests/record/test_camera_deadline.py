"""When a camera counts as stopped follows what is measured (``Camera.deadline``): a multiple of
its measured frame interval, with a floor; and the time the recorder itself was held up (here:
stopped and continued, as a busy machine can hold it) is not the camera's silence. A camera that
stops is still said by name (``test_record_dataset``'s stopping camera)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armctl.record.camera import CameraArg, Source
from armctl.record.camera_episode import DEADLINE_FLOOR_S, DEADLINE_INTERVALS, Camera
from tests.record.v30 import check

pytest.importorskip("pyarrow", reason="needs the lerobot extra: pip install -e '.[lerobot]'")
pytest.importorskip("av", reason="needs the lerobot extra: pip install -e '.[lerobot]'")

REPO = Path(__file__).resolve().parents[2]


class Stamped(Source):
    """Frames stamped at the given instants, delivered at once, then silence."""

    def __init__(self, arg: CameraArg, stamps: list[float]) -> None:
        super().__init__(arg, time.monotonic)
        self.stamps = stamps
        self.closed = threading.Event()

    def open(self) -> None:
        pass

    def frames(self) -> Any:
        frame = np.zeros((self.arg.height, self.arg.width, 3), np.uint8)
        for t in self.stamps:
            yield t, frame
        self.closed.wait()

    def close(self) -> None:
        self.closed.set()


def started(stamps: list[float], fps: int = 30) -> Camera:
    """A camera whose reader has taken every one of ``stamps``."""
    arg = CameraArg("front", "sim", 16, 16, fps)
    camera = Camera(arg, Stamped(arg, stamps), fps=30, encoder="libsvtav1")
    camera.start()
    camera.wait_first_frame(10.0)
    end = time.monotonic() + 30.0
    while camera.last_arrival != stamps[-1]:
        assert time.monotonic() < end
        time.sleep(0.001)
    return camera


def test_the_deadline_is_a_multiple_of_the_measured_frame_interval_with_a_floor() -> None:
    # on time at 30 fps: 4 intervals are 0.13 s, so the floor
    camera = started([k / 30 for k in range(60)])
    try:
        assert camera.frame_interval() == pytest.approx(1 / 30)
        assert camera.deadline() == DEADLINE_FLOOR_S
    finally:
        camera.close()
    # a camera slower than the floor allows (here 1 fps, on a 30 fps dataset): its own
    # interval decides, not 0.5 s
    camera = started([float(k) for k in range(6)], fps=1)
    try:
        assert camera.frame_interval() == pytest.approx(1.0)
        assert camera.deadline() == pytest.approx(DEADLINE_INTERVALS * 1.0)
    finally:
        camera.close()
    # a camera that delivers 5 frames a second where 30 are promised: measured, not promised;
    # one frame 0.6 s late among them (a hiccup) does not move the median
    stamps = [k / 5 for k in range(20)]
    stamps += [stamps[-1] + 0.8, *(stamps[-1] + 0.8 + k / 5 for k in range(1, 10))]
    camera = started(stamps)
    try:
        assert camera.deadline() == pytest.approx(DEADLINE_INTERVALS * 0.2)
    finally:
        camera.close()


def test_a_hold_up_explains_only_the_time_it_lasted() -> None:
    camera = started([0.0, 0.1, 0.2])
    try:
        camera.held(1.0, 2.5)
        camera.held(3.0, 3.2)
        assert camera.held_between(0.0, 0.9) == 0.0
        assert camera.held_between(0.0, 10.0) == pytest.approx(1.7)
        assert camera.held_between(2.0, 3.1) == pytest.approx(0.6)
        camera.held(5.0, 4.0)  # nothing: not a hold
        assert camera.held_between(0.0, 10.0) == pytest.approx(1.7)
    finally:
        camera.close()


def test_a_process_held_up_mid_episode_keeps_its_episode(tmp_path: Path) -> None:
    """The recorder stopped (SIGSTOP) for 1.5 s inside an episode, as a loaded machine can hold
    a process: its camera delivered nothing it could see for three times the 0.5 s floor, and
    the episode is still recorded, its late frames counted as dropped (a fixed 0.5 s deadline
    ended it with exit 6)."""
    root = tmp_path / "ds"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    p = subprocess.Popen([sys.executable, "-m", "armctl", "record", str(root), "--dry-run",
                          "--episodes", "1", "--episode-s", "4", "--reset-s", "0.2",
                          "--camera", "front=sim:64x48@30"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    assert p.stderr is not None
    seen = []
    for line in p.stderr:
        seen.append(line)
        if "episode 0 (1 of 1)" in line:
            break
    else:
        raise AssertionError("".join(seen))
    time.sleep(1.0)  # inside the episode (its approach move, then 4 s)
    p.send_signal(signal.SIGSTOP)
    time.sleep(1.5)
    p.send_signal(signal.SIGCONT)
    out, rest = p.communicate(timeout=120)
    rest += out  # the summary is on stdout
    assert p.returncode == 0, rest
    assert "stopped delivering" not in rest and "could not be encoded" not in rest, rest
    said = re.search(r"camera front: (\d+) dropped frame\(s\), frames up to (\d+) ms", rest)
    assert said is not None, rest
    # the stall was inside the episode: the frames due in it matched to frames far from them
    # (a quiet run: within tens of ms), and those counted as dropped
    assert int(said[2]) >= 300 and int(said[1]) >= 5, rest
    assert check(root).info["total_episodes"] == 1


def test_a_one_fps_camera_is_not_stopped_between_its_frames(tmp_path: Path) -> None:
    """A camera slower than the 0.5 s floor: a second between frames is its measured interval,
    not a silence; the dataset's 30 fps frames each take its nearest frame (mostly dropped)."""
    from typer.testing import CliRunner

    from armctl.cli.main import app

    root = tmp_path / "ds"
    r = CliRunner().invoke(app, ["record", str(root), "--dry-run", "--reset-s", "0.2",
                                 "--episodes", "1", "--episode-s", "3.5",
                                 "--camera", "front=sim:64x48@1"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    assert "stopped delivering" not in r.output
    read = check(root)
    assert read.info["total_episodes"] == 1
    said = re.search(r"camera front: (\d+) dropped frame\(s\)", r.output)
    assert said is not None and int(said[1]) > 60, r.output  # 1 new frame a second, of 30
