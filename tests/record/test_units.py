"""LeRobot's units against an independent transcription of LeRobot's formulas, on random
calibrations; and ``calibrate --export-lerobot``, with the import-then-export round trip.

The transcription below is written from LeRobot's ``src/lerobot/motors/motors_bus.py``
(``MotorsBus._normalize`` / ``_unnormalize``, scalar Python as there), not from armctl's code.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from armctl.calibration import lerobot as lerobot_import
from armctl.calibration import lerobot_export
from armctl.calibration.result import apply_to_text
from armctl.cli.main import app
from armctl.config import loader as config
from armctl.config.geometry import urdf_limits
from armctl.errors import ArmError, ConfigError
from armctl.record import units
from tests.record.lerobot_formulas import lr_normalize, lr_unnormalize
from tests.support.calibration import ROOT

runner = CliRunner()

MODES = ("range_m100_100", "range_0_100", "degrees")


@st.composite
def motors(draw: Any) -> units.MotorUnits:
    lo = draw(st.integers(0, 4094))
    hi = draw(st.integers(lo + 1, 4095))
    return units.MotorUnits(
        name="m", servo_id=1, mode=draw(st.sampled_from(MODES)), range_min=lo, range_max=hi,
        drive_mode=draw(st.integers(0, 1)), apply_drive_mode=draw(st.booleans()),
        resolution=4096, homing_offset=draw(st.integers(-2047, 2047)))


@given(m=motors(), ticks=st.lists(st.integers(0, 4095), min_size=1, max_size=20))
@settings(max_examples=300, deadline=None)
def test_normalize_is_lerobots_formula(m: units.MotorUnits, ticks: list[int]) -> None:
    got = units.normalize(m, np.array(ticks))
    want = [lr_normalize(t, m.mode, m.range_min, m.range_max,
                         m.apply_drive_mode and bool(m.drive_mode), 4095) for t in ticks]
    assert got.tolist() == pytest.approx(want, abs=1e-9)


@given(m=motors(), data=st.data())
@settings(max_examples=300, deadline=None)
def test_ticks_come_back_exactly_and_lerobot_lands_within_a_tick(m: units.MotorUnits,
                                                                 data: Any) -> None:
    t = data.draw(st.integers(m.range_min, m.range_max))
    v = float(units.normalize(m, np.array([t]))[0])
    back = units.unnormalize(m, np.array([v]))
    assert int(np.rint(back[0])) == t
    lr = lr_unnormalize(v, m.mode, m.range_min, m.range_max,
                        m.apply_drive_mode and bool(m.drive_mode), 4095)
    assert t - 1 <= lr <= t  # LeRobot's int() truncates: a tick low at worst


# ---------------------------------------------------------------- from an armctl calibration
def so101_text() -> str:
    text = (ROOT / "config" / "so101.toml").read_text()
    return text.replace('backend = "feetech"', 'backend = "sim"\nfamily = "feetech"')


#: the shipped SO-101's URDF limits (deg), which a calibration keeps a range inside
LIMITS = urdf_limits("armctl:so101.urdf", None)
TICKS_PER_DEG = 4096 / 360


def half_width_ticks(name: str) -> int:
    """The widest half-range (ticks either side of the middle, which is where an import puts
    the zero) inside the joint's URDF limits; the gripper is not narrowed (LeRobot's gripper
    zero is not the URDF's), so it gets a servo-sized bound instead."""
    if name == "gripper":
        return 1690
    lo, hi = LIMITS[name]
    return math.floor(min(-lo, hi) * TICKS_PER_DEG)


