"""Each fault injected into the simulated bus under a real move, through the real backends.

For every fault: the typed error (its message names the servo, or the flag), nothing written
after the fault (read from the wire's trace), the others left holding, and the port released.
Recoverable faults (one corrupt reply, every Nth reply dropped) are absorbed by the bounded
retries and the move completes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armctl.arm.core import Arm
from armctl.errors import (
    BusError,
    BusTimeoutError,
    CorruptReplyError,
    HardwareError,
    PortUnavailableError,
)
from tests.support.wirecheck import (
    audit_goals,
    first_failed_read,
    goal_writes_since,
    instructions_since,
    torque_writes_since,
)

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = [ROOT / "config" / "planar-2link.toml", ROOT / "config" / "planar-3link.toml"]
TARGET = [0.15, 0.05]
FAULT_STEP = 5


def move_with_fault(
    cfg_path: Path, fault: Callable[[Any], None], *, step: int = FAULT_STEP
) -> tuple[Arm, Any, int, BaseException | None]:
    """Move to TARGET; at ``step``, apply ``fault(wire)``. Returns (arm, wire, trace index of
    the fault, the exception or None)."""
    arm = Arm.from_config(cfg_path, dry_run=True)
    wire: Any = arm.bus.sim
    mark: dict[str, int] = {}

    def on_step(k: int, q: np.ndarray) -> None:
        if k == step:
            mark["at"] = len(wire.trace)
            fault(wire)

    error: BaseException | None = None
    try:
        with arm:
            arm.on_step = on_step
            arm.move_to(TARGET)
    except BusError as exc:
        error = exc
    assert "at" in mark, "the move ended before the fault was injected"
    return arm, wire, mark["at"], error


def assert_nothing_written_after(wire: Any, at: int) -> None:
    after = instructions_since(wire, at)
    writes = [i.instruction for i in after if i.instruction not in ("read", "sync_read", "ping")]
    assert not writes, f"written after the fault: {writes}"


def assert_released(arm: Arm) -> None:
    assert not arm.bus.is_open
    # and the same bus can be opened again (nothing left half-open)
    arm.bus.sim.faults.clear()
    arm.bus.open()
    try:
        assert arm.bus.ping(1) > 0
    finally:
        arm.bus.close()


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_servo_stops_answering_mid_move(cfg_path: Path) -> None:
    arm, wire, at, err = move_with_fault(cfg_path, lambda w: w.faults.mute(2))
    assert isinstance(err, BusTimeoutError)
    assert err.servo_id == 2
    assert "servo 2" in str(err) and "stopped" in str(err)
    assert_nothing_written_after(wire, at)
    # the others are left holding: torque still on, never switched off
    assert all(s.get("torque_enable") == 1 for sid, s in wire.servos.items() if sid != 2)
    assert not [t for _, t in torque_writes_since(wire, 0) if 0 in t.values()]
    assert_released(arm)


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_corrupt_replies_mid_move(cfg_path: Path) -> None:
    arm, wire, at, err = move_with_fault(cfg_path, lambda w: w.faults.corrupt_replies(None, 2))
    assert isinstance(err, CorruptReplyError)
    assert err.servo_id == 2 and "servo 2" in str(err)
    assert "3 tries" in str(err)  # retries=2 (the config default): bounded, and said so
    assert_nothing_written_after(wire, at)
    assert_released(arm)


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_hardware_error_mid_move(cfg_path: Path) -> None:
    arm, wire, at, err = move_with_fault(
        cfg_path, lambda w: w.faults.set_hardware_error(2, "overload"))
    assert isinstance(err, HardwareError)
    assert err.servo_id == 2
    assert "servo 2" in str(err) and "overload" in str(err)
    assert_nothing_written_after(wire, at)
    assert not arm.bus.is_open


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_hardware_error_keeps_its_flags_through_the_arm(cfg_path: Path) -> None:
    """``HardwareError.flags`` is how a program learns the reason; the arm must not drop it."""
    _, _, _, err = move_with_fault(cfg_path, lambda w: w.faults.set_hardware_error(2, "overload"))
    assert isinstance(err, HardwareError)
    assert "overload" in err.flags


@pytest.mark.parametrize("flag", ["overload", "overheating", "input_voltage", "electrical_shock"])
def test_hardware_error_before_a_move_refuses_it(flag: str) -> None:
    with Arm.from_config(CONFIGS[0], dry_run=True) as arm:
        wire: Any = arm.bus.sim
        wire.faults.set_hardware_error(1, flag)
        start = len(wire.trace)
        with pytest.raises(HardwareError, match=flag) as info:
            arm.move_to(TARGET)
        assert info.value.servo_id == 1
        assert not goal_writes_since(wire, start)
        assert not torque_writes_since(wire, start)


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_port_vanishes_mid_move(cfg_path: Path) -> None:
    arm, wire, at, err = move_with_fault(cfg_path, lambda w: w.faults.disconnect_after(0))
    assert isinstance(err, PortUnavailableError)
    assert "vanished" in str(err) and "stopped after" in str(err)
    # at most the packet that was on its way when the adapter went; it was never answered
    after = wire.trace[at:]
    assert len(after) <= 1 and all(t.direction == "tx" for t in after)
    assert_nothing_written_after(wire, at)
    assert not arm.bus.is_open
    arm.bus.close()  # closing a vanished port again is harmless


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_one_corrupt_reply_is_retried_and_the_move_completes(cfg_path: Path) -> None:
    arm, wire, at, err = move_with_fault(cfg_path, lambda w: w.faults.corrupt_replies(1, 2))
    assert err is None
    assert first_failed_read(wire, at) is not None  # the corrupt reply did reach the host
    assert np.linalg.norm(arm.tip(np.array(list(_final_angles(arm, wire))))
                          - np.array(TARGET)) < 1e-3
    audit = audit_goals(wire, arm.config, [0])
    assert not audit.violations, audit.violations[:5]


def _drop_n(cfg_path: Path) -> int:
    # A sync read fails if any one of its n replies is lost; pick N so that at most two reads
    # in a row fail (retries=2 then always recovers): 3 for two servos, 7 for three.
    return 3 if "2link" in cfg_path.stem else 7


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_every_nth_reply_dropped_is_recovered_by_retries(cfg_path: Path) -> None:
    n = _drop_n(cfg_path)
    arm, wire, at, err = move_with_fault(cfg_path, lambda w: w.faults.drop_every(n), step=1)
    assert err is None, err
    reads = [i for i in instructions_since(wire, at) if i.instruction == "sync_read"]
    steps = len(goal_writes_since(wire, at))
    assert len(reads) > steps + 10  # retries really happened
    final = np.array(list(_final_angles(arm, wire)))
    assert np.linalg.norm(arm.tip(final) - np.array(TARGET)) < 1e-3
    audit = audit_goals(wire, arm.config, [0])
    assert not audit.violations, audit.violations[:5]


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_dropped_replies_without_retries_fail_typed(cfg_path: Path, tmp_path: Path) -> None:
    from tests.support.faults import write_config

    cfg = write_config(tmp_path, cfg_path.stem, retries=0)
    n = _drop_n(cfg_path)
    arm, wire, at, err = move_with_fault(cfg, lambda w: w.faults.drop_every(n), step=1)
    assert isinstance(err, BusTimeoutError)
    assert err.servo_id is not None and f"servo {err.servo_id}" in str(err)
    failed = first_failed_read(wire, at)
    assert failed is not None
    assert_nothing_written_after(wire, failed)
    assert instructions_since(wire, failed + 1) == []  # no retry either: retries = 0
    assert not arm.bus.is_open


def _final_angles(arm: Arm, wire: Any) -> list[float]:
    """Joint angles from the servos' last goals on the wire, through the config's numbers."""
    from tests.support.wirecheck import joint_limits

    last = goal_writes_since(wire, 0)[-1][1]
    lims = joint_limits(arm.config)
    return [lims[sid].angle(last[sid]) for sid in arm.joints.ids]


def test_muted_servo_at_open_names_the_joint() -> None:
    arm = Arm.from_config(CONFIGS[1], dry_run=True)
    wire: Any = arm.bus.sim
    wire.faults.mute(3)
    with pytest.raises(BusTimeoutError, match=r"'wrist'.*servo id 3") as info:
        arm.open()
    assert info.value.servo_id == 3
    assert not arm.bus.is_open
    assert not goal_writes_since(wire, 0) and not torque_writes_since(wire, 0)
    assert math.isfinite(info.value.exit_code)
