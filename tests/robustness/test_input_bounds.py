"""Every number from the command line, a config or a LeRobot import is checked where it is
parsed: finite, in the sane range of its kind (``armctl.bounds``), refused in one line with the
README's exit code (2 usage, 3 config, 7 calibration import), never a traceback or a hang.

Each case here is one the adversarial run of issue 9 found ending in a traceback, a hang or a
runaway plan (or its nearest neighbour)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from armctl import bounds
from armctl.config import loader as config
from armctl.errors import ConfigError
from tests.support.robust import assert_clean, demo_variant, invoke

# (arguments, words the error line must contain, exit code)
CLI_CASES = [
    (["move-to-xy", "150", "80", "--speed", "1e308"], ["--speed", "5000"], 2),
    (["move-to-xy", "150", "80", "--speed", "1e-300"], ["--speed", "0.1"], 2),
    (["move-to-xy", "150", "80", "--speed", "0.001"], ["--speed"], 2),
    (["move-to-xy", "150", "80", "--speed", "nan"], ["--speed", "finite"], 2),
    (["move-to-xy", "150", "80", "--speed", "-inf"], ["--speed"], 2),
    (["move-to-xy", "150", "80", "--duration", "1e308"], ["--duration", "3600"], 2),
    (["move-to-xy", "150", "80", "--duration", "1e6"], ["--duration", "3600"], 2),
    (["move-to-xy", "150", "80", "--duration", "-2"], ["--duration", "positive"], 2),
    (["move-joints", "shoulder=10", "--duration", "inf"], ["--duration", "finite"], 2),
    (["jog", "elbow", "--step", "1e308"], ["--step", "45"], 2),
    (["jog", "elbow", "--step", "0"], ["--step", "positive"], 2),
    (["scan", "--baudrate", "99999999999999999999999"], ["--baudrate"], 2),
    (["scan", "--baudrate", "0"], ["--baudrate", "positive"], 2),
    (["status", "--protocol", "3"], ["--protocol", "1.0 or 2.0"], 2),
    (["torque", "off", "¹"], ["unknown joint", "¹"], 2),
    (["torque", "off", "²³"], ["unknown joint"], 2),
    (["move-joints", "shoulder=30", "shoulder=-30"], ["shoulder", "twice"], 2),
    (["move-joints", "shoulder=¹"], ["JOINT=DEGREES"], 2),
    (["move-joints", "=10"], ["JOINT=DEGREES"], 2),
    (["gripper", "¹"], ["percentage"], 2),
    (["move-to-xy", "1e308", "0"], ["beyond the arm's reach"], 4),
    (["jog", "elbow", "1e308"], ["elbow"], 4),
    (["move-joints", "shoulder=-1e308"], ["shoulder"], 4),
]


@pytest.mark.parametrize(("args", "words", "code"), CLI_CASES,
                         ids=[" ".join(c[0]) for c in CLI_CASES])
def test_bad_numbers_on_the_command_line(args: list[str], words: list[str], code: int) -> None:
    res = invoke(*args)
    line = assert_clean(res, code=code)
    for w in words:
        assert w in line, line


def test_the_same_joint_twice_is_refused_before_any_bus() -> None:
    """``shoulder=30 shoulder=-30`` used to move to -30 silently: now nothing is even opened."""
    res = invoke("--json", "move-joints", "shoulder=30", "shoulder=-30")
    assert_clean(res, code=2)
    assert set(json.loads(res.stdout)) == {"error", "exit_code"}  # no plan, no move


# (edit to the demo arm: old, new; the key named; words; a config is exit code 3)
CONFIG_CASES = [
    (("min_deg = -90", "min_deg = -1e308"), "joints[0].min_deg", "3600"),
    (("max_deg = 90", "max_deg = 1e308"), "joints[0].max_deg", "3600"),
    (("segments_mm = [120, 100]", "segments_mm = [1e308, 100]"), "geometry.segments_mm",
     "10000"),
    (("segments_mm = [120, 100]", "segments_mm = [120, 5e-324]"), "geometry.segments_mm",
     "segment 2"),
    (("max_speed_deg_s = 90", "max_speed_deg_s = 1e308"), "motion.max_speed_deg_s", "10000"),
    (("max_speed_deg_s = 90", "max_speed_deg_s = 1e-300"), "motion.max_speed_deg_s", "1e-300"),
    (("max_speed_deg_s = 90", "max_speed_deg_s = 90\ntip_speed_mm_s = 1e-300"),
     "motion.tip_speed_mm_s", "0.1"),
    (("max_speed_deg_s = 90", "max_speed_deg_s = 90\ntip_speed_mm_s = 1e308"),
     "motion.tip_speed_mm_s", "5000"),
    (("max_accel_deg_s2 = 360", "max_accel_deg_s2 = 1e308"),
     "motion.max_accel_deg_s2", "1000000"),
    (("max_speed_deg_s = 90", "max_speed_deg_s = 90\narrival_timeout_s = 1e308"),
     "motion.arrival_timeout_s", "600"),
    (("max_speed_deg_s = 90", "max_speed_deg_s = 90\nmax_move_s = 1e9"),
     "motion.max_move_s", "3600"),
    (("control_hz = 50", "control_hz = 1e-300"), "motion.control_hz", "1e-300"),
    (("max_step_deg = 5", "max_step_deg = 1e308"), "motion.max_step_deg", "180"),
    (("direction = 1", "direction = 1\nhoming_offset = 1000000000000"),
     "joints[0].homing_offset", "1044479"),
    (("ticks_per_turn = 4096", "ticks_per_turn = 1e308"), "joints[0].ticks_per_turn",
     "ticks"),
    (("direction = 1", "direction = 1\nmax_speed_deg_s = 1e308"), "joints[0].max_speed_deg_s",
     "10000"),
    (("baudrate = 1000000", "baudrate = 9223372036854775807"), "bus.baudrate", "20000000"),
    (('[geometry]', '[geometry]\nshoulder_height_mm = -1e308'), "geometry.shoulder_height_mm",
     "10000"),
]


@pytest.mark.parametrize(("edit", "key", "word"), CONFIG_CASES,
                         ids=[c[0][1].splitlines()[-1] for c in CONFIG_CASES])
def test_bad_numbers_in_a_config(tmp_path: Path, edit: tuple[str, str], key: str,
                                 word: str) -> None:
    path = demo_variant(tmp_path, *edit)
    with pytest.raises(ConfigError) as info:
        config.load(path)
    assert key in str(info.value) and word in str(info.value), str(info.value)
    res = invoke("--config", str(path), "move-to-xy", "150", "80")
    line = assert_clean(res, code=3)
    assert str(path) in line and key in line, line


@pytest.mark.parametrize("bound", [getattr(bounds, n) for n in bounds.__all__ if n != "Bound"],
                         ids=[n for n in bounds.__all__ if n != "Bound"])
def test_every_bound_refuses_non_finite_and_out_of_range(bound: bounds.Bound) -> None:
    for bad in (math.nan, math.inf, -math.inf, 1e308, -1e308, True, "1", None):
        assert bound.problem(bad), bad
    assert bound.problem(bound.hi) is None
    assert bound.problem(bound.lo + (1 if bound.positive else 0)) is None


# ---------------------------------------------------------------------------- LeRobot import
GOOD_LEROBOT = {
    "shoulder": {"id": 1, "drive_mode": 0, "homing_offset": 0, "range_min": 1100,
                 "range_max": 3000},
    "elbow": {"id": 2, "drive_mode": 0, "homing_offset": 0, "range_min": 400,
              "range_max": 3700},
}


def lerobot_with(**changes: object) -> dict[str, dict[str, object]]:
    data = json.loads(json.dumps(GOOD_LEROBOT))
    data["elbow"].update(changes)
    return data


@pytest.mark.parametrize(("changes", "words"), [
    ({"homing_offset": 10**12}, ["elbow", "homing_offset", "1044479"]),
    ({"homing_offset": -(10**300)}, ["elbow", "homing_offset"]),
    ({"id": 10**18}, ["elbow.id"]),
    ({"drive_mode": -1}, ["elbow.drive_mode"]),
    ({"range_max": 10**9}, ["elbow", "outside the servo"]),
    ({"range_min": 1.5}, ["elbow.range_min", "integer"]),
], ids=lambda v: str(v) if isinstance(v, dict) else None)
def test_bad_numbers_in_a_lerobot_import(tmp_path: Path, changes: dict[str, object],
                                         words: list[str]) -> None:
    src = tmp_path / "follower.json"
    src.write_text(json.dumps(lerobot_with(**changes)), encoding="utf-8")
    out = tmp_path / "out.toml"
    res = invoke("calibrate", "--import-lerobot", str(src), "--yes", "--output", str(out))
    line = assert_clean(res, code=7)
    for w in words:
        assert w in line, line
    assert not out.exists()


def test_a_good_lerobot_import_still_works(tmp_path: Path) -> None:
    src = tmp_path / "follower.json"
    src.write_text(json.dumps(GOOD_LEROBOT), encoding="utf-8")
    out = tmp_path / "out.toml"
    res = invoke("calibrate", "--import-lerobot", str(src), "--yes", "--output", str(out))
    assert_clean(res, code=0)
    assert config.load(out).joint("elbow").zero_ticks == 2050
