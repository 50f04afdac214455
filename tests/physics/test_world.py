"""The physical simulation: the wire reports what a real servo would (load, temperature,
voltage, firmware protection), derived from a MuJoCo model built from the arm description."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.physics.conftest import ROOT, SO101, deg, so101_config

CONFIGS = [str(ROOT / "config" / n) for n in
           ("so101.toml", "koch.toml", "planar-2link.toml", "planar-3link.toml")]


@pytest.mark.parametrize("path", CONFIGS)
def test_every_shipped_arm_has_a_model(path: str) -> None:
    import mujoco

    from armctl.config.loader import load
    from armctl.physics.mjcf import build_mjcf

    cfg = load(path)
    model = mujoco.MjModel.from_xml_string(build_mjcf(cfg))
    assert model.nu == len(cfg.joints)
    assert [model.joint(i).name for i in range(model.njnt)] == [
        j.name for j in sorted(cfg.joints, key=lambda j: ["yaw", "planar", "roll", "gripper"]
                               .index(j.role))]
    for j in cfg.joints:
        lo, hi = model.joint(j.name).range
        assert lo == pytest.approx(j.min_rad) and hi == pytest.approx(j.max_rad)


@pytest.mark.kinematic
def test_kinematic_simulator_stays_the_default() -> None:
    from armctl.arm.core import Arm

    with Arm.from_config(SO101, dry_run=True) as arm:
        assert all(s.dynamics is None for s in arm.bus.sim.servos.values())
        arm.move_joints({"shoulder_lift": deg(30)})
        assert arm.bus.read_status(2).load == 0.0


def test_holding_against_gravity_reports_the_static_load(so101) -> None:
    """The shoulder's reported load equals the gravity moment of everything it carries,
    summed here from the model's masses and centres (not from the actuator)."""
    arm, world = so101
    arm.move_joints({"shoulder_lift": deg(0), "elbow_flex": deg(0)})
    arm.clock.sleep(1.0)
    m, d = world.model, world.data
    shoulder = m.body("link_shoulder_lift").id
    pivot = d.xpos[shoulder]
    moment = 0.0
    for b in range(m.nbody):
        # bodies below the shoulder in the tree: it and its descendants
        a = b
        while a not in (0, shoulder):
            a = m.body_parentid[a]
        if a == shoulder:
            moment += m.body_mass[b] * 9.81 * (d.xipos[b][0] - pivot[0])
    status = arm.bus.read_status(2)
    stall = world.stall_torque("shoulder_lift")
    assert status.load == pytest.approx(100 * moment / stall, abs=1.0)
    assert 15 < status.load < 60  # a real SO-101 shoulder carries its arm at well under stall
    # pointing straight up, it carries (almost) nothing
    arm.move_joints({"shoulder_lift": deg(90)})
    arm.clock.sleep(1.0)
    assert abs(arm.bus.read_status(2).load) < 3


def test_a_load_sags_the_joint_as_the_position_controller_does(so101) -> None:
    arm, _world = so101
    arm.move_joints({"shoulder_lift": deg(0), "elbow_flex": deg(0)})
    arm.clock.sleep(1.0)
    sag = -arm.read_joints()["shoulder_lift"]
    assert 0.1 < math.degrees(sag) < 2.0  # below the goal, by less than the arrival tolerance
    assert arm.bus.read_status(2).moving is False


def test_temperature_rises_with_current_and_cools_toward_ambient(so101) -> None:
    arm, world = so101
    arm.move_joints({"shoulder_lift": deg(0), "elbow_flex": deg(0)})
    t0 = arm.bus.read_status(2).temperature
    arm.clock.sleep(600)
    hot = arm.bus.read_status(2).temperature
    idle = arm.bus.read_status(1).temperature  # the pan servo carries no torque
    assert hot > t0 + 2
    assert idle is not None and idle < hot
    # the first-order model's steady state for this current, within a degree
    j = world._joint("shoulder_lift")
    steady = world.ambient + j.consts.heating(j.current) * j.consts.thermal_resistance
    assert hot == pytest.approx(steady, abs=1.5)
    arm.bus.set_torque([2, 3, 4], False)
    arm.clock.sleep(1200)
    assert arm.bus.read_status(2).temperature < hot - 2


def test_supply_sags_with_total_current(so101) -> None:
    arm, world = so101
    arm.move_joints({"shoulder_lift": deg(90), "elbow_flex": deg(0)})
    light = arm.bus.read_status(1).voltage
    arm.move_joints({"shoulder_lift": deg(0)})
    arm.clock.sleep(0.5)
    heavy = arm.bus.read_status(1).voltage
    assert light is not None and heavy is not None
    assert heavy < light <= world.supply


