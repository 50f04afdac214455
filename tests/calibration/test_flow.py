"""The whole flow against the emulated servos, with the test's hand turning them (torque off)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from armctl.calibration.flow import calibrate
from armctl.calibration.unwrap import WrapError
from armctl.config import loader as config
from tests.support.calibration import ScriptedOperator, open_sim, sweep

TPT = 4096

# the hand: per servo, the raw encoder angle at the zero pose, the direction the user calls
# positive (raw sign), and the range relative to the zero pose in raw ticks
PLAN = {
    1: (4000, +1, -540, 760),  # shoulder_pan: its range crosses the encoder's 0/4095
    2: (1800, +1, -900, 1000),
    3: (2500, -1, -1000, 900),  # elbow_flex: mounted the other way round
    4: (2048, +1, -1000, 1000),
    5: (300, +1, -200, 1700),
    6: (1000, +1, -100, 1150),  # gripper: must cover its open angle (80 deg = 910 ticks)
}


def hand_script(plan: dict[int, tuple[int, int, int, int]]) -> list[list[dict[int, int]]]:
    waits: list[list[dict[int, int]]] = [[]]  # zero pose: already there
    for sid, (_, sign, _, _) in plan.items():
        waits.append([{sid: 40 * sign}, {sid: 40 * sign}])  # direction: +80 ticks, positive
    rng: list[dict[int, int]] = []
    for sid, (_, sign, lo, hi) in plan.items():
        # from where the direction step left it (+80 raw ticks the positive way) to both ends
        rng += sweep(sid, lo - 80 * sign, hi - 80 * sign)
    waits.append(rng)
    return waits


def place(bus: object, plan: dict[int, tuple[int, int, int, int]]) -> None:
    for sid, (raw, *_rest) in plan.items():
        bus.sim.servos[sid].set_raw_position(raw)  # type: ignore[attr-defined]


def assert_matches_hand(path: Path, bus: object, plan: dict[int, tuple[int, int, int, int]]
                        ) -> None:
    """Turn each servo to the raw angles the hand used; the saved config must read them as
    0 deg and the range ends, within 1 tick."""
    cfg = config.load(path)
    servos = bus.sim.servos  # type: ignore[attr-defined]
    for j in cfg.joints:
        raw0, sign, lo, hi = plan[j.servo_id]
        assert j.direction == sign, j.name
        s = servos[j.servo_id]
        s.set_raw_position(raw0)
        assert abs(s.get("present_position") - j.zero_ticks) <= 1, j.name
        ends = []
        for rel in (lo, hi):
            s.set_raw_position(raw0 + rel)
            present = s.get("present_position")
            ends.append((present - j.zero_ticks) * j.direction * 360 / TPT)
        want_lo, want_hi = sorted(ends)
        tick = 360 / TPT
        assert abs(math.degrees(j.min_rad) - want_lo) <= tick, j.name
        assert abs(math.degrees(j.max_rad) - want_hi) <= tick, j.name
        assert 0 <= j.zero_ticks <= 4095


def test_full_flow_wrap_and_reversed_joint(so101_file: Path) -> None:
    cfg, bus = open_sim(so101_file)
    before = so101_file.read_bytes()
    place(bus, PLAN)
    op = ScriptedOperator(bus, hand_script(PLAN), answers=[True])
    out = calibrate(cfg, bus, op, source_text=before.decode(), output=so101_file)
    assert out.saved
    new = config.load(so101_file)
    assert new.joint("elbow_flex").direction == -1
    assert all(new.joint(n).direction == 1 for n in ("shoulder_pan", "shoulder_lift", "gripper"))
    # the wrap-crossing joint got a homing offset, written to the servo and to the file
    pan = new.joint("shoulder_pan")
    assert pan.homing_offset is not None and pan.homing_offset != 0
    assert bus.read(1, "homing_offset") == pan.homing_offset
    assert new.joint("shoulder_lift").homing_offset is None  # no offset needed: key not added
    assert_matches_hand(so101_file, bus, PLAN)
    # the previous file is kept, byte for byte
    assert (so101_file.parent / "so101.toml.bak").read_bytes() == before
    assert not new.needs_calibration


def test_comments_and_key_order_survive(so101_file: Path) -> None:
    cfg, bus = open_sim(so101_file)
    old = so101_file.read_text()
    place(bus, PLAN)
    calibrate(cfg, bus, ScriptedOperator(bus, hand_script(PLAN), answers=[True]),
              source_text=old, output=so101_file)
    new = so101_file.read_text()
    comments = [ln for ln in old.splitlines() if ln.lstrip().startswith("#")]
    assert comments and comments == [ln for ln in new.splitlines()
                                     if ln.lstrip().startswith("#")]

    def keys(text: str) -> list[str]:
        return [ln.split("=")[0].strip() for ln in text.splitlines()
                if "=" in ln and not ln.lstrip().startswith("#")]

    new_keys = [k for k in keys(new) if k != "homing_offset"]
    assert new_keys == keys(old)
    # lines that calibration does not own are unchanged
    owned = ("zero_ticks", "direction", "min_deg", "max_deg", "homing_offset",
             "needs_calibration")
    assert ([ln for ln in old.splitlines() if not ln.startswith(owned)]
            == [ln for ln in new.splitlines() if not ln.startswith(owned)])


def test_refused_steps_are_asked_again(so101_file: Path) -> None:
    cfg, bus = open_sim(so101_file)
    place(bus, PLAN)
    waits = hand_script(PLAN)
    # direction of shoulder_pan: first attempt barely moves (5 ticks) -> refused, asked again
    waits.insert(1, [{1: 5}])
    waits[2] = [{1: 40}, {1: 35}]  # second attempt: +80 in total with the first 5
    # range: first attempt leaves wrist_flex (4) still and moves the gripper only 50 ticks
    full = waits[-1]
    first = [m for m in full if 4 not in m and 6 not in m] + [{6: 50}, {6: -50}]
    retry = [m for m in full if 4 in m or 6 in m]
    waits[-1:] = [first, retry]
    op = ScriptedOperator(bus, waits, answers=[True])
    out = calibrate(cfg, bus, op, source_text=so101_file.read_text(), output=so101_file)
    assert out.saved
    refusals = [s for s in op.said if s.strip().startswith("refused")]
    assert "shoulder_pan moved only +5 ticks" in refusals[0]
    assert "wrist_flex never moved" in refusals[1]
    assert "gripper moved through only 4.4 degrees" in refusals[1]
    assert sum("positive direction" in p and "shoulder_pan" in p for p in op.prompts) == 2
    assert len([p for p in op.prompts if "range" in p]) == 2
    assert_matches_hand(so101_file, bus, PLAN)


@pytest.mark.parametrize("at", [0, 3, 7])
def test_interrupt_leaves_file_and_torque_as_found(so101_file: Path, at: int) -> None:
    cfg, bus = open_sim(so101_file)
    before = so101_file.read_bytes()
    place(bus, PLAN)
    bus.set_torque([2, 5], True)  # two servos were holding when calibration started
    op = ScriptedOperator(bus, hand_script(PLAN), answers=[True], interrupt_at=at)
    with pytest.raises(KeyboardInterrupt):
        calibrate(cfg, bus, op, source_text=before.decode(), output=so101_file)
    assert so101_file.read_bytes() == before
    assert not (so101_file.parent / "so101.toml.bak").exists()
    torque = {sid: bus.sim.servos[sid].get("torque_enable") for sid in range(1, 7)}
    assert torque == {1: 0, 2: 1, 3: 0, 4: 0, 5: 1, 6: 0}
    assert all(bus.read(sid, "homing_offset") == 0 for sid in range(1, 7))


def test_declining_to_save_changes_nothing(so101_file: Path) -> None:
    cfg, bus = open_sim(so101_file)
    before = so101_file.read_bytes()
    place(bus, PLAN)
    out = calibrate(cfg, bus, ScriptedOperator(bus, hand_script(PLAN), answers=[False]),
                    source_text=before.decode(), output=so101_file)
    assert not out.saved and so101_file.read_bytes() == before
    assert bus.read(1, "homing_offset") == 0  # the offset is written only with the save


def test_one_joint_only(so101_file: Path) -> None:
    cfg, bus = open_sim(so101_file)
    plan = {3: PLAN[3]}
    place(bus, plan)
    op = ScriptedOperator(bus, hand_script(plan), answers=[True])
    calibrate(cfg, bus, op, source_text=so101_file.read_text(), output=so101_file,
              joints=["elbow_flex"])
    new = config.load(so101_file)
    assert new.joint("elbow_flex").direction == -1
    assert new.joint("shoulder_pan") == cfg.joint("shoulder_pan")
    assert new.needs_calibration  # only one joint was done


def test_dynamixel_range_across_the_encoder_wrap_is_refused(koch_file: Path) -> None:
    cfg, bus = open_sim(koch_file)
    before = koch_file.read_bytes()
    plan = {1: (4000, +1, -600, 600)}
    place(bus, plan)
    op = ScriptedOperator(bus, hand_script(plan), answers=[True])
    with pytest.raises(WrapError, match="re-seat"):
        calibrate(cfg, bus, op, source_text=before.decode(), output=koch_file,
                  joints=["shoulder_pan"])
    assert koch_file.read_bytes() == before


def test_dynamixel_flow_saves(koch_file: Path) -> None:
    cfg, bus = open_sim(koch_file)
    # the lift's range inside the Koch description's 0 .. 126 deg, wide enough for its rest
    plan = {1: (2000, -1, -1200, 1300), 2: (1500, +1, 12, 1410)}
    place(bus, plan)
    op = ScriptedOperator(bus, hand_script(plan), answers=[True, True])
    out = calibrate(cfg, bus, op, source_text=koch_file.read_text(), output=koch_file,
                    joints=["shoulder_pan", "shoulder_lift"], write_servo_limits=True)
    assert out.saved and out.limits_written
    new = config.load(koch_file)
    pan = new.joint("shoulder_pan")
    assert pan.direction == -1 and abs(pan.zero_ticks - 2000) <= 1
    lo = bus.read(1, "min_position_limit")
    hi = bus.read(1, "max_position_limit")
    assert abs(lo - 800) <= 1 and abs(hi - 3300) <= 1


def test_gripper_open_outside_the_new_range_is_asked_for(so101_file: Path) -> None:
    """open_deg = 80 no longer fits the range the hand recorded: the flow asks the hand to show
    the open position (instead of saving a config that would not load), and saves that."""
    cfg, bus = open_sim(so101_file)
    plan = dict(PLAN)
    plan[6] = (1000, +1, -100, 400)  # 400 ticks = 35 deg: open_deg = 80 is outside
    place(bus, plan)
    # the range sweep leaves the gripper where the direction step put it (+80 raw ticks from
    # the zero pose); the hand opens it 350 more
    waits = [*hand_script(plan), [{6: 175}, {6: 175}]]
    op = ScriptedOperator(bus, waits, answers=[True])
    out = calibrate(cfg, bus, op, source_text=so101_file.read_text(), output=so101_file)
    assert out.saved
    assert "fully OPEN" in op.prompts[-1]
    grip = config.load(so101_file).joint("gripper")
    assert math.degrees(grip.open_rad or 0) == pytest.approx(430 * 360 / TPT, abs=0.1)
    assert grip.min_rad <= (grip.open_rad or 0) <= grip.max_rad
