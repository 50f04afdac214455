"""Teleop's own checks, as a Python caller meets them: in the library's words (the parameter, not
a command-line option), against the same ``armctl.bounds`` the CLI's options use, refused before
anything is written; and the calibration gate's refusal, with no override to offer."""

from __future__ import annotations

import math

import pytest

from armctl import bounds
from armctl.errors import CalibrationError, UsageError
from armctl.teleop.loop import Teleop
from tests.support.teleop import pair, so101


@pytest.mark.parametrize("hz", [0.0, -5.0, 0.5, 1000.5, math.inf, math.nan])
def test_a_rate_outside_the_control_bound_is_refused_in_library_words(hz: float) -> None:
    assert bounds.CONTROL_HZ.problem(hz) is not None  # the CLI's --hz refuses it too
    la, fa, _ = pair()
    with pytest.raises(UsageError) as exc:
        Teleop(la, fa, hz=hz)
    assert "the follower goal rate (hz)" in exc.value.message
    assert "--" not in str(exc.value)
    assert la.bus.sim.goal_writes() == [] and fa.bus.sim.goal_writes() == []


@pytest.mark.parametrize("hz", [1.0, 50.0, 1000.0])
def test_every_rate_inside_the_bound_is_taken(hz: float) -> None:
    la, fa, _ = pair()
    assert Teleop(la, fa, hz=hz).hz == hz


@pytest.mark.parametrize("timeout", [0.0, 0.0005, 10.5, math.nan])
def test_a_leader_timeout_outside_its_bound_is_refused(timeout: float) -> None:
    la, fa, _ = pair()
    with pytest.raises(UsageError, match="the leader timeout") as exc:
        Teleop(la, fa, leader_timeout=timeout)
    assert "--" not in str(exc.value)


@pytest.mark.parametrize("seconds", [0.0, -1.0, math.nan, 8 * 24 * 3600.0])
def test_a_session_length_outside_its_bound_is_refused_before_anything_moves(
        seconds: float) -> None:
    la, fa, _ = pair()
    tele = Teleop(la, fa, hz=50)
    with pytest.raises(UsageError, match=r"the session's length \(seconds\)") as exc:
        tele.run(seconds)
    assert "--" not in str(exc.value)
    assert fa.bus.sim.goal_writes() == []  # refused before prepare() moved the follower


def test_the_gate_refuses_an_uncalibrated_follower_with_no_override() -> None:
    bad = so101(**{'kind = "yaw"': 'kind = "yaw"\nneeds_calibration = true'})
    la, fa, _ = pair(so101(), bad)
    with pytest.raises(CalibrationError) as exc:
        Teleop(la, fa)
    assert exc.value.exit_code == 7 and exc.value.override is None  # teleop has no pass
    assert "the follower arm" in exc.value.message and "not calibrated" in exc.value.message
    assert "calibrate" in exc.value.hint and "--allow-uncalibrated" not in str(exc.value)
