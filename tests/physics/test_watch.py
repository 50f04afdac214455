"""The watch on the physical simulation: stalls stopped and named, warnings once, and action
before the firmware's own protection."""

from __future__ import annotations

import dataclasses
import math

import pytest

from armctl.arm.watch import WatchStop
from armctl.bus.models import model_by_name
from tests.physics.conftest import SO101, deg, overload_protection_off, so101_config

STS = model_by_name("sts3215").watch


def _arm(*, watch: dict | None = None, ambient_c: float = 25.0, obstacle=None, object_mm=0.0):
    from armctl.arm.core import Arm
    from armctl.config.physics import WatchSettings
    from armctl.physics.mjcf import SceneOptions
    from armctl.physics.world import attach

    cfg = so101_config()
    if watch:
        cfg = dataclasses.replace(cfg, watch=WatchSettings(**watch))
    arm = Arm.from_config(cfg, dry_run=True)
    said: list[str] = []
    arm.watch.notify = said.append
    arm.physics = attach(cfg, arm.bus, ambient_c=ambient_c,
                         options=SceneOptions(obstacle=obstacle, object_mm=object_mm))
    return arm, said


def _ticks_to_deg(arm, sid: int, ticks: int) -> float:
    j = arm.joints.joints[arm.joints.ids.index(sid)]
    return math.degrees((ticks - j.zero_ticks) * j.direction / j.ticks_per_rad)


def test_a_move_into_an_obstacle_is_stopped_within_a_few_cycles_naming_the_joint() -> None:
    # a box 50 mm above the shoulder, 80 mm out: the upper arm meets it near 15 deg
    arm, _said = _arm(obstacle=(0.08, 0.0, 0.116 + 0.05, 0.02, 0.05, 0.01))
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.clock.sleep(0.5)
        arm.bus.sim.clear_trace()
        with pytest.raises(WatchStop, match=r"joint 'shoulder_lift' \(servo 2\) stalled"):
            arm.move_joints({"shoulder_lift": deg(60)})
        blocked = math.degrees(arm.physics.angle("shoulder_lift"))
        assert 8 < blocked < 25
        goals = [_ticks_to_deg(arm, 2, g[2]) for _, g in arm.bus.sim.goal_writes() if 2 in g]
        step = math.degrees(arm.vmax[1]) * arm.dt
        ahead = [g for g in goals if g > blocked + 1.0]
        # stopped a few cycles after the goal left the blocked joint behind ...
        cycles = arm.config.watch.stall_cycles
        assert len(ahead) <= math.degrees(3.0) / step / math.degrees(1) + cycles + 3
        assert max(goals) < blocked + 3.0 + (cycles + 2) * step
        # ... and the last goal holds it where it is: none further toward the obstacle
        assert goals[-1] == pytest.approx(blocked, abs=0.5)
        arm.clock.sleep(1.0)
        assert abs(arm.bus.read_status(2).load) < 60  # no longer pushing at stall


@pytest.mark.kinematic
def test_the_kinematic_simulator_never_stalls_or_warns() -> None:
    from armctl.arm.core import Arm

    with Arm.from_config(SO101, dry_run=True) as arm:
        said: list[str] = []
        arm.watch.notify = said.append
        arm.move_joints({"shoulder_lift": deg(60)})
        arm.hold(5.0)
        assert said == [] and arm.watch.health_reads > 5


def test_a_hot_servo_is_warned_about_once_naming_it() -> None:
    arm, said = _arm(object_mm=30, watch={"rate_hz": 2.0})
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        overload_protection_off(arm)
        arm.grasp(force=100)  # what the watch is there to catch
        arm.hold(240)  # past the 50 C warning (about 130 s), short of the 60 C action
        warnings = [s for s in said if "temperature" in s]
        assert len(warnings) == 1
        assert warnings[0].startswith("servo 6 (gripper): temperature ")
        assert f"above its warning level {STS['temperature_warn_c']:.0f} C" in warnings[0]


@pytest.mark.parametrize("action", ["stop", "lower", "limp"])
def test_an_overheating_servo_is_acted_on_before_its_firmware_flag(action: str) -> None:
    """In a 40 C enclosure a gripper held at stall passes its firmware's 70 C in under fifteen
    minutes (shown first, unwatched); watched, armctl acts at its 60 C action threshold."""
    arm, _ = _arm(ambient_c=40.0, object_mm=30)
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        overload_protection_off(arm)
        arm.grasp(force=100)
        arm.clock.sleep(900)  # unwatched
        status = arm.bus.read_status(6)
        assert "overheating" in status.error_flags and status.torque_enabled is False

    arm, _said = _arm(ambient_c=40.0, object_mm=30, watch={"action": action})
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        overload_protection_off(arm)
        arm.grasp(force=100)
        peak = 0.0
        stopped = None
        t0 = arm.clock.now()
        while arm.clock.now() - t0 < 900:
            try:
                arm.hold(10)
            except WatchStop as exc:
                stopped = exc
                arm.clock.sleep(10)  # what follows a stop: nobody commands it, it holds
            peak = max(peak, arm.physics.temperature("gripper"))
            if stopped is not None:
                break
        status = arm.bus.read_status(6)
        limit = arm.bus.read(6, "temperature_limit")
        assert "overheating" not in status.error_flags
        assert peak < limit
        acted = [s for s in arm.watch.events if "reached its action threshold" in s]
        assert acted and acted[0].startswith("servo 6 (gripper): temperature 6")
        if action == "stop":
            assert stopped is not None and "the hold was stopped" in str(stopped)
        elif action == "lower":
            assert stopped is None
            assert "force limit lowered to 50 %" in acted[0]
            assert arm.bus.read(6, "torque_limit") == 500
            # with half the force the servo cools again, and still holds the object
            assert arm.physics.temperature("gripper") < STS["temperature_act_c"]
            assert arm.physics.contact_force() > 1.0
        else:
            assert stopped is not None and "torque is off (limp)" in str(stopped)
            assert status.torque_enabled is False


