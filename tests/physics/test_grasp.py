"""Grasping on the physical simulation: contact, a bounded hold, and the servo's temperature."""

from __future__ import annotations

import math

import pytest

from armctl.bus.models import model_by_name
from tests.physics.conftest import (
    ROOT,
    SO101,
    deg,
    overload_protection_off,
    so101_config,
    so101_file,
)

WARN_C = model_by_name("sts3215").watch["temperature_warn_c"]
TEN_MINUTES = 600.0


def _opened(arm) -> None:
    arm.gripper(1.0)


def _torque_limit_writes(arm) -> list[tuple[float, int]]:
    out = []
    for inst in arm.bus.sim.instructions():
        if inst.instruction == "write":
            for sid, regs in inst.registers.items():
                if sid == 6 and "torque_limit" in regs:
                    out.append((inst.time, regs["torque_limit"]))
    return out


def test_a_30mm_object_is_caught_at_contact_and_held_at_the_set_force(so101) -> None:
    from armctl.physics.mjcf import jaw_angle_at_contact

    arm, world = so101
    _opened(arm)
    arm.bus.sim.clear_trace()
    result = arm.grasp(force=30)
    assert result.caught
    # the contact the geometry predicts, within a degree and a half
    assert math.degrees(result.angle) == pytest.approx(
        math.degrees(jaw_angle_at_contact(30)), abs=1.5)
    assert 0.4 < result.opening < 0.55
    # bounded before the jaw moved: the limit write precedes every gripper goal
    limits = _torque_limit_writes(arm)
    assert limits and limits[0][1] == 300
    # (the goals before it only hold the jaw where it is)
    events = []
    for i in arm.bus.sim.instructions():
        regs = i.registers.get(6, {})
        if "torque_limit" in regs:
            events.append("limit")
        elif "goal_position" in regs:
            events.append(regs["goal_position"])
    before = events[: events.index("limit")]
    assert len(set(before)) <= 1
    assert len(set(events[events.index("limit") + 1:])) > 5  # then the jaw closes
    # holding: the load is the set force, and the jaw stays on the object
    assert result.load_pct == pytest.approx(30, abs=3)
    assert world.contact_force() > 1.0
    # a simulated ten-minute hold stays below the warning temperature
    arm.clock.sleep(TEN_MINUTES)
    status = arm.bus.read_status(6)
    assert status.temperature is not None and status.temperature < WARN_C
    assert abs(status.load) == pytest.approx(30, abs=3)
    assert math.degrees(world.angle("gripper")) == pytest.approx(math.degrees(result.angle),
                                                                 abs=1.0)
    assert status.error_flags == ()


def test_the_same_hold_at_full_stall_torque_overheats(so101) -> None:
    """What the bounded force avoids: held at 100 % (with the firmware's overload protection
    off, see ``overload_protection_off``) the servo passes the warning in ten minutes."""
    arm, _world = so101
    _opened(arm)
    overload_protection_off(arm)
    result = arm.grasp(force=100)
    assert result.caught
    arm.clock.sleep(TEN_MINUTES)
    status = arm.bus.read_status(6)
    assert status.temperature is not None and status.temperature > WARN_C
    assert abs(status.load) > 95


def test_the_firmware_overload_protection_drops_a_full_force_hold(so101) -> None:
    """With the STS3215's factory settings a hold at 100 % trips its overload protection after
    Protection Time (2 s) and falls to Protective Torque (20 %): reported on the wire (the
    Status register and every reply's error byte, bit 5), torque still on, the grip weak."""
    arm, _world = so101
    _opened(arm)
    result = arm.grasp(force=100)
    assert result.caught
    arm.clock.sleep(2.5)
    status = arm.bus.read_status(6)
    assert status.error_flags == ("overload",) and status.torque_enabled is True
    assert abs(status.load) == pytest.approx(20, abs=2)
    assert arm.bus.sim.servo(6).get("hardware_error_status") == 32
    arm.clock.sleep(TEN_MINUTES)
    assert arm.bus.read_status(6).temperature < WARN_C  # it no longer heats


def test_a_grasp_of_nothing_closes_fully_at_low_force() -> None:
    from armctl.arm.core import Arm
    from armctl.physics.world import attach

    cfg = so101_config()
    with Arm.from_config(cfg, dry_run=True) as arm:
        attach(cfg, arm.bus)  # no object
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.gripper(1.0)
        arm.bus.sim.clear_trace()
        result = arm.grasp(force=20)
        assert not result.caught
        assert result.opening < 0.02
        assert [v for _, v in _torque_limit_writes(arm)] == [200]
        assert arm.bus.read(6, "torque_limit") == 200
        assert arm.grasp_hold is None


def test_opening_releases_the_force_limit(so101) -> None:
    arm, world = so101
    _opened(arm)
    arm.grasp(force=25)
    assert arm.bus.read(6, "torque_limit") == 250
    arm.gripper(1.0)
    assert arm.bus.read(6, "torque_limit") == 1000
    assert arm.grasp_hold is None
    assert math.degrees(world.angle("gripper")) == pytest.approx(80, abs=2)


