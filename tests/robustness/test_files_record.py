"""``record``'s file (issue 19): every refusal before the torque goes off, a full disk that keeps
what it says it keeps, one name for one take, and nothing but a regular file overwritten.

The torque is judged on the simulated wire (every bus the CLI builds is captured); a full disk
is a file size limit (``RLIMIT_FSIZE``, the ``ulimit -f`` of the issue) in a subprocess, each
with a time bound.
"""

from __future__ import annotations

import csv
import os
import re
import resource
import stat
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.errors import ConfigError, StorageError
from armctl.record import recorder
from armctl.record import take as record
from tests.support.robust import assert_clean, invoke
from tests.support.teleop import demo_text

ROOT = Path(__file__).resolve().parents[2]


def calibrated(tmp_path: Path, name: str = "arm.toml", extra: str = "") -> Path:
    """The simulated SO-101 (backend sim: its bus is the one a real run would use)."""
    p = tmp_path / name
    p.write_text(demo_text() + "\n" + extra)
    return p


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


def files(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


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


# -- a full disk ------------------------------------------------------------------------------


def _limited(limit: int) -> Callable[[], None]:
    def cap() -> None:  # in the child, before armctl: `ulimit -f`
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.getrlimit(
            resource.RLIMIT_FSIZE)[1]))
    return cap


def run_limited(tmp_path: Path, limit: int, *args: str, timeout: float = 120) -> Any:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.run([sys.executable, "-m", "armctl", *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=timeout,
                          preexec_fn=_limited(limit))


def whole_rows(path: Path) -> list[list[str]]:
    text = path.read_text()
    assert text.endswith("\n"), text[-80:]  # never a half row at the end
    rows = list(csv.reader(text.splitlines()))
    assert all(len(r) == len(rows[0]) for r in rows)
    return rows


def one_error_line(stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    errors = [ln for ln in stderr.splitlines() if ln.startswith("armctl: error: ")]
    assert len(errors) == 1, stderr
    return errors[0]


@pytest.mark.parametrize("mode", ["hand", "teleop"])
def test_a_disk_full_during_the_recording_keeps_what_it_says(tmp_path: Path, mode: str) -> None:
    # 16 KiB of file allowed: full after about 800 rows of the demo arm, 180 of a teleop
    if mode == "hand":
        args = ["--dry-run", "record", "take.csv", "--seconds", "60", "--hz", "500"]
        header = ["t_s", "shoulder_deg", "elbow_deg"]
    else:
        cfg = calibrated(tmp_path)
        args = ["record", "take.csv", "--dry-run", "--leader", str(cfg), "--follower",
                str(cfg), "--seconds", "120"]
        names = header_of_so101()
        header = ["t_s", *names, *(f"leader_{n}" for n in names)]
    res = run_limited(tmp_path, 16 * 1024, *args)
    assert res.returncode == 8, (res.returncode, res.stderr)
    line = one_error_line(res.stderr)
    assert "File too large" in line and "free some space" in line
    kept = re.search(r"the recording up to the fault is kept: (\d+) samples in take.csv",
                     res.stderr)
    assert kept, res.stderr
    rows = whole_rows(tmp_path / "take.csv")
    assert rows[0] == header
    assert len(rows) - 1 == int(kept.group(1)) > 100  # what it says is what is there
    assert os.path.getsize(tmp_path / "take.csv") <= 16 * 1024
    assert [f for f in files(tmp_path) if f != "arm.toml"] == ["take.csv"]  # no temp, no lock
    assert record.load(tmp_path / "take.csv").times[-1] > 0  # and it loads


def header_of_so101() -> list[str]:
    return [f"{n}_deg" for n in ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex",
                                 "wrist_roll", "gripper")]


def test_ctrl_c_with_the_disk_full_says_what_is_kept_and_still_exits_130(
    tmp_path: Path
) -> None:
    # the rows of the last second are still buffered at Ctrl-C; the final write fails
    # half-way: said in one line, the samples before kept, and the exit code Ctrl-C's
    import signal
    import threading
    import time

    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONDONTWRITEBYTECODE": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "armctl", "--dry-run", "record", "take.csv",
                             "--hz", "100"], cwd=tmp_path, env=env, stderr=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, preexec_fn=_limited(512))
    lines: list[str] = []
    started = threading.Event()

    def read() -> None:
        assert proc.stderr is not None
        for ln in proc.stderr:
            lines.append(ln)
            if ln.startswith("record:"):
                started.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert started.wait(60), "".join(lines)
        # up to 150 rows (3 kB): fewer than a 4 KiB chunk, and however slow the machine more
        # than the 25 that fill the 512 bytes allowed
        time.sleep(1.5)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
        reader.join(5)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = "".join(lines)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    said = re.search(r"the first (\d+) samples are kept", err)
    assert said, err
    rows = whole_rows(tmp_path / "take.csv")
    assert len(rows) - 1 == int(said.group(1)) > 0
    assert files(tmp_path) == ["take.csv"]


