"""The leader gripper's spring-back (``[teleop] gripper_spring_pct`` in the leader's config): off
by default; on, the leader's gripper servo weakly holds its open position, and on every way out of
the session (the end, Ctrl-C, a follower fault) it goes limp with its force limit put back. All
read from the leader's wire trace and its emulated servos."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from armctl.bus.models import model_by_name
from armctl.errors import BusError, ConfigError
from armctl.teleop.loop import Teleop
from tests.support.teleop import Hand, pair, so101

CYCLE = 0.004
STS = model_by_name("sts3215")
GRIPPER = 6
FULL = STS.registers["torque_limit"].default  # 1000: 100 %


def spring_leader(pct: object = 15) -> Any:
    return so101(f"[teleop]\ngripper_spring_pct = {pct}\n")


def writes(wire: Any, register: str) -> list[tuple[int, int]]:
    """(servo, value) of every write of ``register`` on the wire, in order."""
    out = []
    for inst in wire.instructions():
        if inst.instruction in ("write", "sync_write"):
            for sid, regs in inst.registers.items():
                if register in regs:
                    out.append((sid, regs[register]))
    return out


def open_tick(la: Any) -> int:
    g = la.config.gripper
    j = la.joints.index(g.name)
    jm = la.joints
    return round(float(jm.zero[j] + jm.sign[j] * jm.scale[j] * g.open_rad))


def still(t: float) -> np.ndarray:
    q = np.zeros(6)
    q[5] = math.radians(40)
    return q


def ticking(clock: Any, hand: Any) -> Any:
    """A leader hook that also moves the virtual clock on a cycle (``run`` loops by it)."""
    def hook(t: float) -> None:
        hand(t)
        clock.advance(CYCLE)
    return hook


def test_off_by_default_the_leader_is_limp_and_its_limits_untouched() -> None:
    la, fa, clock = pair()
    with la, fa:
        la.bus.sim.clear_trace()
        tele = Teleop(la, fa, leader_hook=ticking(clock, Hand(la, still)))
        tele.run(seconds=0.05)
        wire = la.bus.sim
        assert writes(wire, "torque_limit") == []
        assert writes(wire, "goal_position") == []
        assert all(wire.servo(sid).get("torque_enable") == 0 for sid in la.joints.ids)


def test_the_gripper_holds_open_weakly_and_is_restored_at_the_end() -> None:
    la, fa, clock = pair(leader_cfg=spring_leader(15))
    with la, fa:
        wire = la.bus.sim
        wire.clear_trace()
        tele = Teleop(la, fa)
        tele.prepare()
        servo = wire.servo(GRIPPER)
        # the limit first (verified), then the open position as goal with torque on
        assert writes(wire, "torque_limit") == [(GRIPPER, 150)]
        assert writes(wire, "goal_position") == [(GRIPPER, open_tick(la))]
        assert servo.get("torque_limit") == 150 and servo.get("torque_enable") == 1
        assert [sid for sid in la.joints.ids if wire.servo(sid).get("torque_enable")] == \
            [GRIPPER]  # the other joints stay limp
        order = [i for i, inst in enumerate(wire.instructions())
                 if inst.instruction in ("write", "sync_write")
                 and any("torque_limit" in r or "goal_position" in r
                         for r in inst.registers.values())]
        assert len(order) == 2  # one limit write, then one goal write: nothing else
        for _ in range(400):
            tele.cycle()
            clock.advance(CYCLE)
        # released by the hand: the emulated trigger springs back to open, and so the follower
        # gripper opens too
        assert abs(servo.get("present_position") - open_tick(la)) <= 2
        fg = fa.names.index("gripper")
        assert math.degrees(abs(tele.stream.target[fg] - fa.config.gripper.open_rad)) < 1.0
        wire.clear_trace()
        tele.close()
        assert servo.get("torque_enable") == 0
        assert servo.get("torque_limit") == FULL
        torque = writes(wire, "torque_enable")
        limit = writes(wire, "torque_limit")
        assert torque == [(GRIPPER, 0)] and limit == [(GRIPPER, FULL)]
        t_torque = next(i for i, inst in enumerate(wire.instructions())
                        if "torque_enable" in inst.registers.get(GRIPPER, {}))
        t_limit = next(i for i, inst in enumerate(wire.instructions())
                       if "torque_limit" in inst.registers.get(GRIPPER, {}))
        assert t_torque < t_limit  # limp first: the full limit never drives it


def test_a_squeezed_trigger_closes_the_follower_then_springs_back() -> None:
    la, fa, clock = pair(leader_cfg=spring_leader(20))
    with la, fa:
        tele = Teleop(la, fa)
        tele.prepare()
        servo = la.bus.sim.servo(GRIPPER)
        fg = fa.names.index("gripper")
        closed = round(float(la.joints.zero[fg]))  # closed_deg = 0
        for _ in range(200):  # the fingers hold it closed
            servo.set("present_position", closed)
            tele.cycle()
            clock.advance(CYCLE)
        assert math.degrees(abs(tele.stream.target[fg] - 0.0)) < 1.0
        for _ in range(400):  # and let go
            tele.cycle()
            clock.advance(CYCLE)
        assert math.degrees(abs(tele.stream.target[fg] - fa.config.gripper.open_rad)) < 1.0
        tele.close()


def test_restored_after_ctrl_c() -> None:
    la, fa, clock = pair(leader_cfg=spring_leader(15))
    with la, fa:
        calls = [0]

        def hook(t: float) -> None:
            calls[0] += 1
            clock.advance(CYCLE)
            if calls[0] == 40:
                raise KeyboardInterrupt

        tele = Teleop(la, fa, leader_hook=hook)
        with pytest.raises(KeyboardInterrupt):
            tele.run()
        servo = la.bus.sim.servo(GRIPPER)
        assert servo.get("torque_enable") == 0 and servo.get("torque_limit") == FULL


def test_restored_after_a_follower_fault() -> None:
    la, fa, clock = pair(leader_cfg=spring_leader(15))
    with la, fa:
        calls = [0]

        def hook(t: float) -> None:
            calls[0] += 1
            clock.advance(CYCLE)
            if calls[0] == 20:
                fa.bus.sim.faults.mute(3)

        tele = Teleop(la, fa, leader_hook=hook)
        with pytest.raises(BusError, match="servo 3"):
            tele.run(seconds=5.0)
        servo = la.bus.sim.servo(GRIPPER)
        assert servo.get("torque_enable") == 0 and servo.get("torque_limit") == FULL


def test_restored_when_the_approach_move_fails() -> None:
    la, fa, _ = pair(leader_cfg=spring_leader(15))
    with la, fa:
        fa.bus.sim.faults.mute(2)
        tele = Teleop(la, fa)
        with pytest.raises(BusError):
            tele.run(seconds=1.0)
        servo = la.bus.sim.servo(GRIPPER)
        assert servo.get("torque_enable") == 0 and servo.get("torque_limit") == FULL


@pytest.mark.parametrize("bad", ["70", "-5", "0.5", "true", '"soft"'])
def test_bad_values_are_refused_before_the_bus_is_touched(bad: str) -> None:
    la, fa, _ = pair(leader_cfg=spring_leader(bad))
    with la, fa:
        la.bus.sim.clear_trace()
        with pytest.raises(ConfigError, match="gripper_spring_pct"):
            Teleop(la, fa)
        assert la.bus.sim.instructions() == []


def test_zero_is_off() -> None:
    la, fa, clock = pair(leader_cfg=spring_leader(0))
    with la, fa:
        la.bus.sim.clear_trace()
        Teleop(la, fa, leader_hook=ticking(clock, Hand(la, still))).run(seconds=0.02)
        assert writes(la.bus.sim, "torque_limit") == []
