"""No motion on an arm that is not calibrated: a config marked ``needs_calibration = true``
refuses every moving command (exit 7, one line naming the command that calibrates it) and changes
nothing on the bus; reading still works; ``--allow-uncalibrated`` overrides it and says so on
every run; ``calibrate --check`` says it is not calibrated; calibration asks before torque off."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from armctl.arm.core import Arm
from armctl.config import loader as config
from armctl.errors import CalibrationError
from tests.support.trust import SO101, error_lines, run, sim_copy, writes

MOVING = [
    ("move-to-xy", "200", "0", "--z", "100"),  # a line the real arm makes from its rest
    ("move-joints", "shoulder_pan=10"),
    ("jog", "shoulder_pan", "5"),
    ("home",),
    ("gripper", "open"),
]


@pytest.fixture
def uncal(tmp_path: Path) -> Path:
    """The shipped SO-101 config (needs_calibration = true) on the simulated bus."""
    p = sim_copy(tmp_path, SO101)
    assert config.load(p).needs_calibration
    return p


@pytest.mark.parametrize("cmd", MOVING, ids=lambda c: c[0])
def test_every_moving_command_is_refused(uncal: Path, cmd: tuple[str, ...],
                                         captured_buses: list[Any]) -> None:
    res = run("--config", str(uncal), *cmd)
    assert res.exit_code == 7, res.output
    (line,) = error_lines(res)
    assert "not calibrated" in line and f"armctl --config {uncal} calibrate" in line
    assert "Traceback" not in res.output
    for bus in captured_buses:
        assert writes(bus) == [], "something was written to the bus"


def test_interactive_jog_is_refused_before_any_key(uncal: Path,
                                                   captured_buses: list[Any]) -> None:
    res = run("--config", str(uncal), "jog", "shoulder_pan", input="+++q")
    assert res.exit_code == 7, res.output
    for bus in captured_buses:
        assert writes(bus) == []


@pytest.mark.parametrize("cmd", [("pose",), ("status",), ("scan",)], ids=lambda c: c[0])
def test_reading_still_works(uncal: Path, cmd: tuple[str, ...],
                             captured_buses: list[Any]) -> None:
    res = run("--config", str(uncal), *cmd)
    assert res.exit_code == 0, res.output
    for bus in captured_buses:
        assert writes(bus) == []


@pytest.mark.parametrize("cmd", MOVING, ids=lambda c: c[0])
def test_override_moves_and_says_so(uncal: Path, cmd: tuple[str, ...],
                                    captured_buses: list[Any]) -> None:
    res = run("--config", str(uncal), "--allow-uncalibrated", *cmd)
    assert res.exit_code == 0, res.output
    assert "warning: --allow-uncalibrated" in res.stderr
    assert "arrived" in res.stdout
    if cmd[0] != "home":  # the simulated arm starts at its rest pose: home is already there
        assert any(bus.sim.goal_writes() for bus in captured_buses)


def test_override_warns_on_every_run_even_reading(uncal: Path) -> None:
    for _ in range(2):
        res = run("--config", str(uncal), "--allow-uncalibrated", "pose")
        assert res.exit_code == 0 and "warning: --allow-uncalibrated" in res.stderr


def test_dry_run_preview_is_not_gated() -> None:
    res = run("--config", str(SO101), "--dry-run", "move-to-xy", "200", "0", "--z", "100")
    assert res.exit_code == 0, res.output


def test_library_refuses_too(uncal: Path) -> None:
    with Arm.from_config(uncal) as arm:
        plan = arm.plan_move_joints({"shoulder_pan": 0.1})
        with pytest.raises(CalibrationError) as ei:
            arm.execute(plan)
        assert ei.value.exit_code == 7
        assert writes(arm.bus) == []
        arm.allow_uncalibrated = True
        assert arm.execute(plan).arrived


def test_calibrated_config_moves_without_override(tmp_path: Path) -> None:
    p = sim_copy(tmp_path, SO101, ("needs_calibration = true", "needs_calibration = false"))
    res = run("--config", str(p), "jog", "shoulder_pan", "5")
    assert res.exit_code == 0, res.output


def test_calibrate_check_says_not_calibrated(uncal: Path) -> None:
    res = run("--config", str(uncal), "calibrate", "--check")
    assert res.exit_code == 7, res.output
    assert "NOT CALIBRATED" in res.stdout
    (line,) = error_lines(res)
    assert "not calibrated" in line and "calibrate" in line
    lines = run("--config", str(uncal), "--json", "calibrate", "--check").stdout.splitlines()
    data = json.loads(lines[0])  # the report, then the error object (one document a line)
    assert data["ok"] is False and data["calibrated"] is False
    assert json.loads(lines[-1])["exit_code"] == 7


def test_calibration_asks_before_torque_goes_off(uncal: Path) -> None:
    """At the "support the arm" prompt torque is still on where it was on, and no torque write
    has reached the wire; after Enter it goes off."""
    from armctl.arm.connect import make_bus
    from armctl.calibration.flow import SUPPORT, Calibration

    cfg = config.load(uncal)
    bus = make_bus(cfg, simulate=True)
    seen: dict[str, Any] = {}

    class Op:
        def say(self, text: str) -> None:
            seen.setdefault("said", []).append(text)

        def confirm(self, question: str) -> bool:
            return False

        def wait_for_enter(self, prompt: str, sample: Any) -> None:
            if prompt.endswith(SUPPORT):
                seen["torque_at_prompt"] = bus.sim.servos[3].get("torque_enable")
                seen["writes_at_prompt"] = len(writes(bus))
                seen["said_before"] = list(seen.get("said", []))
                sample()
                return
            seen["torque_after"] = bus.sim.servos[3].get("torque_enable")
            raise KeyboardInterrupt  # stop here: the test is about the order only

    with bus:
        bus.set_torque([3], True)
        bus.sim.clear_trace()
        with pytest.raises(KeyboardInterrupt):
            Calibration(cfg, bus, Op(), source_text=uncal.read_text(), output=uncal).run()
    assert seen["torque_at_prompt"] == 1 and seen["writes_at_prompt"] == 0
    assert not any("OFF" in s and "now" in s for s in seen["said_before"])
    assert seen["torque_after"] == 0
