"""``armctl view --share``: another armctl process moves the (simulated) arm through the view's
pseudo-terminal, and the view, which keeps its own port, follows."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from tests.support.view import SO101, needs_viser

pytestmark = [needs_viser,
              pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals are POSIX")]


def test_another_command_moves_the_arm_and_the_view_follows(tmp_path: Path) -> None:
    from armctl.arm.core import Arm
    from armctl.clock import RealClock
    from armctl.view import start
    from armctl.view.geometry import joint_points

    arm = Arm.from_config(SO101, dry_run=True, clock=RealClock()).open()
    session, server = start(arm, port=0, share=True)
    try:
        assert server.shared is not None and server.shared.path.startswith("/dev/")
        assert session.snapshot().other_host is None
        q0 = arm.read_vector()
        env = {**os.environ, "ARMCTL_LOCK_DIR": str(tmp_path)}
        other = subprocess.Popen(
            # to that command the pty is a real port: the shipped SO-101 config is uncalibrated
            [sys.executable, "-m", "armctl", "--config", SO101, "--port", server.shared.path,
             "--allow-uncalibrated", "--json", "move-joints", "shoulder_pan=45",
             "elbow_flex=-20"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        # while it moves, the view says so and refuses to start a move of its own
        deadline = time.monotonic() + 30
        while session.snapshot().other_host is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert session.snapshot().other_host is not None
        session.plan_joints({"wrist_flex": math.radians(10)})
        assert not session.move()
        assert "another program is using the arm" in session.snapshot().message
        _, err = other.communicate(timeout=60)
        assert other.returncode == 0, err
        assert "SIMULATED" not in err  # to that command, the pty is a real port
        want = q0.copy()  # joints not named stay where they were (the config's rest pose)
        want[arm.names.index("shoulder_pan")] = math.radians(45)
        want[arm.names.index("elbow_flex")] = math.radians(-20)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            q = session.snapshot().q
            if q is not None and np.allclose(q, want, atol=math.radians(1)):
                break
            time.sleep(0.05)
        q = session.snapshot().q
        assert q is not None
        np.testing.assert_allclose(q, want, atol=math.radians(1))  # the view followed
        seg = np.asarray(server.links.points, dtype=float)
        drawn = np.vstack([seg[:, 0], seg[-1:, 1]])
        np.testing.assert_allclose(drawn, joint_points(arm, q), atol=1e-3)
    finally:
        server.close()
        session.close()
        arm.close()


def test_share_on_a_real_port_is_refused_before_anything_opens(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["--config", SO101, "--port", str(tmp_path / "nope"),
                                   "view", "--share", "--no-browser"])
    assert res.exit_code != 0
    assert res.stderr.startswith("armctl: error: --share works on the simulated bus only")
    assert "Traceback" not in res.output