@pytest.mark.parametrize("ohm", [0.0, 0.1, 0.5])
def test_the_wire_reports_the_supply_less_its_resistance_times_the_current(ohm: float) -> None:
    """Every servo's Present Voltage is the supply less R x (the current all its servos draw),
    to the register's 0.1 V, with R the config's ``[physics] supply_resistance_ohm``; holding the
    stretched-out arm draws amps, so a 0.5 ohm supply sags visibly and an ideal one not at all."""
    import dataclasses

    from armctl.arm.core import Arm
    from armctl.config.physics import PhysicsSettings
    from armctl.physics.world import attach_configured

    cfg = dataclasses.replace(so101_config(),
                              physics=PhysicsSettings(supply_resistance_ohm=ohm))
    with Arm.from_config(cfg, dry_run=True) as arm:
        world = attach_configured(cfg, arm.bus)
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.move_joints({"shoulder_lift": deg(0), "elbow_flex": deg(0)})
        arm.clock.sleep(0.5)
        volts = [arm.bus.read_status(i).voltage for i in (1, 2, 6)]
        amps = world.supply_current("shoulder_lift")
        assert amps > 1.0  # the shoulder and elbow carry the arm
        expected = world.supply - ohm * amps
        for v in volts:
            assert v == pytest.approx(expected, abs=0.051)
        if ohm == 0.5:
            assert world.supply - volts[0] > 0.4


def test_overheating_trips_the_firmware_flag_and_cuts_torque(so101) -> None:
    arm, world = so101
    arm.move_joints({"shoulder_lift": deg(0), "elbow_flex": deg(0)})
    servo = arm.bus.sim.servo(2)
    servo.set("temperature_limit", 27)  # a low limit, so the hold passes it in minutes
    arm.clock.sleep(600)
    status = arm.bus.read_status(2)
    assert "overheating" in status.error_flags
    assert status.torque_enabled is False
    arm.clock.sleep(2.0)
    assert world.angle("shoulder_lift") < deg(-20)  # limp: the arm falls


def _last_reply_error(arm, wire: str) -> int:
    """The error byte of the last status packet on the simulated wire, as the bytes carry it
    (Feetech: FF FF id len ERR ...; Dynamixel 2.0: FF FF FD 00 id len len 55 ERR ...)."""
    rx = [e.data for e in arm.bus.sim.trace if e.direction == "rx"]
    assert rx, "no reply on the wire"
    return rx[-1][8] if wire == "dxl2" else rx[-1][4]


def test_overcurrent_trips_feetech_overcurrent_after_its_protection_time(so101) -> None:
    """Protection Current (28, 6.5 mA units) for Over Current Protection Time (38, 10 ms
    units): the Status register and the reply's error byte get bit 3 (current), not bit 5
    (overload), and torque is cut (Unloading Condition 44 has bit 3)."""
    arm, _world = so101
    arm.move_joints({"shoulder_lift": deg(0), "elbow_flex": deg(0)})
    servo = arm.bus.sim.servo(2)
    servo.set("protection_current", 100)  # 0.65 A, below what holding the arm draws
    servo.set("overcurrent_time", 50)  # 0.5 s
    arm.clock.sleep(0.4)
    assert arm.bus.read_status(2).error_flags == ()
    arm.clock.sleep(0.3)
    status = arm.bus.read_status(2)
    assert status.error_flags == ("overcurrent",) and status.torque_enabled is False
    assert servo.get("hardware_error_status") == 8
    assert _last_reply_error(arm, "feetech") == 8


def test_feetech_protections_follow_the_unloading_condition(so101) -> None:
    """Unloading Condition (19) without the current bit: the same overcurrent neither trips
    nor cuts; and an overheat with the temperature bit cleared is reported (bit 2) but keeps
    torque on."""
    arm, _world = so101
    arm.move_joints({"shoulder_lift": deg(0), "elbow_flex": deg(0)})
    servo = arm.bus.sim.servo(2)
    servo.set("unloading_condition", 44 & ~8 & ~4)
    servo.set("protection_current", 100)
    servo.set("overcurrent_time", 50)
    arm.clock.sleep(1.0)
    assert arm.bus.read_status(2).error_flags == ()
    servo.set("temperature_limit", 26)
    arm.clock.sleep(120)
    status = arm.bus.read_status(2)
    assert status.error_flags == ("overheating",) and status.torque_enabled is True
    assert _last_reply_error(arm, "feetech") == 4


def test_dynamixel_alarms_set_the_alert_bit_and_follow_shutdown() -> None:
    """Koch (XL430 arm, XL330 gripper) on a supply below the XL330's Min Voltage Limit (3.5 V):
    its Hardware Error Status gets bit 0 and every status packet the Alert bit 0x80 (protocol
    2.0: the low 7 bits stay the instruction's result, 0); its Shutdown (53) includes input
    voltage, so torque goes off; the XL430s (Shutdown 52) on the same too-low 3 V supply keep
    torque but report it too."""

    from armctl.arm.core import Arm
    from armctl.config.loader import load
    from armctl.physics.world import attach

    cfg = load(str(ROOT / "config" / "koch.toml"))
    with Arm.from_config(cfg, dry_run=True) as arm:
        attach(cfg, arm.bus, supply_v=3.0)
        arm.bus.sim.servo(6).set("torque_enable", 1)
        arm.bus.sim.servo(2).set("torque_enable", 1)
        arm.clock.sleep(0.2)
        gripper, shoulder = arm.bus.sim.servo(6), arm.bus.sim.servo(2)
        assert gripper.get("hardware_error_status") == 1
        assert gripper.get("torque_enable") == 0
        assert shoulder.get("hardware_error_status") == 1
        assert shoulder.get("torque_enable") == 1
        from armctl.errors import HardwareError

        arm.bus.sim.clear_trace()
        with pytest.raises(HardwareError, match=r"servo 6 .*input_voltage"):
            arm.bus.read(6, "present_position")
        assert _last_reply_error(arm, "dxl2") == 0x80


