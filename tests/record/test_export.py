"""``armctl export-lerobot TAKE.csv... OUTDIR``: takes as a LeRobot v3.0 dataset, read back by the
independent reader (``tests/record/v30.py``); the values against LeRobot's formulas on the ticks
the takes were made of; append, mismatch, bad input and a full disk (issue 19's export
findings)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from armctl.config import loader as config
from armctl.plan.model import joint_map
from tests.record.lerobot_formulas import lr_normalize
from tests.record.v30 import check
from tests.support.calibration import ROOT

pytest.importorskip("pyarrow", reason="needs the lerobot extra: pip install -e '.[lerobot]'")

runner = CliRunner()
NAMES = ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper"]


@pytest.fixture
def arm(tmp_path: Path) -> Path:
    text = (ROOT / "config" / "so101.toml").read_text()
    text = text.replace('backend = "feetech"', 'backend = "sim"\nfamily = "feetech"')
    text = text.replace("needs_calibration = true", "needs_calibration = false")
    p = tmp_path / "so101.toml"
    p.write_text(text)
    return p


def make_take(path: Path, cfg_path: Path, seed: int, *, seconds: float = 3.0,
              leader: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A take at uneven times made of whole ticks inside the arm's range: (times, follower
    ticks, leader ticks)."""
    cfg = config.load(cfg_path)
    jm = joint_map(cfg.joints)
    rng = np.random.default_rng(seed)
    times = np.cumsum(np.r_[0.0, rng.uniform(0.02, 0.045, int(seconds / 0.03))]) + 7.25
    lo = np.ceil(np.minimum(jm.raw_ticks(jm.stop_lo), jm.raw_ticks(jm.stop_hi)))
    hi = np.floor(np.maximum(jm.raw_ticks(jm.stop_lo), jm.raw_ticks(jm.stop_hi)))
    f_ticks = rng.integers(lo, hi + 1, (len(times), 6))
    l_ticks = rng.integers(lo, hi + 1, (len(times), 6))
    header = ["t_s"] + [f"{n}_deg" for n in NAMES]
    if leader:
        header += [f"leader_{n}_deg" for n in NAMES]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for t, ft, lt in zip(times, f_ticks, l_ticks, strict=True):
            row = [repr(float(t))] + [repr(float(x)) for x in np.degrees(jm.to_angles(ft))]
            if leader:
                row += [repr(float(x)) for x in np.degrees(jm.to_angles(lt))]
            w.writerow(row)
    return times - times[0], f_ticks, l_ticks


def nearest(times: np.ndarray, fps: int) -> np.ndarray:
    n = int(np.floor(times[-1] * fps + 1e-9)) + 1
    return np.array([int(np.argmin(np.abs(times - k / fps))) for k in range(n)])


def export(arm: Path, *args: str) -> object:
    return runner.invoke(app, ["--config", str(arm), "export-lerobot", *args])


def test_takes_become_episodes_in_lerobots_units(arm: Path, tmp_path: Path) -> None:
    takes = [make_take(tmp_path / f"t{k}.csv", arm, k) for k in range(3)]
    out = tmp_path / "ds"
    r = export(arm, *(str(tmp_path / f"t{k}.csv") for k in range(3)), str(out),
               "--robot-type", "so101_follower", "--units", "range", "--task", "pick the cube")
    assert r.exit_code == 0, r.output
    read = check(out)
    assert read.info["robot_type"] == "so101_follower" and read.info["total_episodes"] == 3
    assert read.tasks == {0: "pick the cube"}
    cal = json.loads((out / "meta" / "armctl.json").read_text())["calibration"]
    start = 0
    for (times, f_ticks, l_ticks), e in zip(takes, read.episodes, strict=True):
        rows = nearest(times, 30)
        assert e["length"] == len(rows)
        sl = slice(start, start + len(rows))
        for k, name in enumerate(NAMES):
            c = cal[name]
            mode = "range_0_100" if name == "gripper" else "range_m100_100"

            def lr(t: int, c: dict[str, int] = c, mode: str = mode) -> float:
                return lr_normalize(int(t), mode, c["range_min"], c["range_max"],
                                    bool(c["drive_mode"]), 4095)

            want_state = np.float32([lr(t) for t in f_ticks[rows, k]])
            assert np.array_equal(read.data["observation.state"][sl, k], want_state), name
            want_action = np.float32([lr(t) for t in l_ticks[rows, k]])
            assert np.array_equal(read.data["action"][sl, k], want_action), name
        start += len(rows)


