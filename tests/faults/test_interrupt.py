"""Ctrl-C mid-move: stop commanding at once, hold where the servos are, keep torque on.

Read from the wire: after the interrupt there is exactly one more goal write (the hold), it
equals the present position the servos reported just before it, nothing follows it, and torque
was never switched off.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armctl.arm.core import Arm
from armctl.config import loader as config
from armctl.errors import MoveInterrupted
from tests.support.wirecheck import Rx, Tx, goal_writes_since, torque_writes_since, walk

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = [ROOT / "config" / "planar-2link.toml", ROOT / "config" / "planar-3link.toml"]


def last_reported_positions(wire: Any, before: int) -> dict[int, int]:
    """Present positions as the servos last reported them on the wire before trace[before]."""
    models = {sid: s.model for sid, s in wire.servos.items()}
    present: dict[int, int] = {}
    pending: tuple[int, int] | None = None
    for e in walk(wire):
        if e.index >= before:
            break
        if isinstance(e, Tx):
            if e.inst.instruction in ("read", "sync_read"):
                pending = (e.inst.address or 0, e.inst.size or 0)
            continue
        assert isinstance(e, Rx)
        reg = models[e.servo_id].registers["present_position"]
        if pending is not None and pending[0] <= reg.address and \
                reg.address + reg.size <= pending[0] + pending[1]:
            off = reg.address - pending[0]
            present[e.servo_id] = reg.decode(e.params[off:off + reg.size],
                                             models[e.servo_id].big_endian)
    return present


def interrupted_move(arm: Arm, step: int, target: list[float]) -> tuple[Any, int, MoveInterrupted]:
    wire: Any = arm.bus.sim
    mark: dict[str, int] = {}

    def on_step(k: int, q: np.ndarray) -> None:
        if k == step:
            mark["at"] = len(wire.trace)
            raise KeyboardInterrupt

    arm.on_step = on_step
    with pytest.raises(MoveInterrupted) as info:
        arm.move_to(target)
    return wire, mark["at"], info.value


def check_holding(wire: Any, at: int) -> None:
    after = goal_writes_since(wire, at)
    assert len(after) == 1, f"expected exactly the hold write after Ctrl-C, got {after}"
    index, hold = after[0]
    assert hold == last_reported_positions(wire, index)
    # nothing at all is written after the hold; torque was never switched off
    later = [e for e in walk(wire, index + 1) if isinstance(e, Tx)
             and e.inst.instruction not in ("read", "sync_read", "ping")]
    assert not later, [e.inst.instruction for e in later]
    assert not [t for _, t in torque_writes_since(wire, 0) if 0 in t.values()]
    assert all(s.get("torque_enable") == 1 for s in wire.servos.values())


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
@settings(max_examples=10, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(step=st.integers(1, 40))
def test_ctrl_c_mid_move_holds_where_the_servos_are(cfg_path: Path, step: int) -> None:
    arm = Arm.from_config(cfg_path, dry_run=True)
    with arm:
        wire, at, err = interrupted_move(arm, step, [0.15, 0.05])
        assert f"after {step} of" in str(err)
        assert err.exit_code == 130
        check_holding(wire, at)
    # leaving the context (interrupted) changes nothing on the bus either, and closes it
    check_holding(wire, at)
    assert not arm.bus.is_open


def test_ctrl_c_with_rest_then_limp_policy_keeps_holding() -> None:
    """An interrupted arm must not drop: 'rest-then-limp' cannot rest, so it must hold (the same
    rule the arm applies when homing fails on exit). MoveInterrupted even says 'holding'."""
    cfg = config.load(CONFIGS[0])
    cfg = dataclasses.replace(cfg, motion=dataclasses.replace(cfg.motion,
                                                                on_exit="rest-then-limp"))
    arm = Arm.from_config(cfg, dry_run=True)
    with pytest.raises(MoveInterrupted, match="holding"), arm:
        wire, at, err = interrupted_move(arm, 7, [0.15, 0.05])
        raise err  # leaves the context as the CLI does
    check_holding(wire, at)


def test_ctrl_c_with_limp_policy_goes_limp_as_configured() -> None:
    """'limp' is what the user asked for on every exit: torque off, and no goal after the hold."""
    cfg = config.load(CONFIGS[0])
    cfg = dataclasses.replace(cfg, motion=dataclasses.replace(cfg.motion, on_exit="limp"))
    arm = Arm.from_config(cfg, dry_run=True)
    with pytest.raises(MoveInterrupted), arm:
        wire, at, err = interrupted_move(arm, 7, [0.15, 0.05])
        raise err
    assert len(goal_writes_since(wire, at)) == 1
    assert all(s.get("torque_enable") == 0 for s in wire.servos.values())


def reads_in_a_move(cfg_path: Path) -> int:
    """How many times the host reads the port during the whole move of the test below."""
    arm = Arm.from_config(cfg_path, dry_run=True)
    wire: Any = arm.bus.sim
    real = wire.read
    count = [0]

    def read(size: int = 1) -> bytes:
        count[0] += 1
        return bytes(real(size))

    wire.read = read
    with arm:
        arm.move_to([0.15, 0.05])
    return count[0]


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
@pytest.mark.parametrize("where", [(0.3, 0), (0.3, 1), (0.7, 0), (0.7, 2)])
def test_ctrl_c_inside_a_bus_transaction_still_holds(
    cfg_path: Path, where: tuple[float, int],
) -> None:
    """A real control loop spends most of its time in the SDK waiting for replies, so that is
    where Ctrl-C usually lands. The arm must still write its hold there, and the bus must stay
    usable (the SDK's own busy flag must not be left set). Ctrl-C lands on the port read a
    fraction of the way through the move, and on the reads just after it (within one reply,
    or between two)."""
    fraction, extra = where
    nth_read = int(fraction * reads_in_a_move(cfg_path)) + extra
    arm = Arm.from_config(cfg_path, dry_run=True)
    wire: Any = arm.bus.sim
    real = wire.read
    mark: dict[str, int] = {}
    count = [0]

    def read(size: int = 1) -> bytes:
        count[0] += 1
        if count[0] == nth_read:
            mark["at"] = len(wire.trace)
            raise KeyboardInterrupt
        return bytes(real(size))

    wire.read = read
    with arm:
        with pytest.raises(MoveInterrupted) as info:
            arm.move_to([0.15, 0.05])
        assert "could not read back" not in str(info.value), str(info.value)
        check_holding(wire, mark["at"])
        arm.read_joints()  # the bus still works in this process