@st.composite
def lerobot_files(draw: Any, *, wide: str | None = None) -> dict[str, dict[str, int]]:
    """LeRobot calibrations of an SO-101 as a real arm records them: each range about its
    middle, between 70 % of the URDF's travel and the most that fits inside its limits (so
    armctl keeps it as it is: the zero an import puts at the middle is half a tick off for an
    odd width, hence the one tick kept clear), wide enough for the shipped config's rest pose.
    ``wide``: that joint's range reaches past its URDF limit instead (LeRobot records what the
    servo reached, which can be past the description's limit), so the import narrows it."""
    out = {}
    for k, name in enumerate(units.LEROBOT_ARM_MOTORS):
        half = half_width_ticks(name)
        width = draw(st.integers(int(1.4 * half), 2 * half - 2))
        if name == wide:
            width = draw(st.integers(2 * half + 4, 2 * half + 300))
        # the middle near the servo's, the whole range on its encoder (0..4095)
        lo = draw(st.integers(max(1700, width // 2), min(2400, 4095 - width + width // 2))
                  ) - width // 2
        out[name] = {"id": k + 1, "drive_mode": draw(st.integers(0, 1)),
                     "homing_offset": draw(st.integers(-2047, 2047)),
                     "range_min": lo, "range_max": lo + width}
    return out


def imported_text(data: dict[str, dict[str, int]]) -> str:
    """The shipped config's text after ``calibrate --import-lerobot`` of ``data``."""
    text = so101_text().replace("open_deg = 80", "open_deg = 60")
    cfg = config.loads(text)
    results, _ = lerobot_import.to_results(cfg, lerobot_import.parse(data))
    return apply_to_text(text, results, all_joints=True)


def imported(data: dict[str, dict[str, int]]) -> config.ArmConfig:
    return config.loads(imported_text(data))


NARROWED = "the URDF's limit is"  # the comment a narrowed end stop carries (calibration.result)


@given(data=lerobot_files())
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_import_then_export_is_byte_stable(data: dict[str, dict[str, int]]) -> None:
    """Every calibration armctl keeps as it is (each range inside the URDF's limits) exports
    to the very bytes LeRobot wrote."""
    text = json.dumps(data, indent=4)  # as LeRobot's draccus.dump(..., indent=4) writes it
    try:
        new = imported_text(json.loads(text))
        cfg = config.loads(new)
    except ArmError:
        assume(False)  # a range the shipped config's other values do not fit
        raise
    assert NARROWED not in new  # kept as it is: nothing narrowed
    assert lerobot_export.to_json(cfg) == text


@given(data=st.sampled_from(units.LEROBOT_ARM_MOTORS[:5]).flatmap(
    lambda name: st.tuples(st.just(name), lerobot_files(wide=name))))
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_a_range_past_the_urdf_limits_is_narrowed_says_so_and_exports_what_is_driven(
        data: tuple[str, dict[str, dict[str, int]]]) -> None:
    """A LeRobot range wider than the description's limits is narrowed on import, with a
    comment in the config naming what was recorded; the export is then the narrowed range
    (what armctl drives), not the recorded one, and the other joints' bytes are unchanged."""
    import tomllib

    wide, lr = data
    try:
        new = imported_text(lr)
        cfg = config.loads(new)
    except ArmError:
        assume(False)
        raise
    table = next(t for t in tomllib.loads(new)["joints"] if t["name"] == wide)
    lines = [ln for ln in new.splitlines() if NARROWED in ln]
    assert lines and all(ln.split("=")[0].strip() in ("min_deg", "max_deg") for ln in lines)
    assert any(f"the URDF's limit is {table['min_deg']:g}" in ln or
               f"the URDF's limit is {table['max_deg']:g}" in ln for ln in lines)
    lim_lo, lim_hi = LIMITS[wide]
    assert lim_lo <= table["min_deg"] and table["max_deg"] <= lim_hi
    out = json.loads(lerobot_export.to_json(cfg))
    for name in units.LEROBOT_ARM_MOTORS:
        if name != wide:
            assert out[name] == lr[name], name
    # the narrowed joint: the ticks of the config's own end stops, from its zero and direction
    # (not armctl's code), inside what LeRobot recorded and narrower than it
    per_deg = table["direction"] * TICKS_PER_DEG
    ends = sorted(round(table["zero_ticks"] + d * per_deg)
                  for d in (table["min_deg"], table["max_deg"]))
    got = out[wide]
    assert [got["range_min"], got["range_max"]] == ends
    assert lr[wide]["range_min"] <= got["range_min"] < got["range_max"] <= lr[wide]["range_max"]
    assert got["range_max"] - got["range_min"] < lr[wide]["range_max"] - lr[wide]["range_min"]
    assert {k: got[k] for k in ("id", "drive_mode", "homing_offset")} == \
        {k: lr[wide][k] for k in ("id", "drive_mode", "homing_offset")}


@given(data=lerobot_files(), mode=st.sampled_from(units.UNITS), seed=st.integers(0, 2**32 - 1))
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_an_arms_angles_in_lerobots_units(data: dict[str, dict[str, int]], mode: Any,
                                          seed: int) -> None:
    """What LeRobot's so101_follower records for the servo ticks armctl read: from the angles
    armctl keeps, through the arm's calibration, equal to LeRobot's formula on the ticks."""
    try:
        cfg = imported(data)
    except ArmError:
        assume(False)
        raise
    rng = np.random.default_rng(seed)
    ticks = np.column_stack([rng.integers(data[n]["range_min"], data[n]["range_max"] + 1, 25)
                             for n in units.LEROBOT_ARM_MOTORS])
    from armctl.plan.model import joint_map

    angles = joint_map(cfg.joints).to_angles(ticks)  # what armctl's reading is, in rad
    um = units.unit_map(cfg, "so101_follower", mode)
    got = um.from_ticks(units.ticks_from_angles(cfg, angles))
    for k, name in enumerate(units.LEROBOT_ARM_MOTORS):
        c = data[name]
        nm = "range_0_100" if name == "gripper" else (
            "degrees" if mode == "degrees" else "range_m100_100")
        want = [lr_normalize(int(t), nm, c["range_min"], c["range_max"],
                             bool(c["drive_mode"]), 4095) for t in ticks[:, k]]
        assert got[:, k].tolist() == pytest.approx(want, abs=1e-9), name
    assert um.to_ticks(got).tolist() == ticks.tolist()


def test_a_robot_type_with_other_joints_is_refused() -> None:
    # a planar arm: its geometry is segments, its joints named as its own (the SO-101's and,
    # since it ships a URDF, the Koch's loader refuses a config joint the URDF lacks, so a
    # renamed joint of theirs no longer loads)
    cfg = config.loads((ROOT / "config" / "planar-3link.toml").read_text())
    assert [j.name for j in cfg.joints] == ["shoulder", "elbow", "wrist"]
    with pytest.raises(ConfigError, match=r"^robot_type koch_follower: the arm has no joint "
                       r"'shoulder_pan' \(LeRobot's koch_follower has shoulder_pan, ") as info:
        units.unit_map(cfg, "koch_follower", "range")
    assert info.value.params == ("robot_type",)  # the CLI spells it --robot-type
    um = units.unit_map(cfg, "my_arm", "degrees")  # an unknown type keeps the config's names
    assert um.feature_names == ["shoulder.pos", "elbow.pos", "wrist.pos"]
    assert um.modes == {"shoulder": "degrees", "elbow": "degrees", "wrist": "degrees"}
    assert units.unit_map(cfg, "my_arm", "range").modes["wrist"] == "range_m100_100"


def test_values_outside_lerobots_bounds_are_refused_not_clipped() -> None:
    um = units.unit_map(config.loads(so101_text()), "so101_follower", "range")
    row = np.zeros((1, 6))
    row[0, 2] = 100.5
    with pytest.raises(ConfigError, match=r"elbow_flex.pos is 100.5 at frame 0"):
        um.to_ticks(row)
    row[0, 2] = math.nan
    with pytest.raises(ConfigError, match="elbow_flex"):
        um.to_ticks(row)


# -------------------------------------------------------------------------------- the CLI
def test_export_lerobot_writes_lerobots_file(tmp_path: Path) -> None:
    src = tmp_path / "so101.toml"
    src.write_text(so101_text().replace("needs_calibration = true", "needs_calibration = false"))
    out = tmp_path / "follower.json"
    r = runner.invoke(app, ["--config", str(src), "calibrate", "--export-lerobot", str(out)])
    assert r.exit_code == 0, r.output
    data = json.loads(out.read_text())
    assert list(data) == list(units.LEROBOT_ARM_MOTORS)
    assert all(list(v) == ["id", "drive_mode", "homing_offset", "range_min", "range_max"]
               for v in data.values())
    assert out.read_text() == lerobot_export.to_json(config.load(src))
    # again: the previous file kept
    r = runner.invoke(app, ["--config", str(src), "calibrate", "--export-lerobot", str(out)])
    assert r.exit_code == 0 and (tmp_path / "follower.json.bak").exists()


def test_export_lerobot_refuses_an_uncalibrated_arm_and_a_bad_place(tmp_path: Path) -> None:
    src = tmp_path / "so101.toml"
    src.write_text(so101_text())
    out = tmp_path / "a.json"
    r = runner.invoke(app, ["--config", str(src), "calibrate", "--export-lerobot", str(out)])
    assert r.exit_code != 0 and "not calibrated" in r.output and not out.exists()
    assert "Traceback" not in r.output
    src.write_text(src.read_text().replace("needs_calibration = true",
                                           "needs_calibration = false"))
    for bad in (tmp_path / "missing" / "a.json", tmp_path, Path("/proc/self/x.json"),
                tmp_path / ("n" * 300 + ".json")):  # over NAME_MAX (255 is a valid name)
        r = runner.invoke(app, ["--config", str(src), "calibrate", "--export-lerobot", str(bad)])
        assert r.exit_code == 3, (bad, r.output)
        assert "Traceback" not in r.output and len(r.output.strip().splitlines()) <= 2