def test_units_default_to_what_lerobots_robot_type_records(arm: Path, tmp_path: Path) -> None:
    """LeRobot's SO followers default to use_degrees = True, its Koch follower to False."""
    make_take(tmp_path / "t.csv", arm, 1)
    for robot_type, units in (("so101_follower", "degrees"), ("so100_follower", "degrees"),
                              (None, "range")):
        out = tmp_path / f"ds-{robot_type}"
        args = ["--robot-type", robot_type] if robot_type else []
        assert export(arm, str(tmp_path / "t.csv"), str(out), *args).exit_code == 0
        meta = json.loads((out / "meta" / "armctl.json").read_text())
        assert meta["units"] == units and meta["modes"]["gripper"] == "range_0_100"


def test_append_continues_indices_and_refuses_another_kind(arm: Path, tmp_path: Path) -> None:
    make_take(tmp_path / "a.csv", arm, 1)
    make_take(tmp_path / "b.csv", arm, 2, leader=False)
    out = tmp_path / "ds"
    assert export(arm, str(tmp_path / "a.csv"), str(out)).exit_code == 0
    first = check(out)
    r = export(arm, str(tmp_path / "b.csv"), str(out), "--task", "another")
    assert r.exit_code == 0, r.output
    read = check(out)
    assert read.info["total_episodes"] == 2 and read.tasks == {
        0: "teleoperated with armctl", 1: "another"}
    n0 = first.info["total_frames"]
    assert np.array_equal(read.data["observation.state"][:n0], first.data["observation.state"])
    # hand-guided: the action is the next frame's state
    st, ac = read.data["observation.state"][n0:], read.data["action"][n0:]
    assert np.array_equal(ac[:-1], st[1:]) and np.array_equal(ac[-1], st[-1])
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    for args, said in ((["--fps", "25"], "at 30 fps, this recording at 25"),
                       (["--robot-type", "so101_follower"], "robot type None"),
                       (["--units", "degrees"], "units 'range'")):
        r = export(arm, str(tmp_path / "a.csv"), str(out), *args)
        assert r.exit_code == 3, (args, r.output)
        assert said in r.output and "Traceback" not in r.output
        assert len(r.output.strip().splitlines()) == 1, r.output
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert not [p for p in tmp_path.iterdir() if ".staging-" in p.name]


def write_rows(path: Path, rows: list[list[str]]) -> None:
    path.write_text("t_s," + ",".join(f"{n}_deg" for n in NAMES) + "\n"
                    + "".join(",".join(r) + "\n" for r in rows))


@pytest.mark.parametrize(("value", "said"), [
    ("1e39", "elbow_flex' at frame 1 is 1e+39 deg, outside its range"),
    ("3601", "elbow_flex' at frame 1 is 3601 deg, outside its range"),
])
def test_angles_are_bounded_by_the_arms_ranges(arm: Path, tmp_path: Path, value: str,
                                               said: str) -> None:
    rows = [["0", "0", "0", "0", "0", "0", "0"], ["0.04", "0", "0", value, "0", "0", "0"]]
    write_rows(tmp_path / "t.csv", rows)
    r = export(arm, str(tmp_path / "t.csv"), str(tmp_path / "ds"))
    assert r.exit_code == 3 and said in r.output, r.output
    assert not (tmp_path / "ds").exists()


def test_long_and_absurd_durations_are_refused_in_one_line(arm: Path, tmp_path: Path) -> None:
    for t in ("1e308", "3000"):
        write_rows(tmp_path / "t.csv", [["0"] + ["0"] * 6, [t] + ["0"] * 6])
        r = export(arm, str(tmp_path / "t.csv"), str(tmp_path / "ds"))
        assert r.exit_code == 3, r.output
        assert "more than the 1000 s an episode may" in r.output
        assert "Traceback" not in r.output and not (tmp_path / "ds").exists()


def test_timestamps_are_exact_at_the_longest_episode(arm: Path, tmp_path: Path) -> None:
    """999.9 s at 30 fps: every float32 timestamp is k/fps rounded once, within LeRobot's
    1e-4 s of the exact time and of the previous frame's plus 1/fps."""
    rows = [[repr(float(t))] + ["0"] * 6 for t in np.arange(0, 999.9, 0.5)]
    write_rows(tmp_path / "t.csv", rows)
    r = export(arm, str(tmp_path / "t.csv"), str(tmp_path / "ds"))
    assert r.exit_code == 0, r.output
    read = check(tmp_path / "ds")
    ts = read.data["timestamp"].astype(np.float64)
    k = np.arange(len(ts))
    assert np.abs(ts - k / 30).max() < 1e-4
    assert np.abs(np.diff(ts) - 1 / 30).max() < 1e-4


