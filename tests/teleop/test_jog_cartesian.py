"""armctl jog --cartesian: keys step the tip through the stream; checked from the wire by FK."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from armctl.config import loader as config
from armctl.plan.model import build_kinematics, joint_map, kinematic_joint_names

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
    # the SO-101 starts straight out at (351, 0, 116.6) mm. x- four times (a fifth needs the
    # elbow past its range), z- five times (a sixth puts the wrist into the floor at z = 0),
    # P (tool pitched +20: the wrist into the floor), then p (pitched -20: taken)
    cfg_path = so101_with_floor(tmp_path)
    res = runner.invoke(app, ["--config", str(cfg_path), "--dry-run", "jog", "--cartesian",
                              "--step", "20"], input="xxxxx" + "zzzzzz" + "Pp" + "q")
    assert res.exit_code == 0, res.output
    refusals = [ln for ln in res.stderr.splitlines() if ln.startswith("refused:")]
    assert len(refusals) == 3, res.stderr
    assert "elbow_flex" in refusals[0] and "outside its range" in refusals[0]
    assert all("below the floor" in r for r in refusals[1:])
    cfg = config.load(cfg_path)
    jm = joint_map(cfg.joints)
    kin = build_kinematics(cfg)
    goals = captured_buses[-1].sim.goal_writes()
    chain = [jm.names.index(n) for n in kinematic_joint_names(cfg)]  # the gripper is not in it
    qs = [jm.to_angles([g[sid] for sid in jm.ids])[chain] for _, g in goals
          if set(g) == set(jm.ids)]
    q = qs[-1]
    assert np.allclose(np.asarray(kin.fk(q)) * 1000, [271.0, 0.0, 16.6], atol=0.5)
    planar = [1, 2, 3]  # shoulder_lift, elbow_flex, wrist_flex: the tool pitch is their sum
    assert np.degrees(np.sum(q[planar])) == pytest.approx(-20.0, abs=0.2)
    # never into the floor on the way, by FK of every goal on the wire
    assert min(float(kin.fk(g)[2]) for g in qs) >= -1e-3
    assert "pitch -20.0 deg" in res.stdout.strip().splitlines()[-1]


def test_a_cartesian_step_out_of_its_domain_is_refused_in_mm(captured_buses: list[Any]) -> None:
    res = runner.invoke(app, ["jog", "--cartesian", "--step", "100"], input="q")
    assert res.exit_code == 2 and "positive number of mm" in res.stderr, res.output
    assert captured_buses == []
