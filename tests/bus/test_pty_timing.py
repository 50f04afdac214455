"""Replies on the pty leave when the wire would deliver them: never before their bytes and return
delays have had their time, and not a poll period after (at 1 Mbps a whole reply of 8 bytes
takes 80 us, less than the 0.5 ms the server used to poll at).

Arrival is measured where a program sees it: from just before the request is written to the tty
until the reply's last byte has been read from it. What the pty path itself costs (two context
switches, the kernel's tty buffers: 0.05-0.3 ms on this machine) is measured alongside, on a
second server whose wire does not wait (``realtime=False``), pinged right after the first so
that a loaded machine slows both alike; the bound is on the median over 50 such pairs of how
much later the paced reply came than its wire time plus the pair's pty cost, not on single
samples. No reply may ever come before its wire time."""

from __future__ import annotations

import statistics
import sys
import time

import pytest

from armctl.bus.protocol import instructions as inst
from armctl.bus.sim import SimWire

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="no ptys on Windows")

BAUD = 1_000_000
IDS = [1, 2, 3, 4, 5, 6]
SAMPLES = 50
#: a burst of load from other programs can slow a whole round of exchanges; the old poll's
#: lateness is in every round, so the best of a few rounds still tells them apart
ROUNDS = 5
#: what a reply may be later than its wire time, beyond the pty path's own cost (median). The
#: old fixed 0.5 ms poll made a ping's reply 0.45-0.55 ms late by this measure in every round
#: (both ping cases fail with it; a sync read's six replies fall on its polls more kindly)
BOUND_S = 0.2e-3


def _wire(return_delay: int) -> SimWire:
    wire = SimWire("feetech", None, dict.fromkeys(IDS, "sts3215"), baudrate=BAUD)
    for servo in wire.servos.values():
        servo.set("return_delay", return_delay)  # x 2 us
    wire.record_trace = False
    return wire


def _exchange(port: object, request: bytes, reply_len: int) -> float:
    """Seconds from just before writing ``request`` to having read ``reply_len`` bytes."""
    t0 = time.monotonic()
    port.write(request)  # type: ignore[attr-defined]
    got = port.read(reply_len)  # type: ignore[attr-defined]
    t1 = time.monotonic()
    assert len(got) == reply_len, f"{len(got)} of {reply_len} bytes before the timeout"
    return t1 - t0


@pytest.mark.parametrize(
    ("what", "return_delay"),
    [("ping", 0), ("ping", 25), ("sync_read", 0), ("sync_read", 10)],
)
def test_reply_arrives_at_its_wire_time(what: str, return_delay: int) -> None:
    import serial

    from armctl.bus.sim.pty import PtyServer

    if what == "ping":
        request, replies, reply_len = inst.ping("feetech", 1), 1, 6
    else:
        request = inst.sync_read("feetech", 56, 2, IDS)  # present_position of the six
        replies, reply_len = len(IDS), 8 * len(IDS)
    wire_time = (len(request) + reply_len) * 10 / BAUD + replies * return_delay * 2e-6

    paced, instant = _wire(return_delay), _wire(return_delay)
    rounds: list[float] = []
    with (PtyServer(paced) as ps, PtyServer(instant, realtime=False) as qs,
          serial.Serial(ps.path, BAUD, timeout=2) as p,
          serial.Serial(qs.path, BAUD, timeout=2) as q):
        for port in (p, q):  # warm up: each server's first packet
            _exchange(port, request, reply_len)
        for _ in range(ROUNDS):
            arrival, beyond = [], []
            for _ in range(SAMPLES):
                a = _exchange(p, request, reply_len)
                arrival.append(a)
                beyond.append(a - wire_time - _exchange(q, request, reply_len))
                time.sleep(0.0005)  # a gap, as between a program's exchanges
            early = [a for a in arrival if a < wire_time]
            assert not early, (f"{len(early)} replies came before their wire time "
                               f"{wire_time * 1e6:.0f} us: {[round(a * 1e6) for a in early]} us")
            rounds.append(statistics.median(beyond))
            if rounds[-1] <= BOUND_S:
                break
    assert min(rounds) <= BOUND_S, (
        f"median reply later than its wire time ({wire_time * 1e6:.0f} us) by "
        f"{', '.join(f'{r * 1e6:.0f}' for r in rounds)} us in {len(rounds)} rounds, beyond the "
        "pty path's own cost")


def test_next_reply_in_counts_down_to_the_wire_time() -> None:
    """What the server sleeps by: the time until the next reply's last byte is on the wire (on a
    virtual clock, so exactly), 0 once it is readable, None when nothing is on its way."""
    from armctl.clock import VirtualClock

    clock = VirtualClock()
    wire = SimWire("feetech", None, {1: "sts3215"}, clock=clock, baudrate=BAUD, realtime=True)
    wire.servos[1].set("return_delay", 25)  # 50 us
    assert wire.next_reply_in() is None
    request = inst.ping("feetech", 1)
    wire.write(request)
    due = (len(request) + 6) * 10 / BAUD + 50e-6
    assert wire.next_reply_in() == pytest.approx(due)
    assert wire.read(6) == b""  # not yet on the wire
    clock.advance(due / 2)
    assert wire.next_reply_in() == pytest.approx(due / 2)
    clock.advance(due / 2)
    assert wire.next_reply_in() == 0.0
    assert len(wire.read(6)) == 6
    assert wire.next_reply_in() is None
