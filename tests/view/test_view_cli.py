"""``armctl view`` as a user runs it: a missing extra or a bad option is one line and changes
nothing; with ``--no-browser`` it prints the URL, serves the page, and stops on Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from tests.support.view import needs_viser

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()


def test_without_the_extra_it_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    import armctl.arm.connect as connect

    monkeypatch.setitem(sys.modules, "viser", None)  # import viser -> ImportError
    opened: list[Any] = []
    monkeypatch.setattr(connect, "make_bus", lambda *a, **k: opened.append(a))
    res = runner.invoke(app, ["view", "--no-browser"])
    assert res.exit_code == 1
    assert "armctl: error: armctl view needs viser" in res.stderr
    assert "pip install 'armctl[view]'" in res.stderr
    assert opened == []  # the bus was never built


def test_a_bad_http_port_is_one_line() -> None:
    res = runner.invoke(app, ["view", "--no-browser", "--http-port", "70000"])
    assert res.exit_code != 0
    assert res.stderr.startswith("armctl: error: --http-port must be 0..65535")
    assert "Traceback" not in res.output


@needs_viser
@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child is POSIX")
def test_serves_the_page_prints_the_url_and_stops_on_ctrl_c(tmp_path: Path) -> None:
    env = {**os.environ, "ARMCTL_LOCK_DIR": str(tmp_path)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "armctl", "--config", str(ROOT / "config" / "so101.toml"),
         "--dry-run", "view", "--no-browser", "--http-port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("armctl: view of so101 at http://127.0.0.1:"), line
        url = line.split(" at ", 1)[1].strip()
        assert "?token=" in url  # loopback too: any page on any site can reach loopback
        assert "serving on loopback" in proc.stdout.readline()
        with urllib.request.urlopen(url, timeout=10) as r:
            html = r.read().decode()
        assert r.status == 200 and "<html" in html.lower()
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _out, err = proc.communicate(timeout=20)
        assert proc.returncode == 130, err
        assert "SIMULATED" in err and "Traceback" not in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
