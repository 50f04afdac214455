"""A move longer than ``motion.max_move_s`` is refused with its duration before it is planned,
and no plan can hold more than ``motion.MAX_SAMPLES`` samples, whatever the limits say.

Issue 9: ``--speed 0.001`` started a 30-hour, 5-million-step plan without a word; ``--duration
1e6`` and ``tip_speed_mm_s = 1e-300`` hung. The refusal must come fast and allocate little."""

from __future__ import annotations

import json
import math
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from armctl.arm.core import Arm
from armctl.config import loader as config
from armctl.errors import MotionError
from armctl.plan import motion as motion
from tests.support.robust import assert_clean, demo_variant, invoke


@pytest.mark.parametrize(("args", "words"), [
    (["move-to-xy", "150", "80", "--speed", "0.1"], ["would take", "300 s", "max_move_s"]),
    (["move-to-xy", "150", "80", "--duration", "600"], ["600 s", "300 s", "max_move_s"]),
    (["move-to-xy", "150", "80", "--duration", "3600"], ["3600 s", "max_move_s"]),
    (["move-to-xy", "150", "80", "--path", "joint", "--duration", "301"], ["301"]),
    (["move-joints", "shoulder=30", "--duration", "1000"], ["1000 s", "max_move_s"]),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_a_too_long_move_is_refused_with_its_duration(args: list[str], words: list[str]) -> None:
    t0 = time.monotonic()
    res = invoke("--json", *args, timeout=20)
    line = assert_clean(res, code=5)
    for w in words:
        assert w in line, line
    # nothing planned, nothing reported as moved: stdout carries only the error (--json)
    assert set(json.loads(res.stdout)) == {"error", "exit_code"}
    assert time.monotonic() - t0 < 10


def test_max_move_s_is_configurable(tmp_path: Path) -> None:
    short = demo_variant(tmp_path, "max_step_deg = 5", "max_step_deg = 5\nmax_move_s = 1")
    assert config.load(short).motion.max_move_s == 1.0
    line = assert_clean(invoke("--config", str(short), "move-to-xy", "150", "80"), code=5)
    assert "would take" in line and "1 s allowed" in line, line
    # the same move with the default limit goes
    assert_clean(invoke("move-to-xy", "150", "80"), code=0)


def test_a_slow_config_refuses_before_planning(tmp_path: Path) -> None:
    """The slowest tip speed a config may give (0.1 mm/s) makes any real move too long: it is
    refused by max_move_s, quickly, instead of planned for hours."""
    slow = demo_variant(tmp_path, "max_step_deg = 5", "max_step_deg = 5\ntip_speed_mm_s = 0.1")
    t0 = time.monotonic()
    line = assert_clean(invoke("--config", str(slow), "move-to-xy", "150", "80", timeout=20),
                        code=5)
    assert "would take" in line
    assert time.monotonic() - t0 < 10


def _peak_mib(fn: object) -> float:
    tracemalloc.start()
    try:
        assert callable(fn)
        fn()
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    return peak / 2**20


@pytest.mark.parametrize("vmax", [1e-9, 1e-300, 5e-324])
def test_planning_memory_is_bounded_whatever_the_limits(vmax: float) -> None:
    """Straight to the planner (no config bounds in the way): a joint speed limit so small that
    the move would need billions of samples is refused before they are allocated."""
    q0, q1 = np.zeros(6), np.full(6, 1.0)
    v, a = np.full(6, vmax), np.full(6, 1.0)

    def plan() -> None:
        with pytest.raises(MotionError, match=r"control samples|would take"):
            motion.plan_joint_move(q0, q1, v, a, 0.02)

    assert _peak_mib(plan) < 5


def test_the_sample_cap_applies_without_a_time_limit() -> None:
    q0, q1 = np.zeros(2), np.full(2, 1.0)
    dt = 0.001
    seconds = motion.MAX_SAMPLES * dt * 1.5
    with pytest.raises(MotionError, match="control samples"):
        motion.plan_joint_move(q0, q1, np.full(2, 1.0), np.full(2, 1.0), dt, duration=seconds)
    # just under the cap is planned
    ok = motion.plan_joint_move(q0, q1, np.full(2, 1.0), np.full(2, 1.0), 0.01, duration=100.0)
    assert abs(ok.steps - 10_001) <= 1 and math.isclose(ok.duration, 100.0)


@pytest.mark.parametrize("speed", [1e-300, 1e-9])
def test_the_python_api_refuses_a_crawl_too(speed: float) -> None:
    with Arm.from_config(None) as arm, pytest.raises(MotionError, match="would take"):
        arm.plan_move_to([0.15, 0.08], speed=speed)


def test_the_python_api_survives_a_huge_speed() -> None:
    """``speed=1e308`` overflowed the time-optimal pass (``OverflowError``): the tip speed is
    then simply no limit, and the joints' own limits time the move."""
    with Arm.from_config(None) as arm:
        plan = arm.plan_move_to([0.15, 0.08], speed=1e308)
        assert 0 < plan.path.duration < 10
