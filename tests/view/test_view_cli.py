"""``armctl view`` as a user runs it: a missing extra or a bad option is one line and changes
nothing; with ``--no-browser`` it prints the URL, serves the page, and stops on Ctrl-C."""

from __future__ import annotations

import contextlib
import html
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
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


def _start_view(tmp_path: Path, *args: str, env: dict[str, str] | None = None
                ) -> tuple[subprocess.Popen[str], str, str]:
    """``armctl --dry-run view ARGS`` in a subprocess; (process, URL line, banner line)."""
    runtime = Path(tempfile.mkdtemp(prefix="armctl-t", dir="/tmp"))  # short: socket addresses
    env = {**os.environ, "ARMCTL_LOCK_DIR": str(tmp_path), "XDG_RUNTIME_DIR": str(runtime),
           **(env or {})}
    proc = subprocess.Popen(
        [sys.executable, "-m", "armctl", "--config", str(ROOT / "config" / "so101.toml"),
         "--dry-run", "view", "--http-port", "0", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    assert proc.stdout is not None
    return proc, proc.stdout.readline(), proc.stdout.readline()


def _stop_view(proc: subprocess.Popen[str]) -> str:
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    return err


@needs_viser
@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child is POSIX")
def test_the_empty_host_is_every_interface_and_gets_a_token(tmp_path: Path) -> None:
    proc, line, banner = _start_view(tmp_path, "--host", "", "--no-browser")
    try:
        host = socket.gethostname()
        assert line.startswith(f"armctl: view of so101 at http://{host}:"), line  # not http://:
        url = line.split(" at ", 1)[1].strip()
        port = int(url.split(":")[2].split("/")[0])
        assert url == (f"http://{host}:{port}/?websocket=ws://{host}:{port}/?token="
                       + url.rsplit("?token=", 1)[1])
        assert len(url.rsplit("?token=", 1)[1]) >= 16
        assert "ON THE NETWORK" in banner, banner
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as r:
            assert r.status == 200  # served on loopback too: "" is every interface
    finally:
        if proc.poll() is None:
            _stop_view(proc)


@needs_viser
@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child is POSIX")
def test_the_browser_gets_a_private_file_not_the_token(tmp_path: Path) -> None:
    """The browser's command line (readable by every local user) has no token: it opens a
    0600 page in the user's 0700 directory, which sends it on to the URL. Junk websocket
    frames meanwhile cost one short line on stderr, not a traceback each."""
    from tests.view.ws_client import connect_as

    seen = tmp_path / "argv.txt"
    recorder = tmp_path / "browser"
    recorder.write_text(
        f"#!{sys.executable}\n"
        "import os, stat, sys, urllib.parse\n"
        "path = urllib.parse.unquote(urllib.parse.urlsplit(sys.argv[1]).path)\n"
        "st, dst = os.stat(path), os.stat(os.path.dirname(path))\n"
        f"open({str(seen)!r}, 'w').write('\\n'.join([*sys.argv[1:], oct(st.st_mode & 0o777), "
        "oct(dst.st_mode & 0o777), str(st.st_uid == os.getuid()), open(path).read()]))\n")
    recorder.chmod(0o700)
    proc, line, _banner = _start_view(tmp_path, env={"BROWSER": str(recorder)})
    try:
        url = line.split(" at ", 1)[1].strip()
        token = url.rsplit("?token=", 1)[1]
        port = int(url.split(":")[2].split("/")[0])
        deadline = time.monotonic() + 30
        while not seen.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        argv, mode, dir_mode, mine, page = seen.read_text().split("\n", 4)
        assert argv.startswith("file:///") and argv.endswith(".html"), argv
        assert token not in argv
        assert (mode, dir_mode, mine) == ("0o600", "0o700", "True")
        assert html.escape(url, quote=True) in page  # it sends the browser on to the URL
        opener = Path(urllib.parse.unquote(urllib.parse.urlsplit(argv).path))
        assert opener.exists()
        for k in range(20):  # a stranger's junk, from the view's own origin
            ws = connect_as(port, f"http://127.0.0.1:{port}")
            with contextlib.suppress(Exception):
                ws.send(b"\xc1junk" * k if k % 2 else "a text frame")
                ws.recv(timeout=10)
            ws.close()
        time.sleep(0.5)
    finally:
        err = _stop_view(proc) if proc.poll() is None else ""
    dropped = [ln for ln in err.splitlines() if "dropped a websocket connection" in ln]
    assert 1 <= len(dropped) <= 2, err  # rate-limited
    assert all(len(ln) <= 200 for ln in dropped)
    assert not opener.exists()  # removed when the view stops