def test_config_thresholds_override_the_model() -> None:
    arm, said = _arm(watch={"temperature_warn_c": 26.0, "temperature_act_c": 90.0,
                            "rate_hz": 1.0})
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.hold(600)
        assert any(s.startswith("servo 2 (shoulder_lift): temperature") and
                   "warning level 26 C" in s for s in said)


def test_a_low_supply_is_warned_about() -> None:
    from armctl.arm.core import Arm
    from armctl.physics.world import attach

    cfg = so101_config()
    arm = Arm.from_config(cfg, dry_run=True)
    said: list[str] = []
    arm.watch.notify = said.append
    arm.physics = attach(cfg, arm.bus, supply_v=6.0)
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.hold(3)
        assert any("supply at" in s and "below 6.0 V" in s for s in said)


@pytest.mark.kinematic
def test_thresholds_come_from_the_model_table_then_the_config() -> None:
    from armctl.arm.watch import thresholds_for
    from armctl.config.physics import WatchSettings

    sts = thresholds_for("sts3215", WatchSettings())
    assert (sts.temperature_warn, sts.temperature_act) == (STS["temperature_warn_c"],
                                                           STS["temperature_act_c"])
    assert sts.temperature_act < model_by_name("sts3215").registers[
        "temperature_limit"].default  # acts before the firmware's own limit
    over = thresholds_for("sts3215", WatchSettings(load_act_pct=70.0))
    assert over.load_act == 70.0 and over.temperature_act == sts.temperature_act
    ax = thresholds_for("ax-12a", WatchSettings())  # no [watch] table
    tmax = model_by_name("ax-12a").temperature_max
    assert (ax.temperature_warn, ax.temperature_act) == (tmax - 15, tmax - 8)
    assert (ax.load_warn, ax.load_act) == (80.0, 95.0)


@pytest.mark.kinematic
def test_lower_halves_down_to_ten_percent_at_most_every_30_s_then_stops() -> None:
    import dataclasses as dc

    from armctl.arm.core import Arm
    from armctl.config.physics import WatchSettings

    cfg = dc.replace(so101_config(), watch=WatchSettings(action="lower"))
    with Arm.from_config(cfg, dry_run=True) as arm:
        said: list[str] = []
        arm.watch.notify = said.append
        arm.bus.write(6, "torque_limit", 300)
        arm.watch._act("gripper", 6, "temperature 61 C reached its action threshold", False)
        assert arm.bus.read(6, "torque_limit") == 150
        arm.watch._act("gripper", 6, "again", False)  # within 30 s: nothing more
        assert arm.bus.read(6, "torque_limit") == 150
        arm.clock.sleep(31)
        arm.watch._act("gripper", 6, "again", False)
        assert arm.bus.read(6, "torque_limit") == 100  # 75 would be below the 10 % floor
        arm.clock.sleep(31)
        with pytest.raises(WatchStop, match="the hold was stopped"):
            arm.watch._act("gripper", 6, "still hot", False)  # nothing left to lower
        assert [s.split("; ")[1] for s in said] == ["its force limit lowered to 15 %",
                                                    "its force limit lowered to 10 %"]


def test_a_dynamixel_arm_into_an_obstacle_is_stopped_and_named_before_its_firmware_trips() -> None:
    """The demo arm's XL430 shoulder pushed into a box (the same one that, unwatched, runs it
    into its firmware's overload after 1.5 s: tests/physics/test_world.py): watched, the stall is
    caught within a few cycles, naming the joint, and the servo never reports overload."""
    from armctl.arm.core import Arm
    from armctl.config.loader import builtin_demo
    from armctl.physics.mjcf import SceneOptions
    from armctl.physics.world import attach

    cfg = builtin_demo()
    with Arm.from_config(cfg) as arm:
        world = attach(cfg, arm.bus, options=SceneOptions(
            obstacle=(0.08, 0.035, 0.0, 0.02, 0.01, 0.05)))
        t0 = arm.clock.now()
        with pytest.raises(WatchStop, match=r"joint 'shoulder' \(servo 1\) stalled"):
            arm.move_joints({"shoulder": deg(45)})
        assert arm.clock.now() - t0 < 1.5
        assert math.degrees(world.angle("shoulder")) < 20  # against the box
        arm.clock.sleep(3.0)  # holding where it stopped, not pushing
        status = arm.bus.read_status(1)
        assert status.error_flags == () and status.torque_enabled is True
        assert abs(status.load) < 60