def test_a_move_into_too_much_load_lags_and_back_drives() -> None:
    """A torque limit below the load: the joint is back-driven, away from its goal."""
    from armctl.arm.core import Arm
    from armctl.physics.world import attach

    cfg = so101_config()
    with Arm.from_config(cfg, dry_run=True) as arm:
        attach(cfg, arm.bus)
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.clock.sleep(0.5)
        arm.bus.write(2, "torque_limit", 100)  # 10 % of stall: less than the arm's weight
        arm.clock.sleep(2.0)
        q = arm.read_joints()["shoulder_lift"]
        assert q < deg(-20)
        assert np.isfinite(q)


def test_a_dynamixel_at_full_output_without_moving_reports_overload() -> None:
    """The demo arm's XL430 shoulder pushed into an obstacle (watch off, to see the firmware):
    after 1.5 s at full output its firmware reports overload and cuts torque."""
    from armctl.arm.core import Arm
    from armctl.config.loader import builtin_demo
    from armctl.errors import HardwareError
    from armctl.physics.mjcf import SceneOptions
    from armctl.physics.world import attach

    cfg = builtin_demo()
    with Arm.from_config(cfg) as arm:
        world = attach(cfg, arm.bus, options=SceneOptions(
            obstacle=(0.08, 0.035, 0.0, 0.02, 0.01, 0.05)))
        arm.watch.enabled = False
        t0 = arm.clock.now()
        # waiting for arrival (2 s), the servo's own alarm ends the move
        with pytest.raises(HardwareError, match=r"servo 1 .* reports overload"):
            arm.move_joints({"shoulder": deg(45)})
        assert arm.clock.now() - t0 > 1.5
        assert math.degrees(world.angle("shoulder")) < 20  # against the box
        status = arm.bus.read_status(1)
        assert "overload" in status.error_flags and status.torque_enabled is False


def test_physics_is_refused_on_a_real_port() -> None:
    from typer.testing import CliRunner

    from armctl.cli.main import app

    res = CliRunner().invoke(app, ["--config", SO101, "--port", "/dev/null", "--physics",
                                   "gripper", "close"])
    assert res.exit_code != 0
    assert "--physics simulates the arm; it needs the simulated bus" in res.output


def test_the_thermal_model_reproduces_the_published_sts3215_measurement() -> None:
    """SO-ARM100 issue 134: an STS3215 at 12 V holding ~15 kg cm (about half its stall
    torque) read 48 C after ten minutes and stayed there for over an hour (a 25 C room is
    assumed). The gripper, held against an object at that torque, does the same here."""
    from armctl.arm.core import Arm
    from armctl.physics.mjcf import SceneOptions
    from armctl.physics.world import attach

    cfg = so101_config()
    with Arm.from_config(cfg, dry_run=True) as arm:
        world = attach(cfg, arm.bus, options=SceneOptions(object_mm=30), supply_v=12.0)
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        torque = 15 * 0.0980665  # kg cm -> N m
        arm.grasp(force=100 * torque / world.stall_torque("gripper"))
        assert abs(world.torque("gripper")) == pytest.approx(torque, rel=0.05)
        arm.clock.sleep(600)
        assert arm.bus.read_status(6).temperature == pytest.approx(48, abs=2)
        arm.clock.sleep(3000)
        assert arm.bus.read_status(6).temperature == pytest.approx(48, abs=2)


@pytest.mark.kinematic
@pytest.mark.parametrize(("model", "volts", "stall_c"), [
    ("sts3215", 7.4, 76.0), ("sts3215", 12.0, 107.0), ("xl430-w250", 11.1, 58.0),
    ("xl330-m288", 5.0, 54.0)])
def test_a_sustained_stall_settles_where_the_control_tables_say(model: str, volts: float,
                                                                 stall_c: float) -> None:
    """The steady temperature of a stall held at 25 C (the figures the control tables' comments
    give for their estimated thermal constants), and the watch acting below the firmware's own
    Temperature Limit (its documented default)."""
    from armctl.bus.models import model_by_name
    from armctl.physics.constants import constants_for

    c = constants_for(model, volts)
    power = c.heating(c.current_for(c.stall_at(volts)))
    steady = c.temperature(25.0, 25.0, power, 1e6)
    assert steady == pytest.approx(stall_c, abs=1.5)
    table = model_by_name(model)
    assert table.watch["temperature_act_c"] < table.registers["temperature_limit"].default
