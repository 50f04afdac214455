"""--check (reads only) and LeRobot import/export, through the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from armctl.calibration import lerobot
from armctl.cli.app import app
from armctl.config import loader as config
from tests.support.cli import capture_bus

runner = CliRunner()

WRITES = ("write", "reg_write", "sync_write", "action")


def test_check_passes_on_a_matching_arm_and_writes_nothing(so101_file: Path,
                                                          monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    buses = capture_bus(monkeypatch)
    # a calibrated arm (a config still marked needs_calibration is reported as not calibrated)
    so101_file.write_text(so101_file.read_text().replace("needs_calibration = true",
                                                         "needs_calibration = false"))
    before = so101_file.read_bytes()
    r = runner.invoke(app, ["--config", str(so101_file), "calibrate", "--check"])
    assert r.exit_code == 0, r.output
    assert "shoulder_pan" in r.output and "ok" in r.output
    assert not [i for i in buses[0].sim.instructions() if i.instruction in WRITES]
    assert so101_file.read_bytes() == before


def test_check_reports_out_of_range_and_silent_servos(so101_file: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    def prepare(bus: Any) -> None:
        bus.sim.servos[2].set_raw_position(2048 + 1300)  # 114 deg: past shoulder_lift's 100
        bus.sim.faults.mute(4)

    buses = capture_bus(monkeypatch, prepare)
    r = runner.invoke(app, ["--json", "--config", str(so101_file), "calibrate", "--check"])
    assert r.exit_code == 7, r.output
    data = json.loads(r.stdout.splitlines()[0])
    joints = {j["joint"]: j for j in data["joints"]}
    assert not joints["shoulder_lift"]["in_range"]
    assert "outside its recorded range" in joints["shoulder_lift"]["problems"][0]
    assert not joints["wrist_flex"]["answering"]
    assert joints["shoulder_pan"]["ok"] and joints["gripper"]["ok"]
    assert not data["ok"]
    assert not [i for i in buses[0].sim.instructions() if i.instruction in WRITES]


def test_check_reports_a_changed_homing_offset(so101_file: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    capture_bus(monkeypatch, lambda bus: bus.sim.servos[1].set("homing_offset", 300))
    r = runner.invoke(app, ["--config", str(so101_file), "calibrate", "--check"])
    assert r.exit_code == 7 and "homing offset is 300" in r.output


# ---------------------------------------------------------------------------------- LeRobot
# the format LeRobot writes (MotorCalibration as JSON, one entry per motor name); values like a
# real SO-101 follower's
SO101_LEROBOT = {
    "shoulder_pan": {"id": 1, "drive_mode": 0, "homing_offset": -1470, "range_min": 884,
                     "range_max": 3320},
    "shoulder_lift": {"id": 2, "drive_mode": 0, "homing_offset": 1036, "range_min": 756,
                      "range_max": 3353},
    "elbow_flex": {"id": 3, "drive_mode": 1, "homing_offset": -1149, "range_min": 868,
                   "range_max": 3061},
    "wrist_flex": {"id": 4, "drive_mode": 0, "homing_offset": 1237, "range_min": 805,
                   "range_max": 3153},
    "wrist_roll": {"id": 5, "drive_mode": 0, "homing_offset": -1993, "range_min": 120,
                   "range_max": 3960},
    "gripper": {"id": 6, "drive_mode": 0, "homing_offset": 1400, "range_min": 1899,
                "range_max": 3363},
}


def test_lerobot_import_round_trip(so101_segments_file: Path, tmp_path: Path) -> None:
    so101_file = so101_segments_file  # the URDF would keep ranges inside its limits
    src = tmp_path / "follower.json"
    src.write_text(json.dumps(SO101_LEROBOT, indent=4))
    # the gripper's open angle must fit the imported range (LeRobot knows no open/closed)
    text = so101_file.read_text().replace("open_deg = 80", "open_deg = 60")
    so101_file.write_text(text)
    r = runner.invoke(app, ["--config", str(so101_file), "calibrate", "--import-lerobot",
                            str(src), "--yes"])
    assert r.exit_code == 0, r.output
    cfg = config.load(so101_file)
    assert (so101_file.parent / "so101.toml.bak").read_text() == text
    elbow = cfg.joint("elbow_flex")
    assert elbow.direction == -1 and elbow.homing_offset == -1149
    assert cfg.joint("shoulder_pan").zero_ticks == 2102  # (884 + 3320) / 2
    back = lerobot.export(cfg)
    for name, want in SO101_LEROBOT.items():
        got = back[name]
        assert {k: got[k] for k in ("id", "drive_mode", "homing_offset")} == {
            k: want[k] for k in ("id", "drive_mode", "homing_offset")}
        assert abs(got["range_min"] - want["range_min"]) <= 1, name
        assert abs(got["range_max"] - want["range_max"]) <= 1, name


def test_lerobot_angles_agree_with_lerobot_degrees(so101_file: Path, tmp_path: Path) -> None:
    cfg = config.load(so101_file)
    results, _ = lerobot.to_results(cfg, lerobot.parse(SO101_LEROBOT))
    for name, e in SO101_LEROBOT.items():
        r = results[name]
        mid = (e["range_min"] + e["range_max"]) / 2
        for present in (e["range_min"], 2048, e["range_max"]):
            lerobot_deg = (present - mid) * 360 / 4095  # LeRobot's DEGREES normalisation
            if e["drive_mode"]:
                lerobot_deg = -lerobot_deg  # its software flip (Feetech apply_drive_mode)
            assert math.isclose(r.angle_deg(present), lerobot_deg, abs_tol=0.1), name


def test_lerobot_file_errors(so101_file: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"shoulder_pan": {"id": 1, "drive_mode": 0}}))
    r = runner.invoke(app, ["--config", str(so101_file), "calibrate", "--import-lerobot",
                            str(bad), "--yes"])
    assert r.exit_code == 7 and "missing homing_offset, range_min, range_max" in r.output
    wrong_id = dict(SO101_LEROBOT)
    wrong_id["elbow_flex"] = {**SO101_LEROBOT["elbow_flex"], "id": 9}
    bad.write_text(json.dumps(wrong_id))
    r = runner.invoke(app, ["--config", str(so101_file), "calibrate", "--import-lerobot",
                            str(bad), "--yes"])
    assert r.exit_code == 7 and "has id 9" in r.output


def test_demo_arm_cannot_be_overwritten(tmp_path: Path) -> None:
    r = runner.invoke(app, ["calibrate"], env={"ARMCTL_CONFIG": ""})
    assert r.exit_code == 7 and "--output" in r.output


def test_lerobot_import_then_zero_only_records_the_zero_pose(so101_segments_file: Path,
                                                             tmp_path: Path) -> None:
    """The import keeps the arm marked as needing calibration (LeRobot's zero is mid-range, not
    the zero pose); --zero-only then records the pose and keeps ranges and directions in ticks."""
    so101_file = so101_segments_file  # segments: LeRobot's zero is not the zero pose there
    from armctl.calibration.flow import Calibration
    from tests.support.calibration import ScriptedOperator, open_sim

    src = tmp_path / "follower.json"
    src.write_text(json.dumps(SO101_LEROBOT, indent=4))
    so101_file.write_text(so101_file.read_text().replace("open_deg = 80", "open_deg = 60"))
    r = runner.invoke(app, ["--config", str(so101_file), "calibrate", "--import-lerobot",
                            str(src), "--yes"])
    assert r.exit_code == 0, r.output
    assert "--zero-only" in r.output
    imported = config.load(so101_file)
    assert imported.needs_calibration

    def ticks_range(j: config.JointConfig) -> tuple[int, int]:
        a = j.zero_ticks + j.direction * j.min_rad * 4096 / (2 * math.pi)
        b = j.zero_ticks + j.direction * j.max_rad * 4096 / (2 * math.pi)
        return round(min(a, b)), round(max(a, b))

    cfg, bus = open_sim(so101_file)
    try:
        # the hand puts every joint a little off the imported (mid-range) zero: that is the pose
        wire = bus.sim
        for j in cfg.joints:  # from the imported zero (the sim starts at the rest pose)
            wire.servos[j.servo_id].set("present_position", j.zero_ticks)
        offsets = {j.servo_id: 100 + 10 * j.servo_id for j in cfg.joints}
        op = ScriptedOperator(bus, waits=[[offsets]], answers=[True])
        out = Calibration(cfg, bus, op, source_text=so101_file.read_text(), output=so101_file,
                          zero_only=True).run()
        assert out.saved
        present = bus.read_positions([j.servo_id for j in cfg.joints])
    finally:
        bus.close()
    assert len(op.prompts) == 1 and "Step 1/1" in op.prompts[0]
    done = config.load(so101_file)
    assert not done.needs_calibration
    for j_old, j_new in zip(imported.joints, done.joints, strict=True):
        assert abs(j_new.zero_ticks - present[j_new.servo_id]) <= 1
        assert j_new.direction == j_old.direction
        lo_old, hi_old = ticks_range(j_old)
        lo_new, hi_new = ticks_range(j_new)
        assert abs(lo_new - lo_old) <= 1 and abs(hi_new - hi_old) <= 1, j_new.name
    assert wire is not None
