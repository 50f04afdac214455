"""LeRobot itself, where it is installed (never a dependency of armctl): a separate interpreter
with ``lerobot`` (``LEROBOT_PYTHON``, default ``/tmp/lerobot-venv/bin/python``) loads a dataset
armctl recorded with ``LeRobotDataset(repo_id, root=...)``, and LeRobot's own
``FeetechMotorsBus._normalize`` gives the values armctl computes. Skipped without it."""

from __future__ import annotations

import json
import os
import subprocess
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from armctl.config import loader as config
from armctl.record import units
from tests.support.calibration import ROOT

LEROBOT = os.environ.get("LEROBOT_PYTHON", "/tmp/lerobot-venv/bin/python")
pytestmark = pytest.mark.skipif(not Path(LEROBOT).exists(),
                                reason="no interpreter with lerobot (set LEROBOT_PYTHON)")
runner = CliRunner()


#: The LeRobot interpreter's loop: each line in is a snippet (JSON), run in a namespace of its
#: own; its answer is a line "@said {...}": what it printed, or its traceback (other lines, a
#: library writing to the file descriptor itself, are passed over).
SNIPPETS = r"""
import contextlib, io, json, sys, traceback
for line in sys.stdin:
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(json.loads(line), "<test>", "exec"), {"__name__": "__main__"})
        said = {"ok": True, "out": out.getvalue()}
    except BaseException:
        said = {"ok": False, "out": out.getvalue() + traceback.format_exc()}
    sys.__stdout__.write("@said " + json.dumps(said) + "\n")
    sys.__stdout__.flush()
"""


class LeRobot:
    """One interpreter with LeRobot for the file's tests: importing it (torch, its datasets,
    its motor buses) took 7-10 s a test on two loaded cores, for the few milliseconds the
    test's own lines take. Each snippet still runs in a fresh namespace."""

    def __init__(self, log: Path) -> None:
        self._log = log.open("w")
        self.proc = subprocess.Popen([LEROBOT, "-c", SNIPPETS], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=self._log, text=True)

    def run(self, code: str, timeout: float = 600.0) -> str:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps(code) + "\n")
        self.proc.stdin.flush()
        timer = threading.Timer(timeout, self.proc.kill)  # a hung LeRobot fails the test
        timer.start()
        try:
            line = self.proc.stdout.readline()
            while line and not line.startswith("@said "):
                line = self.proc.stdout.readline()
        finally:
            timer.cancel()
        assert line, f"the LeRobot interpreter ended: {self._log.name}"
        said = json.loads(line[len("@said "):])
        assert said["ok"], said["out"][-3000:]
        return str(said["out"])

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._log.close()


@pytest.fixture(scope="module")
def lerobot(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[[str], str]]:
    """``lerobot(code)``: run ``code`` with LeRobot; what it printed."""
    interpreter = LeRobot(tmp_path_factory.mktemp("lerobot") / "stderr.txt")
    try:
        yield interpreter.run
    finally:
        interpreter.close()


def test_lerobot_loads_a_recorded_dataset(tmp_path: Path, lerobot: Callable[[str], str]
                                          ) -> None:
    root = tmp_path / "ds"
    r = runner.invoke(app, ["record", str(root), "--dry-run", "--episodes", "2",
                            "--episode-s", "1", "--reset-s", "0.1", "--robot-type",
                            "so101_follower", "--camera", "front=sim:64x48@30"])
    assert r.exit_code == 0, r.output
    info = json.loads((root / "meta" / "info.json").read_text())
    out = lerobot(f"""
import json
from lerobot.datasets.lerobot_dataset import LeRobotDataset
d = LeRobotDataset("local/armctl", root={str(root)!r}, video_backend="pyav")
last = d[len(d) - 1]
print(json.dumps({{"episodes": d.num_episodes, "frames": d.num_frames,
                  "image": list(last["observation.images.front"].shape),
                  "episode": int(last["episode_index"]),
                  "state": last["observation.state"].tolist()}}))
""")
    got = json.loads(out.strip().splitlines()[-1])
    assert got["episodes"] == 2 and got["frames"] == info["total_frames"]
    assert got["image"] == [3, 48, 64] and got["episode"] == 1


def test_lerobots_own_normalize_agrees(tmp_path: Path, lerobot: Callable[[str], str]
                                       ) -> None:
    text = (ROOT / "config" / "so101.toml").read_text().replace(
        "needs_calibration = true", "needs_calibration = false")
    text = text.replace("direction = 1", "direction = -1", 2)  # two reversed joints
    cfg = config.loads(text)
    from armctl.calibration.lerobot_export import lerobot_calibration

    cal = lerobot_calibration(cfg)
    rng = np.random.default_rng(9)
    ticks = {name: [int(t) for t in rng.integers(c["range_min"], c["range_max"] + 1, 20)]
             for name, c in cal.items()}
    out = lerobot(f"""
import json
from lerobot.motors import Motor, MotorCalibration, MotorNormMode
from lerobot.motors.feetech import FeetechMotorsBus
cal = json.loads({json.dumps(cal)!r})
ticks = json.loads({json.dumps(ticks)!r})
res = {{}}
for body in (MotorNormMode.RANGE_M100_100, MotorNormMode.DEGREES):
    motors = {{n: Motor(c["id"], "sts3215", MotorNormMode.RANGE_0_100 if n == "gripper" else body)
              for n, c in cal.items()}}
    cals = {{n: MotorCalibration(**c) for n, c in cal.items()}}
    bus = FeetechMotorsBus("/dev/null", motors, cals)
    res[body.value] = {{n: [bus._normalize({{cal[n]["id"]: t}})[cal[n]["id"]] for t in ts]
                       for n, ts in ticks.items()}}
print(json.dumps(res))
""")
    res = json.loads(out.strip().splitlines()[-1])
    for mode, key in (("range", "range_m100_100"), ("degrees", "degrees")):
        um = units.unit_map(cfg, "so101_follower", mode)  # type: ignore[arg-type]
        mine = um.from_ticks(np.column_stack([ticks[n] for n in um.names]))
        for k, n in enumerate(um.names):
            assert mine[:, k].tolist() == pytest.approx(res[key][n], abs=1e-9), (mode, n)


def test_export_lerobot_is_the_file_lerobot_writes_and_reads(
        tmp_path: Path, lerobot: Callable[[str], str]) -> None:
    """``calibrate --export-lerobot``'s text is byte for byte what LeRobot's
    ``Robot._save_calibration`` (``draccus.dump(..., indent=4)``) writes for the same motors, and
    LeRobot's ``_load_calibration`` (``draccus.load``) reads it back."""
    from armctl.calibration.lerobot_export import to_json

    text = (ROOT / "config" / "so101.toml").read_text().replace(
        "needs_calibration = true", "needs_calibration = false")
    mine = to_json(config.loads(text))
    (tmp_path / "cal.json").write_text(mine)
    out = lerobot(f"""
import io, json, draccus
from lerobot.motors import MotorCalibration
with open({str(tmp_path / "cal.json")!r}) as f, draccus.config_type("json"):
    cal = draccus.load(dict[str, MotorCalibration], f)
buf = io.StringIO()
with draccus.config_type("json"):
    draccus.dump(cal, buf, indent=4)
print(json.dumps(buf.getvalue()))
""")
    assert json.loads(out.strip().splitlines()[-1]) == mine
