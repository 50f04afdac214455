"""``calibrate --dry-run --hand``: the whole calibration on the emulated arm, a scripted hand
playing the person. What it records is checked against what the hand did (the configured
zero, directions and ranges), and a real arm's config is never written by a dry run."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from armctl.bus.sim.hand import Hand, Span, leader_pose
from armctl.cli.main import app
from armctl.config import loader as config
from tests.support.calibration import ROOT, open_sim

runner = CliRunner()


def _real_copy(tmp_path: Path, which: str) -> Path:
    p = tmp_path / f"{which}.toml"
    p.write_text((ROOT / "config" / f"{which}.toml").read_text())
    return p


@pytest.mark.parametrize("which", ["so101", "koch", "planar-3link"])
def test_dry_run_calibration_with_the_hand_records_what_the_hand_did(which: str,
                                                                     tmp_path: Path) -> None:
    src = _real_copy(tmp_path, which)
    before = src.read_bytes()
    out = tmp_path / "calibrated.toml"
    r = runner.invoke(app, ["--config", str(src), "--dry-run", "calibrate", "--hand",
                            "--output", str(out)])
    assert r.exit_code == 0, r.output
    assert "hand: every joint to both ends" in r.output
    assert src.read_bytes() == before  # the real arm's config: untouched
    nominal, done = config.load(src), config.load(out)
    assert not done.needs_calibration
    for a, b in zip(nominal.joints, done.joints, strict=True):
        assert b.direction == a.direction, a.name
        # the hand swept the configured range: recorded to within a tick's rounding
        assert abs(b.min_rad - a.min_rad) < 0.01 and abs(b.max_rad - a.max_rad) < 0.01, a.name


def test_dry_run_hand_without_output_saves_nothing(tmp_path: Path) -> None:
    src = _real_copy(tmp_path, "so101")
    before = src.read_bytes()
    r = runner.invoke(app, ["--config", str(src), "--dry-run", "calibrate", "--hand"])
    assert r.exit_code == 0, r.output
    assert "not saved" in r.output
    assert src.read_bytes() == before
    assert not (tmp_path / "so101.toml.bak").exists()


def test_hand_on_a_sim_config_saves_into_it(so101_file: Path) -> None:
    r = runner.invoke(app, ["--config", str(so101_file), "calibrate", "--hand"])
    assert r.exit_code == 0, r.output
    assert not config.load(so101_file).needs_calibration


def test_hand_needs_the_simulated_bus(tmp_path: Path) -> None:
    r = runner.invoke(app, ["--config", str(_real_copy(tmp_path, "so101")), "calibrate",
                            "--hand"])
    assert r.exit_code == 2 and "--dry-run" in r.output


def test_dry_run_without_hand_says_what_to_do(tmp_path: Path) -> None:
    r = runner.invoke(app, ["--config", str(_real_copy(tmp_path, "so101")), "--dry-run",
                            "calibrate"])
    assert r.exit_code == 7 and "--hand" in r.output


def test_the_hand_cannot_turn_a_servo_holding_torque(so101_file: Path) -> None:
    cfg, bus = open_sim(so101_file)
    try:
        j = cfg.joints[0]
        servo = bus.sim.servo(j.servo_id)
        before = servo.get("present_position")
        hand = Hand(bus.sim, [Span(j.servo_id, 0, 4095, before)])
        servo.set("torque_enable", 1)
        servo.set("goal_position", before)
        hand.nudge(j.servo_id, 200)
        assert servo.get("present_position") == before and hand.skipped == {j.servo_id}
        servo.set("torque_enable", 0)
        hand.skipped.clear()
        hand.nudge(j.servo_id, 200)
        assert servo.get("present_position") == before + 200 and not hand.skipped
    finally:
        bus.close()


def test_the_sweep_reaches_both_ends_and_comes_back(so101_file: Path) -> None:
    cfg, bus = open_sim(so101_file)
    try:
        spans = [Span(j.servo_id, 1000, 3000, 2048) for j in cfg.joints]
        hand = Hand(bus.sim, spans)
        seen: dict[int, list[int]] = {s.servo_id: [] for s in spans}

        def sample() -> None:
            for sid, v in bus.read_positions(list(seen)).items():
                seen[sid].append(v)

        hand.home()
        hand.sweep(sample)
    finally:
        bus.close()
    for values in seen.values():
        assert min(values) == 1000 and max(values) == 3000 and values[-1] == 2048
        steps = [abs(b - a) for a, b in itertools.pairwise(values)]
        assert max(steps) <= 40  # a hand's steps: never a jump an unwrapping reader could miss


@given(spans=st.lists(st.tuples(st.integers(0, 4000), st.integers(1, 4095), st.floats(0, 1)),
                      min_size=1, max_size=6),
       t=st.floats(0, 1e5, allow_nan=False))
@settings(max_examples=200, deadline=None)
def test_the_leader_motion_stays_inside_every_span(spans: list[tuple[int, int, float]],
                                                   t: float) -> None:
    """Wherever the hand is in its motion, no joint leaves its span (the config's range)."""
    made = []
    for k, (a, width, h) in enumerate(spans):
        lo, hi = a, min(a + width, 4095)
        made.append(Span(k + 1, lo, hi, round(lo + h * (hi - lo))))
    pose = leader_pose(made, t)
    for s in made:
        assert s.lo - 1e-6 <= pose[s.servo_id] <= s.hi + 1e-6


def test_hand_at_needs_a_port_not_a_dry_run(tmp_path: Path) -> None:
    r = runner.invoke(app, ["--config", str(_real_copy(tmp_path, "so101")), "--dry-run",
                            "calibrate", "--hand-at", str(tmp_path / "hand.sock")])
    assert r.exit_code == 2 and "--hand-at" in r.output and "--port" in r.output
