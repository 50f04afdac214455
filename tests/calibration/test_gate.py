"""The calibration gate's one home (``armctl.calibration.gate``): what it refuses, in whose words,
and the override only the CLI spells (``--allow-uncalibrated``, added where it reports)."""

from __future__ import annotations

from pathlib import Path

import pytest

from armctl.calibration.gate import OVERRIDE, calibrate_command, require_calibrated
from armctl.cli.app import in_cli_words
from armctl.config import loader as config
from armctl.errors import CalibrationError
from tests.support.trust import SO101, error_lines, run, sim_copy


@pytest.fixture
def uncal(tmp_path: Path) -> config.ArmConfig:
    cfg = config.load(sim_copy(tmp_path, SO101))
    assert cfg.needs_calibration
    return cfg


def test_the_gate_refuses_in_library_words_and_names_the_override(
        uncal: config.ArmConfig) -> None:
    with pytest.raises(CalibrationError) as exc:
        require_calibrated(uncal, "refusing to move it")
    err = exc.value
    assert err.exit_code == 7 and err.override == OVERRIDE == "allow_uncalibrated"
    assert err.message.startswith(f"{uncal.name} is not calibrated")
    assert err.message.endswith("refusing to move it")
    assert err.hint == f"calibrate it first: {calibrate_command(uncal)}"
    assert "--allow-uncalibrated" not in str(err)  # the library names no CLI option
    assert in_cli_words(err) == f"{err} (or --allow-uncalibrated, if you know what you do)"


def test_a_pass_or_a_calibrated_arm_goes_through(uncal: config.ArmConfig, tmp_path: Path
                                                 ) -> None:
    require_calibrated(uncal, "x", allowed=True)  # a dry run, or allow_uncalibrated
    ok = config.load(sim_copy(tmp_path, SO101, ("needs_calibration = true",
                                                "needs_calibration = false")))
    require_calibrated(ok, "x")


def test_no_override_means_the_cli_offers_none(uncal: config.ArmConfig) -> None:
    with pytest.raises(CalibrationError) as exc:
        require_calibrated(uncal, "teleop mirrors calibrated angles only", role="leader",
                           overridable=False)
    assert exc.value.override is None
    assert exc.value.message.startswith(f"the leader arm {uncal.name!r} is not calibrated")
    assert in_cli_words(exc.value) == str(exc.value)


def test_the_cli_adds_its_option_to_a_refused_move_only(tmp_path: Path) -> None:
    p = sim_copy(tmp_path, SO101)
    (line,) = error_lines(run("--config", str(p), "home"))
    assert line.endswith("(or --allow-uncalibrated, if you know what you do)")
    res = run("--config", str(p), "calibrate", "--check")  # no pass exists: none offered
    assert res.exit_code == 7
    (line,) = error_lines(res)
    assert "not calibrated" in line and "--allow-uncalibrated" not in line
