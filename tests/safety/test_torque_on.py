"""``armctl torque on`` after the arm was moved by hand must hold it where it is: a servo drives to
its old goal register when torque comes on, so the goal must be the present position first. Read
from the simulated wire: the goal register at the moment torque comes on, and the horn after."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

import armctl.arm.connect as connect
from armctl.cli.main import app
from armctl.config import loader as config

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = [ROOT / "config" / "planar-2link.toml", ROOT / "config" / "planar-3link.toml"]
runner = CliRunner()


@pytest.fixture
def shared_bus(monkeypatch: pytest.MonkeyPatch) -> Any:
    """One simulated bus for several CLI runs, as one real arm is for several commands."""
    made: dict[str, Any] = {}
    real = connect.make_bus

    def once(cfg: Any, **kw: Any) -> Any:
        if "bus" not in made:
            made["bus"] = real(cfg, **kw)
        return made["bus"]

    monkeypatch.setattr(connect, "make_bus", once)
    return made


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_torque_on_after_a_hand_move_holds_in_place(cfg_path: Path, shared_bus: Any) -> None:
    base = ["--config", str(cfg_path), "--dry-run"]
    assert runner.invoke(app, [*base, "jog", "shoulder", "20"]).exit_code == 0
    assert runner.invoke(app, [*base, "torque", "off"]).exit_code == 0
    wire = shared_bus["bus"].sim
    wire.servos[1].turn_by_hand(-600)  # someone moves the limp arm
    before = wire.servos[1].get("present_position")
    res = runner.invoke(app, [*base, "torque", "on"])
    assert res.exit_code == 0, res.output
    wire.clock.advance(2.0)
    assert abs(wire.servos[1].get("present_position") - before) <= 1  # it did not move back
    assert wire.servos[1].get("torque_enable") == 1
    assert abs(wire.servos[1].get("goal_position") - before) <= 1


def test_torque_on_refuses_a_joint_resting_out_of_range(shared_bus: Any) -> None:
    base = ["--config", str(CONFIGS[0]), "--dry-run"]
    assert runner.invoke(app, [*base, "torque", "off"]).exit_code == 0
    wire = shared_bus["bus"].sim
    cfg = config.load(CONFIGS[0])
    assert cfg.joint("shoulder").max_rad < 1.6
    wire.servos[1].turn_by_hand(1200)  # ~105 deg: past the shoulder's 90 deg
    wire.clear_trace()
    res = runner.invoke(app, [*base, "torque", "on"])
    assert res.exit_code != 0 and "outside its range" in res.stderr
    assert not [p for p in wire.instructions() if p.instruction in ("write", "sync_write")]
