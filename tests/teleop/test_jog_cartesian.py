"""armctl jog --cartesian: keys step the tip through the stream; checked from the wire by FK."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from armctl.config import loader as config
from armctl.plan.model import ArmModel, build_kinematics, joint_map, kinematic_joint_names

runner = CliRunner()


def tip_of_last_goal(bus: Any) -> np.ndarray:
    cfg = config.builtin_demo()
    jm = joint_map(cfg.joints)
    goals = bus.sim.goal_writes()[-1][1]
    q = jm.to_angles([goals[sid] for sid in jm.ids])
    return np.asarray(build_kinematics(cfg).fk(q)) * 1000


def test_keys_step_the_tip(captured_buses: list[Any]) -> None:
    # the demo arm rests straight out at (220, 0) mm: x- twice, y+ three times, x+ once
    res = runner.invoke(app, ["jog", "--cartesian", "--step", "10"], input="xxYYYXq")
    assert res.exit_code == 0, res.output
    tip = tip_of_last_goal(captured_buses[-1])
    assert np.allclose(tip, [210.0, 30.0], atol=0.3)
    assert "tip (210.0, 30.0) mm" in res.stdout.strip().splitlines()[-1]


def test_a_step_out_of_reach_is_refused_with_the_reason(captured_buses: list[Any]) -> None:
    res = runner.invoke(app, ["jog", "--cartesian", "--step", "10"], input="XXxq")
    assert res.exit_code == 0, res.output
    assert res.stderr.count("refused:") == 2  # 230 and 230 again: beyond the 220 mm reach
    tip = tip_of_last_goal(captured_buses[-1])
    assert np.allclose(tip, [210.0, 0.0], atol=0.3)


def test_cartesian_takes_no_joint() -> None:
    res = runner.invoke(app, ["jog", "elbow", "--cartesian"])
    assert res.exit_code == 2 and "no joint" in res.stderr


def so101_with_floor(tmp_path: Any) -> Any:
    from tests.support.teleop import demo_text

    p = tmp_path / "so101.toml"
    p.write_text(demo_text() + "\n[workspace]\nz_min_mm = 0\n")
    return p


def test_a_yaw_arm_steps_in_x_z_and_pitch_and_stops_at_the_floor_and_the_range(
    tmp_path: Any, captured_buses: list[Any]
) -> None:
    # the SO-101 (its URDF) starts at its zero pose, the jaw tip at (352.5, -0.4, 259.0) mm with
    # the tool level. x- four times, p (tool pitched down to -20), z- thirteen times (the
    # thirteenth puts the jaw tip into the floor at z = 0), P (back to level: the wrist past
    # its range that low), then p (pitched -40: taken)
    cfg_path = so101_with_floor(tmp_path)
    res = runner.invoke(app, ["--config", str(cfg_path), "--dry-run", "jog", "--cartesian",
                              "--step", "20"], input="xxxx" + "p" + "z" * 13 + "Pp" + "q")
    assert res.exit_code == 0, res.output
    refusals = [ln for ln in res.stderr.splitlines() if ln.startswith("refused:")]
    assert len(refusals) == 2, res.stderr
    assert "below the floor" in refusals[0] and "the tip" in refusals[0]
    assert "wrist_flex" in refusals[1] and "outside its range" in refusals[1]
    cfg = config.load(cfg_path)
    jm = joint_map(cfg.joints)
    kin = build_kinematics(cfg)
    goals = captured_buses[-1].sim.goal_writes()
    chain = [jm.names.index(n) for n in kinematic_joint_names(cfg)]  # the gripper is not in it
    qs = [jm.to_angles([g[sid] for sid in jm.ids]) for _, g in goals if set(g) == set(jm.ids)]
    q = qs[-1]
    assert np.allclose(np.asarray(kin.fk(q[chain])) * 1000, [272.5, -0.4, 19.0], atol=0.5)
    pitch = ArmModel.from_config(cfg).tool_pitch(q)  # the tool's angle, not a sum of joints
    assert pitch is not None and np.degrees(pitch) == pytest.approx(-40.0, abs=0.2)
