"""A full disk (issue 19): ``record`` keeps what it says it keeps, whole rows only, no
temporary file left, exit 8; a config saved on a full disk is one line, nothing changed.

The full disk is a file size limit (``RLIMIT_FSIZE``, the ``ulimit -f`` of the issue) in a
subprocess with a time bound, or, for the Hypothesis search over the byte it strikes at, in this
process, lifted again before anything else is written.
"""

from __future__ import annotations

import os
import re
import resource
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.errors import StorageError
from armctl.record import recorder
from armctl.record import take as record
from tests.support.files import (
    ROOT,
    calibrated,
    files,
    header_of_so101,
    limited,
    one_error_line,
    run_limited,
    whole_rows,
)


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
                            stdout=subprocess.PIPE, text=True, preexec_fn=limited(512))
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
