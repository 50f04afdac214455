"""Issue 19: ``[physics] supply_v`` is bounded at load by the servo models' operating range.

``supply_v = 0.001`` was accepted and then every physics move failed with a voltage fault (exit
6). Now a supply outside every servo model's range (``voltage_min`` .. ``voltage_max`` of its
control table, the bottom raised by ``SUPPLY_HEADROOM`` for the sag) is a config error (exit 3)
naming the key, before anything runs.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from armctl.bus.models import model_by_name
from armctl.cli.main import app
from armctl.config.loader import loads
from armctl.config.physics import SUPPLY_HEADROOM
from armctl.errors import ConfigError
from tests.support.teleop import demo_text

runner = CliRunner()
STS = model_by_name("sts3215")
LO = round(STS.voltage_min * (1 + SUPPLY_HEADROOM), 2)  # type: ignore[operator]
HI = STS.voltage_max


def config(volts: str) -> str:
    return demo_text() + f"\n[physics]\nsupply_v = {volts}\n"


@pytest.mark.parametrize("volts", ["0.001", "1", "4.0", "4.2", "14.5", "30"])
def test_an_implausible_supply_is_a_config_error(tmp_path: Path, volts: str,
                                                 captured_buses: list[Any]) -> None:
    p = tmp_path / "arm.toml"
    p.write_text(config(volts))
    res = runner.invoke(app, ["--config", str(p), "--dry-run", "home"])
    assert res.exit_code == 3, res.output
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("armctl: error:") and "physics.supply_v" in last
    assert "sts3215" in last and f"{LO:g}..{HI:g} V" in last and "Traceback" not in res.output
    assert captured_buses == []


@given(st.floats(0.0, 30.0))
@settings(max_examples=80, deadline=None)
def test_only_supplies_in_the_range_load(volts: float) -> None:
    text = config(repr(volts))
    if volts <= 0:
        with pytest.raises(ConfigError):
            loads(text)
        return
    try:
        cfg = loads(text)
    except ConfigError as exc:
        assert exc.key == "physics.supply_v"
        assert not LO <= volts <= HI  # type: ignore[operator]
        return
    assert LO <= volts <= HI  # type: ignore[operator]
    assert cfg.physics.supply_v == volts


def test_the_range_s_bottom_moves_on_the_physical_simulation() -> None:
    """What the headroom is for: at the lowest accepted supply a move arrives (at the models'
    bare minimum, 4.0 V, the sag under load tripped the firmware's cut-off: exit 6)."""
    from armctl.physics import available

    if not available():
        pytest.skip("needs armctl[physics] (MuJoCo)")
    from armctl.arm.core import Arm
    from armctl.physics.world import attach_configured
    from tests.physics.conftest import so101_text

    cfg = loads(so101_text() + f"\n[physics]\nsupply_v = {LO}\n")
    arm = Arm.from_config(cfg, dry_run=True)
    arm.physics = attach_configured(cfg, arm.bus)
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.clock.sleep(0.5)
        result = arm.move_joints({"shoulder_lift": math.radians(20),
                                  "elbow_flex": math.radians(-30)})
        assert result.arrived
