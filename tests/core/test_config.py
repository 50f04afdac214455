"""The config loader: shipped files load, and every kind of mistake is refused with the file, the
key and what is wrong."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from armctl.config import loader as config
from armctl.errors import ArmError, ConfigError

ROOT = Path(__file__).resolve().parents[2]
# the arm templates (config/ links to armctl/data/, which also holds the built-in demo arms)
SHIPPED = sorted(p for p in (ROOT / "config").glob("*.toml") if not p.name.startswith("demo-"))
BASE = (ROOT / "config" / "planar-2link.toml").read_text()


def test_every_shipped_config_loads() -> None:
    assert {p.name for p in SHIPPED} >= {
        "planar-2link.toml", "planar-3link.toml", "so101.toml", "koch.toml"
    }
    for p in SHIPPED:
        cfg = config.load(p)
        assert cfg.joints and cfg.segments


def test_planar_2link_matches_the_spec() -> None:
    cfg = config.load(ROOT / "config" / "planar-2link.toml")
    assert cfg.bus.backend == "dynamixel" and cfg.bus.protocol == 2.0
    assert cfg.bus.baudrate == 1_000_000
    assert [(j.name, j.servo_id, j.model) for j in cfg.joints] == [
        ("shoulder", 1, "xl430-w250"), ("elbow", 2, "xl430-w250")]
    assert cfg.segments == pytest.approx((0.120, 0.100))
    sh, el = cfg.joints
    assert (sh.zero_ticks, sh.direction, sh.ticks_per_turn) == (2048, 1, 4096)
    assert math.degrees(sh.min_rad) == pytest.approx(-90)
    assert math.degrees(el.max_rad) == pytest.approx(150)


def test_planar_3link_matches_the_spec() -> None:
    cfg = config.load(ROOT / "config" / "planar-3link.toml")
    assert cfg.bus.backend == "feetech" and cfg.bus.baudrate == 1_000_000
    assert [j.name for j in cfg.joints] == ["shoulder", "elbow", "wrist"]
    assert [j.model for j in cfg.joints] == ["sts3215"] * 3
    assert cfg.segments == pytest.approx((0.12, 0.10, 0.06))
    assert [round(math.degrees(j.max_rad)) for j in cfg.joints] == [90, 150, 120]


def test_yaw_arms_are_marked_for_calibration() -> None:
    for name in ("so101.toml", "koch.toml"):
        cfg = config.load(ROOT / "config" / name)
        assert cfg.kind == "yaw" and cfg.needs_calibration
        assert cfg.gripper is not None
        assert cfg.joints[0].role == "yaw"


def test_builtin_demo_is_simulated() -> None:
    cfg = config.builtin_demo()
    assert cfg.builtin and cfg.bus.backend == "sim"


@pytest.mark.parametrize(
    ("edit", "key", "words"),
    [
        (("id = 2", "id = 1"), "joints", "used by two joints"),
        (("min_deg = -90", "min_deg = 95"), "min_deg", "must be below"),
        (('backend = "dynamixel"', 'backend = "canbus"'), "bus.backend", "unknown backend"),
        (("segments_mm = [120, 100]", "segments_mm = [120]"), "segments_mm", "must match"),
        (("segments_mm = [120, 100]", "segments_mm = [120, -100]"), "segments_mm", "positive"),
        (("direction = 1\nticks_per_turn = 4096\nmin_deg = -150", "direction = 2\n"
          "ticks_per_turn = 4096\nmin_deg = -150"), "direction", "1 or -1"),
        (('model = "xl430-w250"', 'model = "xl999"'), "model", "unknown servo model"),
        (("zero_ticks = 2048", "zero_ticks = 9000"), "zero_ticks", "outside"),
        (("max_deg = 150", "max_deg = 190"), "max_deg", "outside the servo"),
        (("protocol = 2.0", "protocol = 3.0"), "protocol", "1.0 or 2.0"),
        (("zero_ticks = 2048", 'zero_ticks = "2048"'), "zero_ticks", "expected integer"),
        (("control_hz = 50", "control_hz = -5"), "control_hz", "positive"),
    ],
)
def test_mistakes_are_refused_with_key(edit: tuple[str, str], key: str, words: str) -> None:
    old, new = edit
    assert old in BASE
    text = BASE.replace(old, new, 1)
    with pytest.raises(ConfigError) as info:
        config.loads(text, path=Path("arm.toml"))
    msg = str(info.value)
    assert "arm.toml" in msg and key in msg and words in msg
    assert "\n" not in msg


def test_unknown_key_is_an_error_not_ignored() -> None:
    text = BASE.replace("zero_ticks = 2048", "zero_ticks = 2048\nzero_tiks = 2048", 1)
    with pytest.raises(ConfigError, match=r"joints\[0\]\.zero_tiks: unknown key"):
        config.loads(text, path=Path("a.toml"))
    text = BASE + "\n[extra]\nx = 1\n"
    with pytest.raises(ConfigError, match="extra: unknown key"):
        config.loads(text)


def test_bad_toml_and_missing_file() -> None:
    with pytest.raises(ConfigError, match="not valid TOML"):
        config.loads("name = ", path=Path("x.toml"))
    with pytest.raises(ConfigError, match="not found"):
        config.load("/nonexistent/arm.toml")


def test_errors_are_value_errors_too() -> None:
    with pytest.raises(ValueError):
        config.loads("kind = 'spiral'")
    assert issubclass(ConfigError, ArmError)
