"""Issue 19: grasps are bounded in time and refused below a force that can do them.

``gripper close --force 1`` on an open gripper still ran after 45 s, and at 1e-9 it never ended:
a force-limited servo also closes at most that fraction of its no-load speed. And on the
physical simulation a very low force reported "caught" at 100 % open with nothing between the
jaws (the jaw, too weak to move, read as blocked). Now the force must close the whole travel in
``MAX_CLOSE_S`` (``min_force``), less is refused before anything is written, and every grasp
ends within the time its travel takes at its speed.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from armctl.arm.core import Arm
from armctl.arm.grasp import (
    DEADLINE_SLACK,
    FINISH_S,
    MAX_CLOSE_S,
    MIN_FORCE_PCT,
    SETTLE_S,
    close_time,
    min_force,
)
from armctl.cli.main import app
from armctl.clock import VirtualClock
from armctl.errors import ConfigError, UsageError
from tests.support.teleop import demo_text, so101

runner = CliRunner()
DEMO = str(Path(__file__).resolve().parents[2] / "armctl" / "data" / "demo-so101.toml")
# the demo SO-101's gripper: an STS3215 (45 rev/min unloaded) over 80 deg: at f % of stall
# torque it closes at most 0.5 f/100 of 45 rev/min, so 10 s for 80 deg needs 5.93 %: 6
LEAST = 6.0


def non_reads(bus: Any) -> list[str]:
    """The instructions on the wire that change something (not a read, a sync read or a
    ping)."""
    return [i.instruction for i in bus.sim.instructions()
            if i.instruction not in ("read", "sync_read", "ping")]


def test_the_least_force_follows_from_the_travel_and_the_servo() -> None:
    with Arm.from_config(so101(), clock=VirtualClock()) as arm:
        assert min_force(arm, "torque_limit") == LEAST
        assert close_time(arm, "torque_limit", LEAST) <= MAX_CLOSE_S
        assert close_time(arm, "torque_limit", LEAST - 0.1) > MAX_CLOSE_S
        assert min_force(arm, "goal_current") == MIN_FORCE_PCT  # a current limit: no speed cap


@pytest.mark.parametrize("force", ["1e-9", "0.01", "1", "5.9"])
def test_a_force_too_weak_to_close_is_refused_at_once(force: str,
                                                      captured_buses: list[Any]) -> None:
    t0 = time.monotonic()
    res = runner.invoke(app, ["--config", DEMO, "--dry-run", "gripper", "close", "--force",
                              force])
    assert time.monotonic() - t0 < 30  # was: still running after 45 s, or never ending
    assert res.exit_code == 2, res.output  # a bad --force, as 0 or 101 is
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("armctl: error: --force") and "too weak" in last
    assert f"at least {LEAST:g} %" in last and "Traceback" not in res.output
    assert non_reads(captured_buses[-1]) == []  # nothing written: no torque, no goal


def test_a_configured_force_too_weak_is_a_config_error(tmp_path: Path) -> None:
    cfg = tmp_path / "arm.toml"
    cfg.write_text(demo_text() + "\n[gripper]\nforce_pct = 2\n")
    res = runner.invoke(app, ["--config", str(cfg), "--dry-run", "gripper", "close"])
    assert res.exit_code == 3, res.output
    assert "gripper.force_pct" in res.stderr and "too weak" in res.stderr


def test_a_closing_speed_too_slow_for_the_travel_is_a_config_error() -> None:
    with Arm.from_config(so101("[gripper]\nspeed_deg_s = 2\n"), clock=VirtualClock()) as arm:
        arm.gripper(1.0)
        arm.bus.sim.clear_trace()
        with pytest.raises(ConfigError, match=r"speed_deg_s = 2 closes .* in 40 s"):
            arm.grasp(force=30)
        assert non_reads(arm.bus) == []


@given(force=st.floats(LEAST, 100), opening=st.floats(0.0, 1.0))
@settings(max_examples=25, deadline=None)
def test_every_grasp_ends_within_its_travel_time(force: float, opening: float) -> None:
    """On the emulated bus (nothing to catch), from any opening, at any accepted force: the
    grasp is over by the time its travel takes at its speed (virtual time) plus the finish."""
    with Arm.from_config(so101(), clock=VirtualClock()) as arm:
        arm.gripper(opening)
        t0 = arm.clock.now()
        result = arm.grasp(force=force)
        took = arm.clock.now() - t0
        bound = (DEADLINE_SLACK * close_time(arm, "torque_limit", force) + FINISH_S
                 + DEADLINE_SLACK + SETTLE_S)
        assert took <= bound
        assert not result.caught and result.opening < 0.05


def test_the_api_refuses_a_weak_force_as_a_usage_error() -> None:
    with Arm.from_config(so101(), clock=VirtualClock()) as arm:
        arm.gripper(1.0)
        arm.bus.sim.clear_trace()
        for force in (1e-9, 1.0, 5.0):
            with pytest.raises(UsageError, match="too weak"):
                arm.grasp(force=force)
        assert non_reads(arm.bus) == []


# ---------------------------------------------------------------- the physical simulation



def physical_arm(object_mm: float) -> tuple[Any, Any]:
    from armctl.physics import available

    if not available():
        pytest.skip("needs armctl[physics] (MuJoCo)")
    from armctl.physics.mjcf import SceneOptions
    from armctl.physics.world import attach
    from tests.physics.conftest import so101_config

    cfg = so101_config()
    arm = Arm.from_config(cfg, dry_run=True)
    world = attach(cfg, arm.bus, options=SceneOptions(object_mm=object_mm))
    return arm, world


@pytest.mark.parametrize("force", [LEAST, 8.0, 15.0, 60.0])
def test_nothing_between_the_jaws_is_never_caught(force: float) -> None:
    """The wrong state: at low force the jaw, barely moving, read as blocked at 100 % open."""
    arm, _ = physical_arm(0.0)
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.gripper(1.0)
        result = arm.grasp(force=force)
        assert not result.caught and result.opening < 0.05


def test_the_least_force_still_catches_an_object() -> None:
    from armctl.physics.mjcf import jaw_angle_at_contact

    arm, _ = physical_arm(30.0)
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.gripper(1.0)
        result = arm.grasp(force=LEAST)
        assert result.caught
        assert math.degrees(result.angle) == pytest.approx(
            math.degrees(jaw_angle_at_contact(30)), abs=1.5)
