"""Issue 19, wrong states in ``[teleop]``: a margin that leaves a joint no room, and a scale so
small that it freezes the joint, are config errors (exit 3) at load, before any port is opened;
not a joint-range error (exit 4) later, nor a silently frozen joint."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from armctl.cli.main import app
from armctl.errors import ConfigError
from armctl.teleop.mapping import MIN_FOLLOWED_SPAN, settings_for
from tests.support.teleop import demo_text, so101

runner = CliRunner()
NARROW = {"min_deg = -95\nmax_deg = 95": "min_deg = -8\nmax_deg = 8"}  # wrist_flex: 16 deg


def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def teleop(tmp_path: Path, follower_extra: str, **replace: str) -> Any:
    text = demo_text()
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    lead = write(tmp_path, "leader.toml", demo_text())
    foll = write(tmp_path, "follower.toml", text + "\n" + follower_extra)
    return runner.invoke(app, ["teleop", "--leader", str(lead), "--follower", str(foll),
                               "--dry-run", "--seconds", "0.3"])


# 15: more than the joint's whole range (was a joint-range error, exit 4); 7: half of it (no
# band at all); 5 and 3.6: a band of 4 and 6.8 deg (the joint silently all but frozen)
@pytest.mark.parametrize("margin", [20, 15, 7, 5, 3.6])
def test_a_margin_that_leaves_a_joint_no_room_is_a_config_error(
    tmp_path: Path, margin: float, captured_buses: list[Any]
) -> None:
    # wrist_flex usable -7..7 deg (range_margin 1): 14 deg; a quarter is 3.5
    res = teleop(tmp_path, f"[teleop]\nmargin_deg = {margin}\n", **NARROW)
    assert res.exit_code == 3, res.output
    err = res.stderr.strip().splitlines()
    assert err[-1].startswith("armctl: error:") and "Traceback" not in res.output
    assert "teleop.margin_deg" in res.stderr and "'wrist_flex'" in res.stderr
    assert "at most 3.5 deg" in res.stderr
    assert captured_buses == []  # refused before any port was opened


def test_a_margin_within_a_quarter_of_every_range_is_taken(tmp_path: Path) -> None:
    res = teleop(tmp_path, "[teleop]\nmargin_deg = 3.5\n", **NARROW)
    assert res.exit_code == 0, res.output


@given(st.floats(0, 20))
@settings(max_examples=60, deadline=None)
def test_a_taken_margin_always_leaves_every_joint_half_its_range(margin_deg: float) -> None:
    cfg = so101(f"[teleop]\nmargin_deg = {margin_deg!r}\n", **NARROW)
    try:
        s = settings_for(so101(), cfg)
    except ConfigError as exc:
        assert exc.key == "teleop.margin_deg"
        assert any(4 * math.radians(margin_deg) > j.hi_rad - j.lo_rad for j in cfg.joints)
        return
    for j in cfg.joints:
        assert (j.hi_rad - 2 * s.margin) - j.lo_rad >= (j.hi_rad - j.lo_rad) / 2 - 1e-12


@pytest.mark.parametrize("scale", ["1e-300", "-1e-300", "0.001", "5e-324"])
def test_a_scale_that_freezes_the_joint_is_a_config_error(
    tmp_path: Path, scale: str, captured_buses: list[Any]
) -> None:
    res = teleop(tmp_path, f"[teleop.joints.elbow_flex]\nscale = {scale}\n")
    assert res.exit_code == 3, res.output
    assert "would freeze joint 'elbow_flex'" in res.stderr
    assert "teleop.joints.elbow_flex.scale" in res.stderr and "Traceback" not in res.output
    assert captured_buses == []


def test_zero_is_still_refused_and_a_small_working_scale_is_taken(tmp_path: Path) -> None:
    res = teleop(tmp_path, "[teleop.joints.elbow_flex]\nscale = 0\n")
    assert res.exit_code == 3 and "would freeze the joint" in res.stderr
    # the leader's elbow spans 192 deg (usable): 0.01 moves the follower 1.9 deg over it
    res = teleop(tmp_path, "[teleop.joints.elbow_flex]\nscale = 0.01\n")
    assert res.exit_code == 0, res.output


@given(st.floats(-10, 10, allow_subnormal=True))
@settings(max_examples=80, deadline=None)
def test_every_taken_scale_moves_the_joint(scale: float) -> None:
    cfg = so101(f"[teleop.joints.elbow_flex]\nscale = {scale!r}\n")
    lead = so101()
    try:
        s = settings_for(lead, cfg)
    except ConfigError as exc:
        assert exc.key == "teleop.joints.elbow_flex.scale"
        return
    link = next(lk for lk in s.links if lk.follower == "elbow_flex")
    lj = lead.joint("elbow_flex")
    assert abs(link.scale) * (lj.hi_rad - lj.lo_rad) >= MIN_FOLLOWED_SPAN