def test_a_disk_full_at_the_last_write_keeps_what_it_says(tmp_path: Path) -> None:
    # 512 bytes: the rows of a short take (at most 150 of about 20 bytes, below the 4 KiB of
    # a chunk) are all still buffered when it ends, the final write fails half-way (it was a
    # traceback and a leftover .take.csv.*.tmp); 25 rows fill it, however slow the machine
    res = run_limited(tmp_path, 512, "--dry-run", "record", "take.csv", "--seconds", "1.5",
                      "--hz", "100")
    assert res.returncode == 8, (res.returncode, res.stderr)
    line = one_error_line(res.stderr)
    kept = re.search(r"the first (\d+) samples are kept", line)
    assert kept, line
    rows = whole_rows(tmp_path / "take.csv")
    assert len(rows) - 1 == int(kept.group(1)) > 0
    assert os.path.getsize(tmp_path / "take.csv") <= 512
    assert files(tmp_path) == ["take.csv"]


def test_a_disk_full_before_the_first_row_writes_nothing_and_opens_nothing(
    tmp_path: Path
) -> None:
    res = run_limited(tmp_path, 8, "--dry-run", "record", "take.csv", "--seconds", "1")
    assert res.returncode == 8, (res.returncode, res.stderr)
    line = one_error_line(res.stderr)
    assert "File too large" in line
    assert "torque off" not in res.stderr  # refused before the arm was opened
    assert files(tmp_path) == []


def test_a_storage_error_is_exit_8_in_the_readme_table() -> None:
    from tests.support.robust import EXIT_CODES

    assert StorageError.exit_code == 8 and 8 in EXIT_CODES
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert re.search(r"^\| 8 \| .*(disk|space)", readme, flags=re.M)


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


@settings(max_examples=40, deadline=None)
@given(st.integers(40, 12_000), st.integers(0, 600))
def test_whatever_the_limit_the_file_holds_exactly_the_samples_it_says(limit: int,
                                                                       n: int) -> None:
    # a file size limit (the full disk) at any byte: what commit keeps, or says it keeps, is
    # exactly the first samples, whole, never a byte past the limit (the limit is lifted again
    # before anything else of the test is written)
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "take.csv"
        old = resource.getrlimit(resource.RLIMIT_FSIZE)
        said: str | None = None
        kept_rows = -1
        try:
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, old[1]))
            rec = recorder.Recorder(path, ["a_deg", "b_deg"])
            try:
                for i in range(n):
                    rec.add(i * 0.02, [i * 0.5, -i * 0.25])
            except StorageError as exc:  # mid-take: the session ends, what is on disk kept
                said = exc.message
                assert f"after {rec.rows} samples" in said
            try:
                rec.commit()
            except StorageError as exc:
                said = exc.message
                assert f"the first {rec.rows} samples are kept" in said or \
                    "no sample could be kept" in said
            kept_rows = rec.rows
        except StorageError as exc:  # the header did not fit
            said = exc.message
        finally:
            resource.setrlimit(resource.RLIMIT_FSIZE, old)
        if kept_rows == -1 or (said and "no sample could be kept" in said):
            assert not path.exists()
        else:
            rows = whole_rows(path)
            assert len(rows) - 1 == kept_rows <= n
            assert os.path.getsize(path) <= limit
            assert [float(r[1]) for r in rows[1:]] == [i * 0.5 for i in range(kept_rows)]
            if said is None:
                assert kept_rows == n
        assert [p.name for p in Path(d).iterdir()] in ([], ["take.csv"])  # no temp, no lock


def test_a_full_disk_when_saving_a_config_is_one_line_exit_8(tmp_path: Path) -> None:
    # fileio's atomic writes on a full disk were a traceback (calibrate --import-lerobot)
    import json

    src = tmp_path / "follower.json"
    src.write_text(json.dumps({
        "shoulder": {"id": 1, "drive_mode": 0, "homing_offset": 0, "range_min": 1100,
                     "range_max": 3000},
        "elbow": {"id": 2, "drive_mode": 0, "homing_offset": 0, "range_min": 400,
                  "range_max": 3700}}))
    res = run_limited(tmp_path, 64, "calibrate", "--import-lerobot", str(src), "--yes",
                      "--output", "out.toml")
    assert res.returncode == 8, (res.returncode, res.stderr)
    line = one_error_line(res.stderr)
    assert "could not save: File too large" in line and "nothing was saved" in line
    assert files(tmp_path) == ["follower.json"]  # no config, no temporary file
