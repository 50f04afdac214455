"""``record``'s file (issue 19): every refusal before the torque goes off, one name for one
take, nothing but a regular file overwritten, the umask followed (a full disk:
``test_files_full_disk.py``).

The torque is judged on the simulated wire: every bus the CLI builds is captured, its servos
holding from the start, and must still hold, with nothing sent, after each refusal.
"""

from __future__ import annotations

import csv
import os
import stat
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from armctl.errors import ConfigError
from armctl.record import recorder
from tests.support.files import calibrated, files, one_error_line, whole_rows
from tests.support.robust import assert_clean, invoke
from tests.support.teleop import demo_text

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def holding_buses(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """Every bus the CLI builds, its emulated servos holding (torque on) from the start, as a
    real arm is before ``record`` switches it off."""
    import armctl.arm.connect as connect

    real = connect.make_bus
    made: list[Any] = []

    def make_bus(*args: Any, **kwargs: Any) -> Any:
        bus = real(*args, **kwargs)
        wire: Any = bus.sim
        for servo in wire.servos.values():
            servo.set("torque_enable", 1)
        made.append(bus)
        return bus

    monkeypatch.setattr(connect, "make_bus", make_bus)
    return made


def torque_is_on(buses: list[Any]) -> bool:
    return all(s.torque_on for bus in buses for s in bus.sim.servos.values())  # type: ignore[union-attr]


def torque_off_writes(buses: list[Any]) -> list[tuple[int, int]]:
    """(servo id, value) of every torque_enable = 0 written on any captured wire."""
    out = []
    for bus in buses:
        wire: Any = bus.sim
        for inst in wire.instructions():
            if inst.instruction not in ("write", "sync_write", "reg_write", "bulk_write"):
                continue
            for sid, regs in inst.registers.items():
                if regs.get("torque_enable", 1) == 0:
                    out.append((sid, 0))
    return out


# -- every refusal before the torque goes off ------------------------------------------------


def _existing(tmp: Path) -> tuple[Path, list[str]]:
    p = tmp / "take.csv"
    p.write_text("t_s,a_deg\n0,1\n")
    return p, []


def _fifo_overwrite(tmp: Path) -> tuple[Path, list[str]]:
    p = tmp / "fifo.csv"
    os.mkfifo(p)
    return p, ["--overwrite"]


def _symlink_overwrite(tmp: Path) -> tuple[Path, list[str]]:
    (tmp / "real.csv").write_text("t_s,a_deg\n0,1\n")
    p = tmp / "link.csv"
    p.symlink_to(tmp / "real.csv")
    return p, ["--overwrite"]


def _dangling_symlink(tmp: Path) -> tuple[Path, list[str]]:
    p = tmp / "dangling.csv"
    p.symlink_to(tmp / "nowhere.csv")
    return p, []


def _in_proc(tmp: Path) -> tuple[Path, list[str]]:
    return Path("/proc/self/t.csv"), []  # a directory that takes no new file, even for root


def _locked(tmp: Path) -> tuple[Path, list[str]]:
    p = tmp / "busy.csv"
    held = recorder.Recorder(p, ["a_deg"])  # another record to the same name, still running
    _HELD.append(held)
    return p, []


_HELD: list[recorder.Recorder] = []

# (case, how to make FILE and extra options, the exit code, words of the error line)
REFUSALS: list[tuple[str, Callable[[Path], tuple[Path, list[str]]], int, str]] = [
    ("existing", _existing, 3, "already exists"),
    ("fifo-overwrite", _fifo_overwrite, 3, "FIFO"),
    ("symlink-overwrite", _symlink_overwrite, 3, "symbolic link"),
    ("dangling-symlink", _dangling_symlink, 3, "already exists"),
    ("in-proc", _in_proc, 3, "cannot record there"),
    ("locked", _locked, 3, "another armctl is recording"),
]


@pytest.fixture
def held_recorders() -> Any:
    yield _HELD
    for r in _HELD:
        r.abort()
    _HELD.clear()


@pytest.mark.parametrize("mode", ["hand", "teleop"])
@pytest.mark.parametrize(("case", "make", "code", "words"), REFUSALS,
                         ids=[c[0] for c in REFUSALS])
def test_every_refusal_of_the_file_comes_before_the_torque_goes_off(
    tmp_path: Path, holding_buses: list[Any], held_recorders: Any, mode: str, case: str,
    make: Callable[[Path], tuple[Path, list[str]]], code: int, words: str,
) -> None:
    cfg = calibrated(tmp_path)
    path, extra = make(tmp_path)
    before = files(tmp_path)
    arms = (["--config", str(cfg), "record", str(path)] if mode == "hand" else
            ["record", str(path), "--leader", str(cfg), "--follower", str(cfg)])
    line = assert_clean(invoke(*arms, "--seconds", "0.3", *extra, timeout=30), code=code)
    assert words in line, line
    assert torque_is_on(holding_buses) and torque_off_writes(holding_buses) == []
    # ... because nothing was sent at all (teleop builds both buses before it checks the
    # file, but opens no port before)
    assert all(bus.sim.instructions() == [] for bus in holding_buses)
    assert files(tmp_path) == before  # nothing made, nothing replaced
    if case == "fifo-overwrite":
        assert stat.S_ISFIFO(os.lstat(path).st_mode)
    if case == "symlink-overwrite":
        assert path.is_symlink() and (tmp_path / "real.csv").read_text() == "t_s,a_deg\n0,1\n"


@pytest.mark.parametrize(("args", "code"), [
    (["--hz", "0"], 2),
    (["--leader-port", "/dev/null"], 2),
    (["--threads"], 2),
])
def test_every_refusal_of_an_option_comes_before_the_torque_goes_off(
    tmp_path: Path, captured_buses: list[Any], args: list[str], code: int
) -> None:
    cfg = calibrated(tmp_path)
    take = tmp_path / "take.csv"
    assert_clean(invoke("--config", str(cfg), "record", str(take), "--seconds", "0.3", *args),
                 code=code)
    assert torque_off_writes(captured_buses) == [] and captured_buses == []
    assert not take.exists() and files(tmp_path) == ["arm.toml"]


def test_an_uncalibrated_arm_is_refused_before_the_torque_goes_off(
    tmp_path: Path, captured_buses: list[Any]
) -> None:
    cfg = tmp_path / "arm.toml"
    cfg.write_text(demo_text().replace("kind = ", "needs_calibration = true\nkind = ", 1))
    take = tmp_path / "take.csv"
    line = assert_clean(invoke("--config", str(cfg), "record", str(take), "--seconds", "0.3"),
                        code=7)
    assert "not calibrated" in line
    assert torque_off_writes(captured_buses) == [] and captured_buses == []
    assert files(tmp_path) == ["arm.toml"]


def test_a_name_of_250_characters_is_recorded(tmp_path: Path, holding_buses: list[Any]) -> None:
    # the temporary file's name used to repeat the whole name and overflow 255 bytes: the
    # record failed after the torque had gone off
    cfg = calibrated(tmp_path)
    take = tmp_path / ("t" * 246 + ".csv")
    assert_clean(invoke("--config", str(cfg), "record", str(take), "--seconds", "0.3"), code=0)
    rows = list(csv.reader(take.open()))
    assert rows[0][0] == "t_s" and len(rows) > 3
    assert files(tmp_path) == sorted(["arm.toml", take.name])
    # the premise of the refusals' check: a record that goes ahead does switch it off (the
    # servos' state: the dry run's scripted hand stops the trace to bound its memory)
    assert holding_buses and not torque_is_on(holding_buses)


# -- one name, one take -----------------------------------------------------------------------


def test_two_records_to_one_new_name_the_second_is_refused(tmp_path: Path) -> None:
    import signal
    import time

    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONDONTWRITEBYTECODE": "1"}
    cmd = [sys.executable, "-m", "armctl", "--dry-run", "record", "take.csv"]
    first = subprocess.Popen(cmd, cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True)
    try:
        # the second starts once the first is recording (its lock beside the file), which
        # records until it is interrupted: however slow the machine, they overlap
        deadline = time.monotonic() + 60
        while not (tmp_path / ".take.csv.lock").exists():
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        second = subprocess.run([*cmd, "--seconds", "1"], cwd=tmp_path, env=env,
                                capture_output=True, text=True, timeout=60)
        assert second.returncode == 3, second.stderr
        assert "another armctl is recording" in one_error_line(second.stderr)
        assert "torque off" not in second.stderr
        first.send_signal(signal.SIGINT)
        _, err = first.communicate(timeout=60)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 130, err
    assert "recorded" in err and len(whole_rows(tmp_path / "take.csv")) > 10
    assert files(tmp_path) == ["take.csv"]


def test_a_name_taken_meanwhile_is_not_replaced_and_the_take_is_kept(tmp_path: Path) -> None:
    # another program (not armctl: no lock) makes the file while the take runs
    take = tmp_path / "take.csv"
    rec = recorder.Recorder(take, ["a_deg"])
    rec.add(0.0, [1.0])
    rec.add(0.1, [2.0])
    take.write_text("someone else's\n")
    with pytest.raises(ConfigError, match=r"appeared .* kept in .*take-1\.csv"):
        rec.commit()
    assert take.read_text() == "someone else's\n"
    assert [r[1] for r in csv.reader((tmp_path / "take-1.csv").open())] == [
        "a_deg", "1.000", "2.000"]
    assert files(tmp_path) == ["take-1.csv", "take.csv"]


# -- --overwrite: regular files only ---------------------------------------------------------


def test_overwrite_replaces_a_regular_file(tmp_path: Path) -> None:
    take = tmp_path / "take.csv"
    take.write_text("old\n")
    rec = recorder.Recorder(take, ["a_deg"], overwrite=True)
    rec.add(0.0, [1.0])
    assert rec.commit() == take
    assert take.read_text().startswith("t_s,a_deg\n") and files(tmp_path) == ["take.csv"]


@pytest.mark.skipif(os.geteuid() != 0, reason="making a device node needs root")
def test_overwrite_refuses_a_device_node(tmp_path: Path, captured_buses: list[Any]) -> None:
    node = tmp_path / "null.csv"
    os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # a second /dev/null
    cfg = calibrated(tmp_path)
    line = assert_clean(invoke("--config", str(cfg), "record", str(node), "--overwrite",
                               "--seconds", "0.3"), code=3)
    assert "character device" in line and "regular file" in line
    assert stat.S_ISCHR(os.lstat(node).st_mode) and captured_buses == []


def test_a_special_file_appearing_meanwhile_is_not_replaced(tmp_path: Path) -> None:
    take = tmp_path / "take.csv"
    rec = recorder.Recorder(take, ["a_deg"], overwrite=True)
    rec.add(0.0, [1.0])
    os.mkfifo(take)
    with pytest.raises(ConfigError, match=r"take-1\.csv"):
        rec.commit()
    assert stat.S_ISFIFO(os.lstat(take).st_mode)
    assert (tmp_path / "take-1.csv").read_text().startswith("t_s,a_deg\n")


# -- permissions ------------------------------------------------------------------------------


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_recordings_and_saved_files_follow_the_umask(tmp_path: Path, umask: int) -> None:
    from armctl.fileio import atomic_write

    old = os.umask(umask)
    try:
        rec = recorder.Recorder(tmp_path / "take.csv", ["a_deg"])
        rec.add(0.0, [1.0])
        rec.commit()
        atomic_write(tmp_path / "arm.toml", "x = 1\n")
    finally:
        os.umask(old)
    want = 0o666 & ~umask
    assert stat.S_IMODE(os.stat(tmp_path / "take.csv").st_mode) == want
    assert stat.S_IMODE(os.stat(tmp_path / "arm.toml").st_mode) == want


@pytest.mark.parametrize("mode", ["hand", "teleop"])
def test_a_port_that_fails_after_the_file_was_checked_leaves_no_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, mode: str
) -> None:
    # the recording's temporary file and lock are made before the port is opened: a port
    # that is not there removes them again
    hw = tmp_path / "hw.toml"
    hw.write_text(demo_text().replace('backend = "sim"', 'backend = "feetech"', 1))
    missing = str(tmp_path / "ttyMISSING")
    args = (["--config", str(hw), "--port", missing, "record", "take.csv"] if mode == "hand"
            else ["record", "take.csv", "--leader", str(hw), "--follower", str(hw),
                  "--leader-port", missing, "--follower-port", missing])
    monkeypatch.chdir(tmp_path)
    line = assert_clean(invoke(*args, "--seconds", "1"), code=6)
    assert "ttyMISSING" in line
    assert files(tmp_path) == ["hw.toml"]
