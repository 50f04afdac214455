"""Issue 13 in the stream loops: teleop's follower and ``arm.follow()`` are watched like a move
(health reads, the torque check, stall stops), and no control cycle carries more than one
periodic read. Everything is read from the follower's own wire trace: the host's packets,
decoded per the servo models."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

from armctl.arm.core import TORQUE_CHECK_EVERY, Arm
from armctl.arm.watch import WatchStop
from armctl.bus.models import model_by_name
from armctl.clock import VirtualClock
from armctl.errors import MotionError
from armctl.teleop.loop import Teleop
from tests.support.teleop import Hand, pair, so101

CYCLE = 0.004
STS = model_by_name("sts3215")
TORQUE = STS.registers["torque_enable"].address
POSITION = STS.registers["present_position"].address
HEALTH = min(STS.registers[n].address for n in ("present_load", "present_voltage",
                                                 "present_temperature"))


def kinds(wire: Any) -> list[str]:
    """The follower wire's host packets in order: "goal", "torque" (a read of torque_enable),
    "health" (a read starting at the health block), "position" (a read of present_position),
    "other"."""
    out = []
    for inst in wire.instructions():
        if inst.instruction == "sync_write" and inst.address == STS.registers[
                "goal_position"].address:
            out.append("goal")
        elif inst.instruction in ("read", "sync_read"):
            out.append({TORQUE: "torque", HEALTH: "health", POSITION: "position"}.get(
                inst.address, "other"))
        else:
            out.append("other")
    return out


def between_goals(seq: list[str]) -> list[list[str]]:
    """The reads between consecutive goal writes."""
    groups: list[list[str]] = []
    current: list[str] | None = None
    for k in seq:
        if k == "goal":
            if current is not None:
                groups.append(current)
            current = []
        elif current is not None:
            current.append(k)
    return groups


def smooth(t: float) -> np.ndarray:
    q = np.radians(15.0) * np.sin(2 * math.pi * t / 4.0 + np.arange(6))
    q[5] += math.radians(40)
    return q


def drive(tele: Teleop, clock: VirtualClock, seconds: float) -> None:
    end = clock.now() + seconds
    while clock.now() < end:
        tele.cycle()
        clock.advance(CYCLE)


@pytest.mark.parametrize("pipelined", [False, True], ids=["read", "asked-ahead"])
def test_teleop_watches_the_follower_one_periodic_read_a_cycle(pipelined: bool) -> None:
    la, fa, clock = pair()
    with la, fa:
        tele = Teleop(la, fa, leader_hook=Hand(la, smooth))
        tele.prepare()
        tele.reader.pipelined = pipelined  # as on a port whose replies take time
        wire = fa.bus.sim
        wire.clear_trace()
        drive(tele, clock, 3.0)
        seq = kinds(wire)
        groups = between_goals(seq)
        assert len(groups) > 500
        assert max(len(g) for g in groups) <= 1  # never two periodic reads in one cycle
        # health reads at the watch's rate, every servo in turn
        rate = fa.config.watch.rate_hz
        health = [i for i in wire.instructions() if i.instruction == "read"
                  and i.address == HEALTH]
        assert abs(len(health) - 3.0 * rate) <= 2
        assert {i.id for i in health} == set(fa.joints.ids)
        # the torque check, all servos in one sync read, every few control periods
        torque = [i for i in wire.instructions() if i.instruction == "sync_read"
                  and i.address == TORQUE]
        expected = 3.0 * fa.config.motion.control_hz / TORQUE_CHECK_EVERY
        assert abs(len(torque) - expected) <= 0.1 * expected + 2
        assert all(set(i.ids) == set(fa.joints.ids) for i in torque)
        assert seq.count("position") >= 3.0 * 30 - 3  # and the 30 Hz read-back goes on


@pytest.mark.parametrize("pipelined", [False, True], ids=["read", "asked-ahead"])
def test_teleop_stops_when_a_follower_servo_goes_limp(pipelined: bool) -> None:
    la, fa, clock = pair()
    with la, fa:
        tele = Teleop(la, fa, leader_hook=Hand(la, smooth))
        tele.prepare()
        tele.reader.pipelined = pipelined  # as on a port whose replies take time
        drive(tele, clock, 0.3)
        # the loss comes just before a torque check (the check reads before the cycle's goal:
        # a goal would switch an STS3215's torque back on, hiding it)
        while not fa.watch.torque_due(clock.now()):
            drive(tele, clock, CYCLE / 2)
        wire = fa.bus.sim
        wire.clear_trace()
        wire.servo(3).set("torque_enable", 0)  # the firmware's own protection, say
        with pytest.raises(MotionError, match=r"'elbow_flex' \(servo 3\) went limp"):
            drive(tele, clock, 1.0)
        assert wire.goal_writes() == []  # not one goal after the loss
        assert wire.servo(3).get("torque_enable") == 0
        reads = [i for i in wire.instructions() if i.instruction == "sync_read"]
        assert [i.address for i in reads] == [TORQUE]


@pytest.mark.parametrize("pipelined", [False, True], ids=["read", "asked-ahead"])
def test_teleop_acts_on_an_overheating_follower_servo(pipelined: bool) -> None:
    la, fa, clock = pair()
    with la, fa:
        said: list[str] = []
        fa.watch.notify = said.append
        tele = Teleop(la, fa, leader_hook=Hand(la, smooth))
        tele.prepare()
        tele.reader.pipelined = pipelined  # as on a port whose replies take time
        act = fa.watch.servos[1][2].temperature_act
        fa.bus.sim.servo(2).set("present_temperature", int(act) + 2)
        with pytest.raises(WatchStop, match=r"servo 2 \(shoulder_lift\).*temperature"):
            drive(tele, clock, 5.0)
        # it was read in turn, like in a move: within one round of the six servos
        assert clock.now() <= 6 / fa.config.watch.rate_hz + 1.0


def test_follow_stream_is_read_back_and_watched() -> None:
    clock = VirtualClock()
    with Arm.from_config(so101(), clock=clock) as arm:
        f = arm.follow(thread=False).start()
        wire = arm.bus.sim
        wire.clear_trace()
        f.set_joints({"shoulder_pan": math.radians(30)})
        for _ in range(200):
            f.step()
            clock.advance(arm.dt)
        seq = kinds(wire)
        groups = between_goals(seq)
        # every step reads the positions back, plus at most one periodic read
        assert all(g[0] == "position" and len(g) <= 2 for g in groups)
        assert any("torque" in g for g in groups) and any("health" in g for g in groups)
        # a brown-out right after a goal (as the move test has it: the next goal would switch
        # an STS3215's torque back on), during the step's read-back
        real = arm.bus.read_positions

        def read_back(ids: Any) -> Any:
            out = real(ids)
            if (arm.watch._cycles + 1) % TORQUE_CHECK_EVERY == TORQUE_CHECK_EVERY - 1:
                wire.servo(1).power_cycle()  # just before this step's torque check
                arm.bus.read_positions = real  # type: ignore[method-assign]
            return out

        arm.bus.read_positions = read_back  # type: ignore[method-assign]
        wire.clear_trace()
        with pytest.raises(MotionError, match=r"'shoulder_pan' \(servo 1\) went limp"):
            for _ in range(10):
                f.step()
                clock.advance(arm.dt)
        assert len(wire.goal_writes()) <= TORQUE_CHECK_EVERY  # found within the check's period
        assert wire.servo(1).get("torque_enable") == 0
        f.close()


def test_a_move_carries_at_most_one_periodic_read_a_step() -> None:
    clock = VirtualClock()
    with Arm.from_config(so101(), clock=clock) as arm:
        wire = arm.bus.sim
        wire.clear_trace()
        arm.move_joints({"shoulder_pan": math.radians(40), "elbow_flex": math.radians(30)})
        groups = between_goals(kinds(wire))[1:]  # from the first step on (not the engage)
        assert len(groups) > 30
        # the read-back, then at most one of: the torque check, a health read
        assert all(g[0] == "position" and len(g) <= 2 for g in groups)
        extra = [g[1] for g in groups if len(g) == 2]
        torque_steps = [k for k, g in enumerate(groups) if "torque" in g]
        assert "health" in extra and "torque" in extra
        # the torque check keeps its period: every TORQUE_CHECK_EVERY steps
        assert all(b - a == TORQUE_CHECK_EVERY for a, b in itertools.pairwise(torque_steps))