def test_a_held_grasp_keeps_its_force_through_an_arm_move(so101) -> None:
    arm, world = so101
    _opened(arm)
    result = arm.grasp(force=30)
    hold = arm.grasp_hold[6]
    arm.bus.sim.clear_trace()
    arm.move_joints({"shoulder_lift": deg(20)})
    gripper_goals = {goals[6] for _, goals in arm.bus.sim.goal_writes() if 6 in goals}
    assert gripper_goals == {hold}
    assert world.contact_force() > 1.0
    assert abs(arm.bus.read_status(6).load) == pytest.approx(result.force_pct, abs=3)


@pytest.mark.parametrize("force", [0, -5, 101, float("nan")])
def test_a_bad_force_is_refused_before_anything_is_written(so101, force: float) -> None:
    from armctl.errors import ConfigError

    arm, _world = so101
    arm.bus.sim.clear_trace()
    with pytest.raises(ConfigError, match=r"^force must be a percentage above 0 and at most "
                       r"100, not .*; e\.g\. force=30 ") as info:
        arm.grasp(force=force)
    assert info.value.params == ("force",)  # the library's word; the CLI says --force
    assert not [i for i in arm.bus.sim.instructions() if i.instruction != "read"]


@pytest.mark.parametrize("force", ["0", "101", "nan"])
def test_cli_a_bad_force_names_the_option(tmp_path, force: str) -> None:
    """The library says ``force``; ``gripper close --force`` says ``--force``, exit 2."""
    from typer.testing import CliRunner

    from armctl.cli.main import app

    cfg = so101_file(tmp_path)
    res = CliRunner().invoke(app, ["--config", cfg, "--dry-run", "--physics", "gripper",
                                   "close", "--force", force])
    assert res.exit_code == 2, res.output
    last = res.output.strip().splitlines()[-1]
    assert last.startswith("armctl: error: --force must be a percentage above 0 and at most "
                           "100, not "), last
    assert "; e.g. --force 30 (the config's [gripper] force_pct is the default)" in last


def test_cli_gripper_close_reports_the_catch(tmp_path) -> None:
    import json

    from typer.testing import CliRunner

    from armctl.cli.main import app

    cfg = so101_file(tmp_path, "[physics]\nobject_mm = 30\n\n[gripper]\nforce_pct = 35")
    runner = CliRunner()
    res = runner.invoke(app, ["--config", str(cfg), "--dry-run", "--physics", "--json",
                              "gripper", "close"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["caught"] is True and data["force_pct"] == 35
    assert 40 < data["opening_pct"] < 55
    res = runner.invoke(app, ["--config", str(cfg), "--dry-run", "--physics", "gripper",
                              "close", "--force", "20"])
    assert res.exit_code == 0
    assert "caught: contact at" in res.stdout and "holding at 20 % of stall" in res.stdout
    res = runner.invoke(app, ["--config", str(cfg), "--dry-run", "gripper", "open",
                              "--force", "20"])
    assert res.exit_code != 0 and "--force applies to `gripper close` only" in res.output


@pytest.mark.kinematic
def test_cli_gripper_open_lifts_a_limit_left_by_an_earlier_grasp(monkeypatch) -> None:
    """The torque limit lives in the servo's RAM: a later `gripper open` (another process)
    must lift it, and does so before the first goal."""
    from typer.testing import CliRunner

    import armctl.arm.connect as connect
    from armctl.cli.main import app

    made = []
    real = connect.make_bus

    def spy(*args, **kwargs):
        bus = real(*args, **kwargs)
        bus.sim.servo(6).set("torque_limit", 300)  # as `gripper close --force 30` left it
        made.append(bus)
        return bus

    monkeypatch.setattr(connect, "make_bus", spy)
    res = CliRunner().invoke(app, ["--config", SO101, "--dry-run", "gripper", "open"])
    assert res.exit_code == 0, res.output
    wire = made[0].sim
    assert wire.servo(6).get("torque_limit") == 1000
    events = []
    for inst in wire.instructions():
        regs = inst.registers.get(6, {})
        if "torque_limit" in regs:
            events.append("limit")
        elif "goal_position" in regs:
            events.append("goal")
    assert events.index("limit") < events.index("goal")


@pytest.mark.parametrize(("mode", "register"), [(3, "goal_pwm"), (5, "goal_current")])
def test_a_dynamixel_gripper_grasps_with_goal_pwm_or_goal_current(mode: int, register: str
                                                                  ) -> None:
    """The Koch's XL330 gripper: position mode bounds the force with the goal PWM,
    current-based position mode (5) with the goal current; both stop at the same contact."""
    from armctl.arm.core import Arm
    from armctl.config.loader import load
    from armctl.physics.mjcf import SceneOptions, jaw_angle_at_contact
    from armctl.physics.world import attach

    cfg = load(str(ROOT / "config" / "koch.toml"))
    with Arm.from_config(cfg, dry_run=True) as arm:
        if mode == 5:
            arm.bus.sim.servo(6).set("operating_mode", 5)
        world = attach(cfg, arm.bus, options=SceneOptions(object_mm=30))
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        result = arm.grasp(force=40)
        assert result.caught and result.limit == register
        assert math.degrees(result.angle) == pytest.approx(
            math.degrees(jaw_angle_at_contact(30)), abs=1.5)
        arm.clock.sleep(2.0)
        held = abs(world.torque("gripper")) / world.stall_torque("gripper")
        assert held == pytest.approx(0.40, abs=0.03)
        assert world.voltage != 0 and world._joint("gripper").supply == 5.0  # its own 5 V
