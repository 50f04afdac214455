"""The command line across two processes: ``armctl --dry-run serve --name lab/arm1`` in one,
``armctl --remote lab/arm1 COMMAND`` in others (the issue's done-when)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.remote.conftest import ROOT, SO101, armctl, env, free_port


@pytest.fixture
def served_cli() -> Iterator[str]:
    ep = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "armctl", "--config", str(SO101), "--dry-run", "serve",
         "--name", "lab/arm1", "--listen", ep], env=env(ep), text=True, cwd=ROOT,
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    assert proc.stderr is not None
    for line in proc.stderr:
        if "serving" in line:
            break
    else:
        raise AssertionError("the server did not start")
    yield ep
    proc.terminate()  # SIGTERM: stops like Ctrl-C (exit 130), the arm holding
    assert proc.wait(timeout=20) == 130


def test_move_to_xy_moves_the_served_arm(served_cli: str) -> None:
    r = armctl("--remote", "lab/arm1", "move-to-xy", "200", "50", "--z", "100",
               endpoint=served_cli)
    assert r.returncode == 0, r.stderr
    assert "plan: line path" in r.stdout + r.stderr
    m = re.search(r"arrived: tip at \(([-\d.]+), ([-\d.]+), ([-\d.]+)\) mm", r.stdout)
    assert m, r.stdout
    assert [float(v) for v in m.groups()] == pytest.approx([200, 50, 100], abs=1.5)
    s = armctl("--remote", "lab/arm1", "--json", "status", endpoint=served_cli)
    assert s.returncode == 0, s.stderr
    data = json.loads(s.stdout)
    assert data["tip_mm"] == pytest.approx([200, 50, 100], abs=1.5)
    assert data["holder"] is None  # the client released control when it ended


@pytest.mark.parametrize(("args", "code", "words"), [
    (("move-to-xy", "900", "50", "--z", "100"), 4, "beyond the arm's reach"),
    (("move-to-xy", "200", "50"), 2, "needs a height"),
    (("move-joints", "shoulder_pan=170"), 4, "shoulder_pan"),
    (("jog", "nope", "10"), 2, "nope"),
    (("calibrate",), 2, "does not run against a served arm"),
    (("gripper", "half"), 2, "gripper takes"),
    (("--dry-run", "move-to-xy", "200", "50", "--z", "100"), 2, "--dry-run does not apply"),
    (("--port", "/dev/ttyUSB0", "jog", "shoulder_pan", "5"), 2, "--port does not apply"),
])
def test_refusals_exit_with_the_readme_codes(served_cli: str, args: tuple[str, ...], code: int,
                                             words: str) -> None:
    r = armctl("--remote", "lab/arm1", *args, endpoint=served_cli)
    assert r.returncode == code, r.stderr
    assert words in r.stderr and "Traceback" not in r.stderr
    assert r.stderr.startswith("armctl: error: ")


def test_jog_gripper_torque_stop_home(served_cli: str) -> None:
    for args in (("jog", "shoulder_pan", "10"), ("gripper", "50"), ("stop",),
                 ("torque", "on"), ("home",)):
        r = armctl("--remote", "lab/arm1", *args, endpoint=served_cli)
        assert r.returncode == 0, (args, r.stderr)
    s = json.loads(armctl("--remote", "lab/arm1", "--json", "pose", endpoint=served_cli).stdout)
    assert s["joints_deg"]["shoulder_pan"] == pytest.approx(0.0, abs=0.5)


def test_list_shows_the_served_arm(served_cli: str) -> None:
    r = armctl("--json", "list", endpoint=served_cli)
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [a["name"] for a in rows] == ["lab/arm1"]
    assert rows[0]["arm"] == "so101" and rows[0]["simulated"] is True
    assert rows[0]["controlled_by"] is None and len(rows[0]["tip_mm"]) == 3
    # the SO-101's geometry is its URDF chain, and the listing says so rather than "yaw"
    assert rows[0]["geometry"] == "armctl:so101.urdf" and rows[0]["kind"] == "yaw"
    text = armctl("list", endpoint=served_cli).stdout
    assert "lab/arm1" in text and "so101.urdf" in text and " yaw " not in text


def test_no_server_is_a_clear_error() -> None:
    r = armctl("--remote", "lab/nobody", "status", endpoint=f"tcp/127.0.0.1:{free_port()}")
    assert r.returncode == 6 and "no served arm answers as lab/nobody" in r.stderr


@pytest.mark.parametrize("listen", ["tcp/0.0.0.0:{port}", "tcp/192.168.1.20:{port}"])
def test_serving_off_the_loopback_needs_authentication(listen: str, tmp_path: Path) -> None:
    ep = listen.format(port=free_port())
    r = armctl("--config", str(SO101), "--dry-run", "serve", "--listen", ep, endpoint=ep,
               timeout=60)
    assert r.returncode == 2 and "without authentication" in r.stderr
    # a Zenoh config without TLS client certificates or user/password is refused too
    cfg = tmp_path / "zenoh.json5"
    cfg.write_text('{ mode: "peer", listen: { endpoints: ["' + ep + '"] } }')
    r = armctl("--config", str(SO101), "--dry-run", "--zenoh-config", str(cfg), "serve",
               endpoint=ep, timeout=60)
    assert r.returncode == 3 and "refusing to serve off the loopback" in r.stderr


def test_a_client_without_credentials_is_refused(tmp_path: Path) -> None:
    """Zenoh's user/password authentication, configured by --zenoh-config (on loopback here:
    no certificates needed to show it): the client with the password drives the arm, one
    without (or with a wrong one) reaches nothing."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    users = tmp_path / "users.txt"
    users.write_text("operator:s3cret\n")
    server_cfg = tmp_path / "server.json5"
    server_cfg.write_text(json.dumps({
        "mode": "peer", "scouting": {"multicast": {"enabled": False}},
        "listen": {"endpoints": [ep]},
        "transport": {"auth": {"usrpwd": {"user": "arm", "password": "arm-pw",
                                          "dictionary_file": str(users)}}}}))

    def client_cfg(user: str, password: str) -> Path:
        p = tmp_path / f"client-{user}-{password}.json5"
        p.write_text(json.dumps({
            "mode": "peer", "scouting": {"multicast": {"enabled": False}},
            "listen": {"endpoints": []}, "connect": {"endpoints": [ep]},
            "transport": {"auth": {"usrpwd": {"user": user, "password": password}}}}))
        return p

    proc = subprocess.Popen(
        [sys.executable, "-m", "armctl", "--config", str(SO101), "--dry-run", "--zenoh-config",
         str(server_cfg), "serve", "--name", "lab/arm1"], env=env(ep), text=True, cwd=ROOT,
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        assert proc.stderr is not None
        for line in proc.stderr:
            if "serving" in line:
                break
        ok = armctl("--zenoh-config", str(client_cfg("operator", "s3cret")), "--remote",
                    "lab/arm1", "jog", "shoulder_pan", "5", endpoint=ep)
        assert ok.returncode == 0, ok.stderr
        for args in (("--zenoh-config", str(client_cfg("operator", "wrong"))), ()):
            r = armctl(*args, "--remote", "lab/arm1", "jog", "shoulder_pan", "5", endpoint=ep)
            assert r.returncode == 6 and "no served arm answers" in r.stderr, r.stderr
    finally:
        proc.terminate()
        proc.wait(timeout=20)
