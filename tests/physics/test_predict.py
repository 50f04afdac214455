"""``--dry-run --physics``: the peak load each joint needs, predicted by inverse dynamics before
the move, and the simulated arm behaving as predicted (a joint past its stall torque sags)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from tests.physics.conftest import deg, so101_config, so101_text


def _arm(payload_g: float, start: dict[str, float]):
    from armctl.arm.core import Arm
    from armctl.config.physics import PhysicsSettings
    from armctl.physics.world import attach_configured

    cfg = so101_config()
    cfg = dataclasses.replace(cfg, physics=PhysicsSettings(payload_g=payload_g))
    arm = Arm.from_config(cfg, dry_run=True)
    for name, angle in start.items():  # where the horns are when the simulation starts
        j = arm.joints.joints[arm.joints.index(name)]
        arm.bus.sim.servo(j.servo_id).set("present_position",
                                           round(j.zero_ticks + j.direction * angle
                                                 * j.ticks_per_rad))
    arm.physics = attach_configured(cfg, arm.bus)
    return arm


UP = {"shoulder_lift": deg(90), "elbow_flex": deg(-90)}
# the forearm carried only at the end
STRAIGHT_UP = {"shoulder_lift": deg(90), "elbow_flex": deg(0)}
OUT = {"shoulder_lift": deg(0), "elbow_flex": deg(0)}


def test_the_predicted_static_load_is_what_the_simulated_servo_reports() -> None:
    from armctl.physics.predict import predict_loads

    arm = _arm(0, UP)
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        plan = arm.plan_move_joints(OUT)
        peaks = {p.name: p for p in predict_loads(arm.config, plan, arm.physics.supply_v)}
        assert not any(p.beyond for p in peaks.values())
        arm.execute(plan)
        arm.clock.sleep(1.0)
        # the shoulder's worst is stretched out at the end, at rest: the static load, which
        # the simulated servo then reports
        shoulder = peaks["shoulder_lift"]
        assert shoulder.at_s > 0.5 * plan.path.duration
        assert abs(arm.bus.read_status(2).load) == pytest.approx(shoulder.peak_pct, abs=4.0)


def test_a_heavy_pose_reported_beyond_torque_sags_as_predicted() -> None:
    """The dry run says only the shoulder cannot carry 500 g stretched out; run unwatched, the
    shoulder alone falls behind, gravity's way, at its full output, until its own firmware's
    overload protection (80 % for 2 s) trips and limits it to its 20 % protective torque: the
    move fails naming the servo, and the other joints, within their torque, stay on their goals."""
    from armctl.errors import HardwareError
    from armctl.physics.predict import predict_loads

    arm = _arm(500, STRAIGHT_UP)
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.clock.sleep(0.5)
        plan = arm.plan_move_joints(OUT)
        peaks = {p.name: p for p in predict_loads(arm.config, plan, arm.physics.supply_v)}
        beyond = [n for n, p in peaks.items() if p.beyond]
        assert beyond == ["shoulder_lift"]
        arm.watch.enabled = False  # to see the physics alone (the watch would stop the move)
        world = arm.physics
        duty: list[float] = []
        servo = arm.bus.sim.servo(2)
        real_update = servo.update

        def spy() -> None:  # the shoulder's duty at every access, up to the trip
            real_update()
            if "overload" not in arm.bus.sim.servo(2).model.decode_hardware_errors(
                    servo.hardware_error):
                duty.append(abs(world.duty("shoulder_lift")))

        servo.update = spy  # type: ignore[method-assign]
        with pytest.raises(HardwareError, match=r"servo 2 \(sts3215\) reports overload"):
            arm.execute(plan)
        servo.update = real_update  # type: ignore[method-assign]
        assert max(duty) > 0.99  # it gave all it had before the firmware stepped in
        sag = world.angle("shoulder_lift") - plan.goal[arm.names.index("shoulder_lift")]
        # the way gravity pulls (against the predicted torque), and by far more than tracking
        assert math.copysign(1, sag) == -math.copysign(1, peaks["shoulder_lift"].torque_nm)
        assert abs(sag) > deg(10)
        arm.clock.sleep(2.0)  # come to rest
        status = arm.bus.read_status(2)
        assert status.error_flags == ("overload",) and status.torque_enabled is True
        assert abs(status.load) == pytest.approx(20, abs=2)  # Protective Torque (34)
        for name in ("elbow_flex", "wrist_flex"):  # predicted within torque: they follow
            i = arm.names.index(name)
            assert abs(world.angle(name) - plan.goal[i]) < deg(3), name


def test_cli_dry_run_physics_reports_peaks_and_warns(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from armctl.cli.main import app

    light = tmp_path / "light.toml"
    light.write_text(so101_text("{ shoulder_lift = 90, elbow_flex = -90 }"))
    heavy = tmp_path / "heavy.toml"
    heavy.write_text(so101_text("{ shoulder_lift = 90, elbow_flex = 0 }")
                     + "\n[physics]\npayload_g = 500\n")
    runner = CliRunner()
    args = ["--dry-run", "--physics", "move-joints", "shoulder_lift=0", "elbow_flex=0"]
    res = runner.invoke(app, ["--config", str(light), *args])
    assert res.exit_code == 0, res.output
    assert "peak load (physics, % of stall torque, its speed included):" in res.stdout
    assert "shoulder_lift" in res.stdout and "cannot carry" not in res.output
    res = runner.invoke(app, ["--config", str(heavy), *args])
    assert res.exit_code != 0
    assert ("warning: the shoulder_lift cannot carry this move: it would need "
            in res.output)
    assert "of its stall torque at" in res.output
    # and the simulated arm, too, fails to carry it: the watch stops the stalled move
    assert "joint 'shoulder_lift' (servo 2) stalled" in res.output


def test_cli_json_gives_each_joints_peak_with_its_speed() -> None:
    import json

    from typer.testing import CliRunner

    from armctl.cli.main import app

    res = CliRunner().invoke(app, ["--config", str(Path(__file__).resolve().parents[2] / "config"
                                                   / "so101.toml"), "--dry-run", "--physics",
                                   "--json", "move-joints", "shoulder_lift=30", "elbow_flex=-30"])
    assert res.exit_code == 0, res.output
    elbow = json.loads(res.stdout)["peak_load"]["elbow_flex"]
    # (signed: on the URDF the elbow unfolds from its upper stop, towards negative angles)
    assert elbow["beyond_stall"] is False and abs(elbow["speed_deg_s"]) > 30
    # the need is the torque's share plus what the speed adds
    assert elbow["speed_pct"] > 5
    assert elbow["peak_pct"] > elbow["speed_pct"]
