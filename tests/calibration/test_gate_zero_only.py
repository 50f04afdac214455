"""The calibration gate: ``calibrate --zero-only`` keeps the config's ranges, so over a nominal
(never recorded, never imported) config it must not clear ``needs_calibration``: it is refused
before anything is switched, and the file stays as it was."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from armctl.calibration.check import ranges_known
from armctl.calibration.flow import Calibration
from armctl.cli.main import app
from armctl.config import loader as config
from armctl.errors import CalibrationError
from tests.support.calibration import ScriptedOperator, open_sim

runner = CliRunner()


def test_zero_only_on_a_nominal_config_is_refused_and_writes_nothing(so101_file: Path) -> None:
    before = so101_file.read_bytes()
    r = runner.invoke(app, ["--config", str(so101_file), "calibrate", "--zero-only", "--yes"],
                      input="\n" * 10)
    assert r.exit_code == 7, r.output
    assert "nominal placeholders" in r.output and "calibrate" in r.output
    assert so101_file.read_bytes() == before
    assert config.load(so101_file).needs_calibration


def test_the_refusal_comes_before_any_torque_write(so101_file: Path) -> None:
    cfg, bus = open_sim(so101_file)
    try:
        op = ScriptedOperator(bus, waits=[[]], answers=[True])
        with pytest.raises(CalibrationError, match="nominal placeholders"):
            Calibration(cfg, bus, op, source_text=so101_file.read_text(), output=so101_file,
                        zero_only=True).run()
        writes = [p for p in bus.sim.instructions() if p.instruction == "write"]
    finally:
        bus.close()
    assert writes == [] and op.prompts == []


def test_ranges_known_after_an_import_even_with_a_zero_offset(so101_file: Path,
                                                              tmp_path: Path) -> None:
    """An import writes every joint's homing offset, 0 included: that is how a later
    --zero-only knows the ranges are the arm's (and may clear the gate)."""
    assert not ranges_known(config.load(so101_file))
    cfg = config.load(so101_file)
    lerobot = {}
    for j in cfg.joints:
        lerobot[j.name] = {"id": j.servo_id, "drive_mode": 0, "homing_offset": 0,
                           "range_min": 1000, "range_max": 3000}
    src = tmp_path / "cal.json"
    src.write_text(json.dumps(lerobot))
    r = runner.invoke(app, ["--config", str(so101_file), "calibrate", "--import-lerobot",
                            str(src), "--yes"])
    assert r.exit_code == 0, r.output
    imported = config.load(so101_file)
    assert imported.needs_calibration and ranges_known(imported)
    assert all(j.homing_offset == 0 for j in imported.joints)
