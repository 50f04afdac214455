"""A sync read split in two (``Bus.ask_positions`` / ``take_positions``), as teleop uses it to keep
the leader's wire busy while the follower's goals are computed and written.

What must hold: the take is the servos' state when they were asked (never older, never another
request's answer); anything else done on the bus in between is answered right and never meets
the replies in flight (they are waited for and dropped first, so on a half-duplex wire nothing
is sent while the servos are answering); a take with nothing asked is a read now; late replies
never become values; and a dropped read leaves the line clean.
"""

from __future__ import annotations

import time
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.bus.sim import SimWire
from armctl.bus.simbus import create_sim_bus
from armctl.clock import RealClock, VirtualClock
from armctl.errors import BusError

IDS = (1, 2, 3)
FAMILIES = [("feetech", None, "sts3215"), ("dynamixel", 2.0, "xl430-w250"),
            ("dynamixel", 1.0, "ax-12a")]  # AX-12A: no sync read, the take reads


def sim_bus(family: str, protocol: float | None, model: str, clock: Any = None) -> Any:
    bus = create_sim_bus(family, protocol=protocol, servos=dict.fromkeys(IDS, model),
                         clock=clock or VirtualClock())
    bus.open()
    for sid in IDS:
        bus.sim.servo(sid).set_raw_position(1000 + 300 * sid)
    return bus


def truth(bus: Any) -> dict[int, int]:
    return {sid: bus.sim.servo(sid).get("present_position") for sid in IDS}


@pytest.mark.parametrize("family,protocol,model", FAMILIES, ids=[f[2] for f in FAMILIES])
def test_the_take_is_the_state_when_asked_and_a_take_alone_reads_now(
    family: str, protocol: float | None, model: str,
) -> None:
    bus = sim_bus(family, protocol, model)
    asked = truth(bus)
    bus.ask_positions(list(IDS))
    bus.sim.servo(2).set_raw_position(3000)  # the hand moves after the servos answered
    got = bus.take_positions(list(IDS))
    if model == "ax-12a":
        assert got == truth(bus)  # no sync read: nothing was asked ahead, the take reads now
    else:
        assert got == asked
    assert bus.take_positions(list(IDS)) == truth(bus)  # nothing asked: a read now
    assert bus.sim.in_waiting == 0


OPS = st.sampled_from(["read", "torque", "goal", "ping", "positions", "hand"])


@pytest.mark.parametrize("family,protocol,model", FAMILIES[:2], ids=[f[2] for f in FAMILIES[:2]])
@settings(max_examples=10, deadline=None)
@given(between=st.lists(OPS, max_size=3), probability=st.floats(0.0, 0.5),
       seed=st.integers(0, 2**16))
def test_whatever_happens_between_ask_and_take_every_value_is_the_truth_or_an_error(
    family: str, protocol: float | None, model: str, between: list[str], probability: float,
    seed: int,
) -> None:
    bus = sim_bus(family, protocol, model)
    bus.set_torque(list(IDS), True)
    wire = bus.sim
    wire.faults.late_replies(probability, seed=seed)  # 2-30 ms late, on the wall clock
    for _round in range(3):
        asked = truth(bus)
        try:
            bus.ask_positions(list(IDS))
        except BusError:
            continue
        touched = False
        for op in between:
            try:
                if op == "read":
                    assert bus.read(2, "present_position") == wire.servo(2).get(
                        "present_position")
                elif op == "torque":
                    assert bus.read(1, "torque_enable") == 1
                elif op == "goal":
                    bus.write_goals(truth(bus))
                elif op == "ping":
                    assert bus.ping(3) == bus.models[3].model_number
                elif op == "positions":
                    assert bus.read_positions(list(IDS)) == truth(bus)
                else:  # the hand moves the arm: only a later read may see it
                    wire.servo(1).set_raw_position(500 + 100 * _round)
                    continue
            except BusError:
                pass
            touched = True
        try:
            got = bus.take_positions(list(IDS))
        except BusError:
            continue
        if touched:  # the request in flight was dropped: the take read afresh
            assert got == truth(bus)
        else:
            assert got in (asked, truth(bus))  # the answer asked for, or after a retry: now


def realtime_bus(model: str, family: str, protocol: float | None) -> tuple[Any, SimWire]:
    bus = sim_bus(family, protocol, model, clock=RealClock())
    wire = bus.sim
    bus.engage(truth(bus))  # torque on, holding where they are: nothing moves
    wire.realtime = True  # bytes and return delays take their time, on the wall clock
    return bus, wire


@pytest.mark.parametrize("family,protocol,model", FAMILIES[:2], ids=[f[2] for f in FAMILIES[:2]])
def test_nothing_is_sent_while_the_servos_answer_a_read_in_flight(
    family: str, protocol: float | None, model: str,
) -> None:
    bus, wire = realtime_bus(model, family, protocol)
    for sid in IDS:
        wire.servo(sid).set("return_delay", 250)  # 500 us each: the replies take 1.5 ms+
    goals = truth(bus)
    wire.record_trace = True
    wire.clear_trace()
    bus.ask_positions(list(IDS))
    bus.write_goals(goals)  # on the same bus, before the replies are in
    rx = [e for e in wire.trace if e.direction == "rx"]
    tx = [e for e in wire.trace if e.direction == "tx"]
    assert len(rx) == 3 and len(tx) == 2
    last_reply_ends = max(e.time for e in rx) + len(rx[-1].data) * wire.byte_time
    assert tx[1].time >= last_reply_ends  # the goals waited for the last reply
    assert bus.take_positions(list(IDS)) == truth(bus)  # dropped, so read afresh


@pytest.mark.parametrize("family,protocol,model", FAMILIES[:2], ids=[f[2] for f in FAMILIES[:2]])
def test_a_dropped_read_leaves_the_line_clean(
    family: str, protocol: float | None, model: str,
) -> None:
    bus, wire = realtime_bus(model, family, protocol)
    bus.ask_positions(list(IDS))
    bus.sync_read_drop()
    time.sleep(0.01)  # anything still on its way would have arrived by now
    assert wire.in_waiting == 0
    bus.sync_read_drop()  # nothing asked: nothing to do
    assert bus.read_positions(list(IDS)) == truth(bus)
