"""``armctl sim-bus`` as a real process on a real pseudo-terminal, driven by a second armctl
process with ``--port``: the virtual arm another program sees is the same one the tests use."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals are POSIX")


def _armctl(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "armctl", *args], capture_output=True,
                          text=True, timeout=60, env=env)


def test_sim_bus_serves_a_virtual_arm_to_another_process(tmp_path: Path) -> None:
    env = {**os.environ, "ARMCTL_LOCK_DIR": str(tmp_path)}
    cfg = ROOT / "config" / "planar-2link.toml"
    server = subprocess.Popen([sys.executable, "-m", "armctl", "--config", str(cfg), "sim-bus"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert server.stdout is not None
        path = server.stdout.readline().strip()
        assert path.startswith("/dev/"), path
        status = _armctl("--config", str(cfg), "--port", path, "--json", "status", env=env)
        assert status.returncode == 0, status.stderr
        assert '"joint": "shoulder"' in status.stdout and '"position": 2048' in status.stdout
        moved = _armctl("--config", str(cfg), "--port", path, "--json", "jog", "elbow", "5",
                        env=env)
        assert moved.returncode == 0, moved.stderr
        assert "SIMULATED" not in moved.stderr  # to the client this is a real port
        after = _armctl("--config", str(cfg), "--port", path, "--json", "status", env=env)
        assert f'"position": {2048 + round(4096 * 5 / 360)}' in after.stdout, after.stdout
    finally:
        server.send_signal(signal.SIGINT)
        try:
            _, err = server.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            raise
    assert "stopped" in err
