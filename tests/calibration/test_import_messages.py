"""The LeRobot import's story: the file's homing offsets compared with the servos' (over a real
pty, ``armctl sim-bus``), ``--check`` after an import saying what was imported (not
"nominal"), and a next command that works as printed (``--port`` included)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from tests.support.calibration import ROOT

runner = CliRunner()
LEROBOT = {name: {"id": k + 1, "drive_mode": 0, "homing_offset": 100 * (k + 1),
                  "range_min": 1000, "range_max": 3000}
           for k, name in enumerate(["shoulder_pan", "shoulder_lift", "elbow_flex",
                                     "wrist_flex", "wrist_roll", "gripper"])}


@pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals are POSIX")
def test_import_compares_offsets_with_the_servos_over_a_pty(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "ARMCTL_LOCK_DIR": str(tmp_path)}
    cfg = tmp_path / "so101.toml"
    cfg.write_text((ROOT / "config" / "so101.toml").read_text())
    src = tmp_path / "cal.json"
    src.write_text(json.dumps(LEROBOT))
    server = subprocess.Popen([sys.executable, "-m", "armctl", "--config", str(cfg), "sim-bus"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert server.stdout is not None
        port = server.stdout.readline().strip()
        before = cfg.read_bytes()
        # the emulated servos hold offset 0, the file says 100..600: refused, nothing saved
        res = subprocess.run([sys.executable, "-m", "armctl", "--config", str(cfg), "--port",
                              port, "calibrate", "--import-lerobot", str(src), "--yes"],
                             capture_output=True, text=True, env=env, timeout=120)
        assert res.returncode == 7, res.stderr
        assert "do not match the servos for 6 joint(s)" in res.stderr
        assert "shoulder_pan (servo 1): servo 0, file 100" in res.stderr
        assert f"--port {port} calibrate" in res.stderr  # the fix, as it runs
        assert cfg.read_bytes() == before
        # a file whose offsets are the servos' own: said to match, saved
        src.write_text(json.dumps({n: {**e, "homing_offset": 0} for n, e in LEROBOT.items()}))
        res = subprocess.run([sys.executable, "-m", "armctl", "--config", str(cfg), "--port",
                              port, "calibrate", "--import-lerobot", str(src), "--yes"],
                             capture_output=True, text=True, env=env, timeout=120)
        assert res.returncode == 0, res.stderr
        assert "homing offsets: all 6 match the servos" in res.stdout
        assert f"Next: `armctl --config {cfg} --port {port} calibrate --zero-only`" in res.stdout
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
            raise


def test_check_after_an_import_does_not_say_nominal(so101_file: Path, tmp_path: Path) -> None:
    src = tmp_path / "cal.json"
    src.write_text(json.dumps({n: {**e, "homing_offset": 0} for n, e in LEROBOT.items()}))
    res = runner.invoke(app, ["--config", str(so101_file), "calibrate", "--import-lerobot",
                              str(src), "--yes"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["--config", str(so101_file), "calibrate", "--check"])
    assert res.exit_code == 7
    assert "nominal" not in res.output
    assert "were imported, the zero pose is not recorded" in res.output
    assert "calibrate --zero-only" in res.output
