"""LeRobot import on a typical SO-101 follower calibration, first time, gripper included; then
``--zero-only``, which refuses to run over a homing-offset mismatch that ``--check`` reports; and
warnings that name the command fixing the state they describe.

The fixture is the shape LeRobot writes (``~/.cache/huggingface/lerobot/calibration/robots/
so101_follower/<id>.json``): per motor ``id``, ``drive_mode``, ``homing_offset``, ``range_min``,
``range_max``, with values as a real follower arm records them (the gripper's range about 140
degrees, nowhere near the shipped config's ``open_deg = 80`` around its old zero).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from armctl.arm.connect import make_bus
from armctl.cli.main import app
from armctl.config import loader as config
from tests.support.cli import capture_bus

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()

FOLLOWER = {
    "shoulder_pan": {"id": 1, "drive_mode": 0, "homing_offset": -1365, "range_min": 746,
                     "range_max": 3477},
    "shoulder_lift": {"id": 2, "drive_mode": 0, "homing_offset": -1200, "range_min": 822,
                      "range_max": 3211},
    "elbow_flex": {"id": 3, "drive_mode": 0, "homing_offset": -986, "range_min": 901,
                   "range_max": 3110},
    "wrist_flex": {"id": 4, "drive_mode": 0, "homing_offset": -1696, "range_min": 849,
                   "range_max": 3216},
    "wrist_roll": {"id": 5, "drive_mode": 0, "homing_offset": -375, "range_min": 135,
                   "range_max": 3984},
    "gripper": {"id": 6, "drive_mode": 0, "homing_offset": 1871, "range_min": 1975,
                "range_max": 3565},
}
WRITES = ("write", "reg_write", "sync_write", "action")


@pytest.fixture
def so101(tmp_path: Path) -> Path:
    """The shipped SO-101 config, unchanged but for the simulated bus."""
    text = (ROOT / "config" / "so101.toml").read_text(encoding="utf-8")
    text = text.replace('backend = "feetech"', 'backend = "sim"\nfamily = "feetech"', 1)
    path = tmp_path / "so101.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture
def follower(tmp_path: Path) -> Path:
    path = tmp_path / "my_follower.json"
    path.write_text(json.dumps(FOLLOWER, indent=4), encoding="utf-8")
    return path


def do_import(cfg: Path, src: Path) -> Any:
    return runner.invoke(app, ["--config", str(cfg), "calibrate", "--import-lerobot", str(src),
                               "--yes"])


def test_import_works_first_time_gripper_included(so101: Path, follower: Path) -> None:
    res = do_import(so101, follower)
    assert res.exit_code == 0, res.output
    cfg = config.load(so101)
    g = cfg.joint("gripper")
    lo, hi = math.degrees(g.min_rad), math.degrees(g.max_rad)
    assert g.open_rad is not None and g.closed_rad is not None
    opened, closed = math.degrees(g.open_rad), math.degrees(g.closed_rad)
    # LeRobot's 0 (closed) is range_min, its 100 (open) range_max: the ends, a degree inside
    tick_deg = 360 / 4096
    assert math.isclose(closed, (1975 - g.zero_ticks) * tick_deg + 1, abs_tol=0.03)
    assert math.isclose(opened, (3565 - g.zero_ticks) * tick_deg - 1, abs_tol=0.03)
    assert lo < closed < opened < hi
    assert "gripper: open_deg 80 -> 68.87" in res.stdout  # shown before saving
    assert cfg.needs_calibration  # LeRobot's zero is not the config's zero pose
    assert f"armctl --config {so101} calibrate --zero-only" in res.stdout


def test_import_then_zero_only_then_the_gripper_opens(so101: Path, follower: Path) -> None:
    assert do_import(so101, follower).exit_code == 0
    # Enter twice: "support the arm" before torque goes off, then the zero pose
    res = runner.invoke(app, ["--config", str(so101), "calibrate", "--zero-only", "--yes"],
                        input="\n\n")
    assert res.exit_code == 0, res.output
    cfg = config.load(so101)
    assert not cfg.needs_calibration
    g = cfg.joint("gripper")
    assert g.open_rad is not None
    res = runner.invoke(app, ["--config", str(so101), "--json", "gripper", "open"])
    assert res.exit_code == 0, res.output
    final = json.loads(res.stdout.strip().splitlines()[-1])["final_deg"]["gripper"]
    assert abs(final - math.degrees(g.open_rad)) < 1.0


def test_zero_only_refuses_a_homing_offset_mismatch_that_check_reports(
        so101: Path, follower: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert do_import(so101, follower).exit_code == 0
    before = so101.read_bytes()

    def rehomed(bus: Any) -> None:  # the elbow's servo was re-homed since LeRobot calibrated
        bus.sim.servos[3].set("homing_offset", 0)

    buses = capture_bus(monkeypatch, rehomed)
    res = runner.invoke(app, ["--config", str(so101), "calibrate", "--check"])
    assert res.exit_code == 7
    assert "homing offset is 0, the config was calibrated with -986" in res.stdout
    assert f"armctl --config {so101} calibrate" in res.stderr  # the command that fixes it
    res = runner.invoke(app, ["--config", str(so101), "calibrate", "--zero-only", "--yes"],
                        input="\n")
    assert res.exit_code == 7, res.output
    line = [ln for ln in res.stderr.splitlines() if ln.startswith("armctl: error:")]
    assert len(line) == 1
    assert "servo 3 (elbow_flex) has homing offset 0" in line[0] and "-986" in line[0]
    assert line[0].endswith(f"calibrate fully: armctl --config {so101} calibrate")
    assert so101.read_bytes() == before
    # refused before anything was switched: no write of any kind reached the servos
    assert not [i for i in buses[1].sim.instructions() if i.instruction in WRITES]


def test_warnings_name_the_command_that_fixes_the_state(so101: Path, follower: Path) -> None:
    # segments, not the URDF: on the URDF LeRobot's zero is the zero pose (and the import
    # keeps each range inside the URDF's limits, no longer mid-range)
    from tests.support.calibration import so101_segments

    so101.write_text(so101_segments(so101.read_text(encoding="utf-8")), encoding="utf-8")
    real = so101.parent / "real.toml"
    # the shipped config (real hardware, needs calibration): a full calibration fixes it
    real.write_text((ROOT / "config" / "so101.toml").read_text(encoding="utf-8"))
    res = runner.invoke(app, ["--config", str(real), "--port", "/dev/armctl-none", "pose"])
    # with the port given, so that the command works as printed
    assert (f"needing calibration (run armctl --config {real} --port /dev/armctl-none "
            "calibrate)") in res.stderr
    # imported from LeRobot: only the zero pose is missing
    assert do_import(so101, follower).exit_code == 0
    real.write_text(so101.read_text(encoding="utf-8").replace(
        'backend = "sim"\nfamily = "feetech"', 'backend = "feetech"', 1))
    res = runner.invoke(app, ["--config", str(real), "--port", "/dev/armctl-none", "pose"])
    assert (f"needing calibration (run armctl --config {real} --port /dev/armctl-none "
            "calibrate --zero-only)") in res.stderr


def test_import_notes_name_the_command_for_what_was_left_out(so101: Path,
                                                            tmp_path: Path) -> None:
    partial = {k: v for k, v in FOLLOWER.items() if k != "wrist_roll"}
    src = tmp_path / "partial.json"
    src.write_text(json.dumps(partial))
    res = do_import(so101, src)
    assert res.exit_code == 0, res.output
    assert "wrist_roll: not in the LeRobot file; left as it was (`armctl calibrate --joint " \
        "wrist_roll` calibrates it)" in res.stdout


class _InterruptedOperator:
    """A person who, at the first prompt, pulls servo 2's cable (it stops answering) and presses
    Ctrl-C: the flow must then say how to put the torque it could not restore back on."""

    def __init__(self, bus: Any) -> None:
        self.bus = bus
        self.said: list[str] = []

    def say(self, text: str) -> None:
        self.said.append(text)

    def confirm(self, question: str) -> bool:  # pragma: no cover - not reached
        return False

    def wait_for_enter(self, prompt: str, sample: Any) -> None:
        self.bus.sim.faults.mute(2)
        raise KeyboardInterrupt


def test_a_torque_that_could_not_be_restored_names_the_command(so101: Path) -> None:
    from armctl.calibration.flow import Calibration

    cfg = config.load(so101)
    bus = make_bus(cfg, simulate=True)
    with bus:
        bus.set_torque([2], True)  # shoulder_lift was holding when calibration started
        op = _InterruptedOperator(bus)
        with pytest.raises(KeyboardInterrupt):
            Calibration(cfg, bus, op, source_text=so101.read_text(), output=so101).run()
    warning = [s for s in op.said if s.startswith("WARNING")]
    assert len(warning) == 1
    assert warning[0].endswith(f"it is limp: armctl --config {so101} torque on shoulder_lift")
