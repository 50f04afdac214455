"""Smaller first-hour promises: ``status`` columns line up with long joint names, ``scan
--all-baudrates`` says which speed it tries when stderr is not a terminal, and a move that
arrives off the planned tip (physics: sag under load) says so and why."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from armctl.cli.main import app

ROOT = Path(__file__).resolve().parents[2]
SO101 = str(ROOT / "config" / "so101.toml")
runner = CliRunner()


def test_status_columns_line_up_with_long_joint_names() -> None:
    res = runner.invoke(app, ["--config", SO101, "--dry-run", "status"])
    assert res.exit_code == 0, res.output
    lines = [ln for ln in res.stdout.splitlines() if ln.strip()]
    header, rows = lines[0], lines[1:]
    assert len(rows) == 6 and any("shoulder_lift" in r for r in rows)
    end = header.index("position") + len("position")  # right-aligned under its header
    for r in rows:
        position = r.split()[2]
        assert r.index(position) + len(position) == end, (header, r)


def test_scan_all_baudrates_names_each_speed_on_stderr_when_not_a_terminal() -> None:
    res = runner.invoke(app, ["--dry-run", "scan", "--all-baudrates", "--ids", "1-2"])
    assert res.exit_code == 0, res.output
    tried = [ln for ln in res.stderr.splitlines() if ln.startswith("scan: trying ")]
    assert len(tried) >= 2 and "(1 of " in tried[0]
    assert "scan: trying" not in res.stdout  # the table stays clean


def test_without_load_the_tip_arrives_where_planned() -> None:
    res = runner.invoke(app, ["--config", SO101, "--dry-run", "--json", "move-to-xy", "250",
                              "0", "--z", "100"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["arrived"] and "tip_off_mm" not in data


def test_a_physics_move_that_sags_says_so() -> None:
    pytest.importorskip("mujoco")
    res = runner.invoke(app, ["--config", SO101, "--dry-run", "--physics", "move-to-xy", "250",
                              "0", "--z", "100"])
    assert res.exit_code == 0, res.output
    note = next(ln for ln in res.stdout.splitlines() if "from the planned one" in ln)
    assert "below" in note and "sags" in note
    mm = float(note.split("arrived ")[1].split(" mm")[0])
    assert mm > 2.0  # the tolerance it is reported above


def test_record_dry_run_records_the_configured_arm_moved_by_the_hand(tmp_path: Path) -> None:
    """``record F --dry-run`` without --leader/--follower: the arm --config names (all six SO-101
    joints, not the 2-link demo), moving (the scripted hand), not one constant row."""
    import csv

    take = tmp_path / "take.csv"
    res = runner.invoke(app, ["--config", SO101, "record", str(take), "--dry-run",
                              "--seconds", "4", "--hz", "20"])
    assert res.exit_code == 0, res.output
    with take.open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0])[1:] == [f"{j}_deg" for j in (
        "shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")]
    moved = [max(float(r[c]) for r in rows) - min(float(r[c]) for r in rows)
             for c in list(rows[0])[1:]]
    assert sum(m > 2.0 for m in moved) >= 4, moved
