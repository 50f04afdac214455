"""The torque-speed line: a servo's torque falls linearly from its stall torque at rest to none at
its no-load speed, so a fast move has less torque to spare and lags more than a slow one; the dry
run's prediction counts the speed."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tests.physics.conftest import deg, so101_config


@pytest.mark.kinematic
@pytest.mark.parametrize(("model", "volts", "stall", "rpm"), [
    ("sts3215", 7.4, 1.91, 45.0),  # the 7.4 V winding (C001)
    ("sts3215", 12.0, 2.94, 45.0),  # the 12 V winding (C018), picked by the supply
    ("xl430-w250", 11.1, 1.4, 57.0),
    ("xl330-m288", 5.0, 0.52, 103.0),
])
def test_each_model_has_its_datasheet_line(model: str, volts: float, stall: float,
                                           rpm: float) -> None:
    from armctl.physics.constants import constants_for

    c = constants_for(model, volts)
    w0 = rpm * 2 * math.pi / 60
    assert c.stall_at(volts) == pytest.approx(stall, rel=1e-6)
    assert c.no_load_at(volts) == pytest.approx(w0, rel=1e-6)
    # the line: full torque at rest, none at the no-load speed, half at half of it
    assert c.envelope(volts, 0.0) == pytest.approx((-stall, stall))
    assert c.envelope(volts, w0)[1] == pytest.approx(0.0, abs=1e-9)
    assert c.envelope(volts, w0 / 2)[1] == pytest.approx(stall / 2)
    assert c.envelope(volts, w0 / 2)[0] == pytest.approx(-1.5 * stall)  # braking has more
    # and a limited duty shifts the whole line down
    assert c.envelope(volts, 0.0, 0.3)[1] == pytest.approx(0.3 * stall)
    assert c.duty_for(stall / 2, w0 / 2, volts) == pytest.approx(1.0)


@pytest.mark.kinematic
@pytest.mark.parametrize(("model", "volts", "stall", "rpm"), [
    ("xl430-w250", 12.0, 1.5, 61.0), ("xl430-w250", 9.0, 1.0, 47.0),
    ("xl330-m288", 6.0, 0.60, 123.0), ("xl330-m288", 3.7, 0.42, 76.0),
])
def test_scaling_with_the_supply_matches_the_datasheets_other_voltages(
        model: str, volts: float, stall: float, rpm: float) -> None:
    """One rating scaled in proportion to the supply (the DC motor model) against the figures
    ROBOTIS lists at the other voltages: within 15 % (the worst: the XL430's stall torque at 9 V,
    +14 %, and the XL330's at 3.7 V, -8 %; the speeds are within 2 %)."""
    from armctl.physics.constants import constants_for

    c = constants_for(model, volts)
    assert c.stall_at(volts) == pytest.approx(stall, rel=0.15)
    assert c.no_load_at(volts) == pytest.approx(rpm * 2 * math.pi / 60, rel=0.02)


@pytest.mark.kinematic
def test_the_supply_picks_the_sts3215_winding() -> None:
    from armctl.physics.constants import constants_for

    assert constants_for("sts3215", 7.4).variant == ""
    assert constants_for("sts3215", 8.4).variant == ""  # a charged 2S pack
    high = constants_for("sts3215", 12.0)
    assert high.variant == "high_voltage"
    # the 12 V winding is not the 7.4 V one scaled: 45 rev/min at 12 V, not 73
    assert high.no_load_at(12.0) < 0.7 * constants_for("sts3215").no_load_at(12.0)


def _world(payload_g: float = 0.0, supply_v: float | None = None):
    from armctl.arm.core import Arm
    from armctl.physics.mjcf import SceneOptions
    from armctl.physics.world import attach

    cfg = so101_config()
    arm = Arm.from_config(cfg, dry_run=True)
    world = attach(cfg, arm.bus, options=SceneOptions(payload_kg=payload_g / 1000.0),
                   supply_v=supply_v)
    arm.watch.enabled = False  # the physics alone
    return arm, world


def _ticks(arm, name: str, angle: float) -> int:
    j = arm.joints.joints[arm.joints.index(name)]
    return round(j.zero_ticks + j.direction * angle * j.ticks_per_rad)


def test_a_saturated_servo_runs_on_its_torque_speed_line() -> None:
    """The pan servo (no gravity on it) sent to a far goal at once: it saturates, accelerates,
    and every sample of torque against speed lies on the line stall * (1 - w / no_load); it
    settles near the no-load speed, less only what its gearbox friction takes."""
    arm, world = _world()
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.clock.sleep(0.3)
        arm.bus.write(1, "goal_position", _ticks(arm, "shoulder_pan", deg(100)))
        j = world._joint("shoulder_pan")
        stall = world.stall_torque("shoulder_pan")
        w0 = j.consts.no_load_at(j.voltage)
        samples = []
        for _ in range(300):  # 0.6 s in 2 ms steps
            arm.clock.sleep(0.002)
            arm.bus.sim.servo(1).update()
            if world.duty("shoulder_pan") > 0.999:  # saturated, driving toward the goal
                samples.append((world.speed("shoulder_pan"), world.torque("shoulder_pan")))
        w, tau = np.array(samples[1:]).T  # (the first: the step the goal arrived in)
        assert len(w) > 100 and w.max() > 0.8 * w0  # it got up to speed while saturated
        line = stall * (1 - w / w0)
        assert np.max(np.abs(tau - line)) < 0.02 * stall
        friction = 0.03 * stall  # the gearbox's (armctl.physics.mjcf)
        assert w.max() == pytest.approx(w0 * (1 - friction / stall), rel=0.03)


def _top_speed(supply_v: float) -> float:
    """The pan servo's top speed (rad/s) sent to a far goal, on a ``supply_v`` supply."""
    arm, world = _world(supply_v=supply_v)
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.clock.sleep(0.3)
        arm.bus.write(1, "goal_position", _ticks(arm, "shoulder_pan", deg(100)))
        top = 0.0
        for _ in range(200):
            arm.clock.sleep(0.002)
            arm.bus.sim.servo(1).update()
            top = max(top, world.speed("shoulder_pan"))
        return top


def test_the_line_moves_with_the_supply() -> None:
    """A 7.4 V STS3215 on a sagging 6 V pack is slower in proportion (no-load speed scales with
    the voltage): the top speed falls with it."""
    full, low = _top_speed(7.4), _top_speed(6.0)
    assert low / full == pytest.approx(6.0 / 7.4, rel=0.03)


def _ramp(arm, world, speed_deg_s: float) -> tuple[float, float, float]:
    """Stream the shoulder's goal from 0 (stretched out, carrying the arm) up by 40 deg at
    ``speed_deg_s``; returns (mean lag in the second half of the ramp, mean speed there,
    mean output torque there)."""
    arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
    arm.clock.sleep(1.0)
    start = world.angle("shoulder_lift")
    n = max(2, round(math.radians(40) / math.radians(speed_deg_s) / arm.dt))
    lag, speed, torque = [], [], []
    for k in range(1, n + 1):
        goal = start + math.radians(40) * k / n
        arm.bus.write(2, "goal_position", _ticks(arm, "shoulder_lift", goal))
        arm.clock.sleep(arm.dt)
        arm.bus.sim.servo(2).update()
        if k > n // 2:
            lag.append(goal - world.angle("shoulder_lift"))
            speed.append(world.speed("shoulder_lift"))
            torque.append(world.torque("shoulder_lift"))
    return float(np.mean(lag)), float(np.mean(speed)), float(np.mean(torque))


def test_a_fast_loaded_move_lags_more_and_has_less_torque_than_a_slow_one() -> None:
    """The shoulder raising the stretched-out arm with 150 g at the tip: at 20 deg/s it keeps
    close, with torque to spare; at 200 deg/s (three quarters of the no-load speed) the line
    leaves it too little to lift the arm that fast, so it gives all the line allows at the speed
    it reaches, and lags far behind."""
    results = {}
    for speed in (20.0, 200.0):
        arm, world = _world(payload_g=150)
        with arm:
            results[speed] = _ramp(arm, world, speed)
            j = world._joint("shoulder_lift")
            stall, w0 = world.stall_torque("shoulder_lift"), j.consts.no_load_at(j.voltage)
    (slow_lag, slow_w, slow_tau), (fast_lag, fast_w, fast_tau) = results[20.0], results[200.0]
    assert slow_lag < deg(4)
    assert fast_lag > 3 * slow_lag and fast_lag > deg(8)
    # what each could give at its speed: the fast one's torque is at (and never above) the line
    assert abs(fast_tau) == pytest.approx(stall * (1 - fast_w / w0), rel=0.08)
    assert abs(slow_tau) < 0.9 * stall * (1 - slow_w / w0)  # the slow one had some to spare
    assert fast_w < math.radians(200) * 0.9  # it cannot reach the commanded speed


def test_the_dry_run_counts_speed_in_the_load_it_predicts() -> None:
    """The same move planned fast and slow: the same torque to carry the arm, but the fast
    plan's peak need is higher by what the line takes at its speed (as the simulated servo then
    shows); the static load at rest is the same."""
    from armctl.arm.core import Arm
    from armctl.physics.predict import predict_loads

    cfg = so101_config()
    needs = {}
    for vmax in (20.0, 150.0):
        joints = tuple(dataclasses.replace(j, max_speed=math.radians(vmax)) if j.role != "gripper"
                       else j for j in cfg.joints)
        fast_cfg = dataclasses.replace(cfg, joints=joints)
        with Arm.from_config(fast_cfg, dry_run=True) as arm:
            plan = arm.plan_move_joints({"shoulder_pan": deg(90)})
            peak = {p.name: p for p in predict_loads(fast_cfg, plan)}["shoulder_pan"]
            needs[vmax] = peak
    slow, fast = needs[20.0], needs[150.0]
    assert abs(fast.speed_rad_s) > 5 * abs(slow.speed_rad_s)
    assert fast.peak_pct > slow.peak_pct + 10
    c = __import__("armctl.physics.constants", fromlist=["x"]).constants_for("sts3215", 7.4)
    expected = 100 * (abs(fast.torque_nm) + c.back_emf_damping * abs(fast.speed_rad_s)) \
        / c.stall_at(7.4)
    assert fast.peak_pct == pytest.approx(expected, rel=0.05)


@pytest.mark.kinematic
def test_the_warning_says_what_the_speed_adds() -> None:
    from armctl.physics.predict import JointPeak, describe

    fast = JointPeak(name="elbow_flex", peak_pct=103.0, at_s=1.5, torque_nm=1.56, warn_pct=80.0,
                     speed_rad_s=math.radians(57), torque_pct=82.0, back_emf_pct=21.0)
    lines, warnings = describe([fast])
    assert warnings == ["the elbow_flex cannot carry this move: it would need 103% of its stall "
                        "torque at 1.5 s (82% to carry it, 21% more for moving at 57 deg/s)"]
    assert "at 57 deg/s: +21 %" in lines[1]
    still = dataclasses.replace(fast, speed_rad_s=0.0, back_emf_pct=0.0, peak_pct=82.0,
                                torque_pct=82.0)
    assert describe([still])[1] == ["the elbow_flex would need 82% of its stall torque at 1.5 s "
                                    "(above its 80% warning level)"]