@pytest.mark.parametrize("where", ["dangling", "missing/../x", "/proc/x", "n" * 250, "file"])
def test_bad_outdirs_are_one_line_errors(arm: Path, tmp_path: Path, where: str) -> None:
    make_take(tmp_path / "t.csv", arm, 1)
    os.chdir(tmp_path)
    if where == "dangling":
        (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    if where == "file":
        (tmp_path / "file").write_text("x")
    r = export(arm, str(tmp_path / "t.csv"), where)
    assert r.exit_code == 3, r.output
    assert "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1, r.output
    assert not (tmp_path / "nowhere").exists() and not (tmp_path / "x").exists()
    assert (tmp_path / "file").read_text() == "x" if where == "file" else True


def test_a_full_disk_keeps_the_finished_episodes(arm: Path, tmp_path: Path) -> None:
    """A file size limit (RLIMIT_FSIZE, as ``ulimit -f``) stands for a full device: the
    second run's episode cannot be written; the dataset keeps the first run's, readable."""
    make_take(tmp_path / "a.csv", arm, 1)
    make_take(tmp_path / "b.csv", arm, 2, seconds=60)
    out = tmp_path / "ds"
    assert export(arm, str(tmp_path / "a.csv"), str(out)).exit_code == 0
    before = check(out)
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (12000, 12000));"
            "from armctl.cli.main import main; sys.argv = sys.argv[1:]; main()")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    p = subprocess.run([sys.executable, "-c", code, "armctl", "--config", str(arm),
                        "export-lerobot", str(tmp_path / "b.csv"), str(out)],
                       capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 8, p.stderr  # StorageError (row 8), not a config error (issue 19)
    assert "cannot write the dataset" in p.stderr and "Traceback" not in p.stderr
    after = check(out)
    assert after.info == before.info
    assert not [q for q in out.rglob("*.tmp")]
    assert not [q for q in tmp_path.iterdir() if ".staging-" in q.name]


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_the_dataset_follows_the_umask(arm: Path, tmp_path: Path, umask: int) -> None:
    make_take(tmp_path / "t.csv", arm, 1)
    old = os.umask(umask)
    try:
        r = export(arm, str(tmp_path / "t.csv"), str(tmp_path / "ds"))
    finally:
        os.umask(old)
    assert r.exit_code == 0, r.output
    files = [p for p in (tmp_path / "ds").rglob("*") if p.is_file()]
    dirs = [tmp_path / "ds", *(p for p in (tmp_path / "ds").rglob("*") if p.is_dir())]
    assert files and all(p.stat().st_mode & 0o777 == 0o666 & ~umask for p in files)
    assert all(p.stat().st_mode & 0o777 == 0o777 & ~umask for p in dirs)


def test_rows_no_episode_names_are_removed_before_appending(arm: Path, tmp_path: Path) -> None:
    """A power cut between the data file's rename and the episode file's leaves rows of an
    episode the metadata does not name: the next run removes them, then appends."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    for k in range(3):
        make_take(tmp_path / f"t{k}.csv", arm, k)
    out = tmp_path / "ds"
    assert export(arm, str(tmp_path / "t0.csv"), str(out)).exit_code == 0
    p = out / "data" / "chunk-000" / "file-000.parquet"
    t = pq.read_table(p)
    orphan = t.set_column(t.column_names.index("episode_index"), "episode_index",
                          pa.array([1] * t.num_rows, type=pa.int64()))
    pq.write_table(pa.concat_tables([t, orphan]), p)
    with pytest.raises(AssertionError):
        check(out)
    assert export(arm, str(tmp_path / "t1.csv"), str(out)).exit_code == 0
    read = check(out)
    assert read.info["total_episodes"] == 2
    assert pq.read_table(p).num_rows == t.num_rows


@pytest.mark.parametrize("damage", ["info-not-json", "v2.1", "total-episodes", "no-episodes",
                                    "data-garbage", "info-fifo", "info-devzero"])
def test_a_damaged_dataset_is_a_one_line_refusal(arm: Path, tmp_path: Path, damage: str
                                                 ) -> None:
    make_take(tmp_path / "t.csv", arm, 1)
    out = tmp_path / "ds"
    assert export(arm, str(tmp_path / "t.csv"), str(out)).exit_code == 0
    info = out / "meta" / "info.json"
    data = json.loads(info.read_text())
    if damage == "info-not-json":
        info.write_text("{")
    elif damage == "v2.1":
        info.write_text(json.dumps({**data, "codebase_version": "v2.1"}))
    elif damage == "total-episodes":
        info.write_text(json.dumps({**data, "total_episodes": "x"}))
    elif damage == "no-episodes":
        for p in (out / "meta" / "episodes").rglob("*.parquet"):
            p.unlink()
    elif damage == "data-garbage":
        next((out / "data").rglob("*.parquet")).write_bytes(b"not parquet")
    elif damage == "info-fifo":
        info.unlink()
        os.mkfifo(info)
    elif damage == "info-devzero":
        info.unlink()
        info.symlink_to("/dev/zero")
    for args in (["replay", str(out), "--episode", "0"], ["export-lerobot", str(tmp_path / "t.csv"),
                                                          str(out)]):
        r = runner.invoke(app, ["--config", str(arm), *args])
        assert r.exit_code == 3, (damage, args, r.output)
        assert "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1, r.output
