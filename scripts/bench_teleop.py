"""Teleop cycles per second: armctl's teleop loop against a plain loop on the raw vendor SDK, on the
same two emulated 1 Mbps STS3215 buses of 6 servos (a leader and a follower), side by side.

One raw cycle is what a hand-written teleop does with scservo_sdk: GroupSyncRead the leader's 6
present positions, GroupSyncWrite them as the follower's 6 goals. One armctl cycle
(``Teleop.cycle``) does that plus what makes it safe: calibrated angles, the joint-name mapping,
the speed/acceleration/step-capped ramp, saturation, the range check of every goal, and a
read-back of the follower at its control rate to catch a follower fault.

Rates are cycles per second of this process's CPU time (the simulated wires answer at once and
nothing sleeps, so CPU time is the cycle's cost and other programs on the machine do not count);
best of N interleaved runs. Latency is wall time from the start of the leader read to the end of
the follower write, over all cycles of all runs (p50 / p99); on a shared machine it includes being
scheduled out, so p99 is noisy. "threaded" reads the leader on its own thread, pipelined with the
follower's writes.

Beside it, what the wires themselves allow at 1 Mbps, from the packets' byte counts (10 bits a
byte) and the servos' return delay: the two buses in turn, and overlapped (a thread per bus).

    python scripts/bench_teleop.py [--cycles 500] [--repeats 9] [--workspace] [--moving]

``--workspace`` gives both arms the real SO-101's ``[workspace]`` (``config/so101.toml``: the
floor and the base column), so every goal of the stream is checked against it, as on a real
arm; ``--moving`` moves the leader every cycle (the dry run's scripted hand), so the follower's
target and its ramped goal change every cycle and each is checked anew (a still leader costs
the check only while the follower still moves). The hand's own cost is in the armctl loops'
figures (the raw loop reads the same wire but does not run it).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import statistics
import time
from collections.abc import Callable, Iterator
from importlib import resources
from typing import Any

import numpy as np

from armctl.arm.core import Arm
from armctl.clock import RealClock
from armctl.config import loader as config
from armctl.teleop.loop import Teleop

IDS = [1, 2, 3, 4, 5, 6]
BAUD = 1_000_000


WORKSPACE = False  # --workspace
MOVING = False  # --moving


def so101_workspace() -> str:
    """The ``[workspace]`` tables of ``config/so101.toml`` (the real arm's), as TOML text."""
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "config" / "so101.toml").read_text(
        encoding="utf-8")
    start = text.index("[workspace]")
    end = text.index("\n[motion]", start)
    return text[start:end]


def demo_cfg() -> Any:
    text = resources.files("armctl").joinpath("data/demo-so101.toml").read_text(encoding="utf-8")
    if WORKSPACE:
        text += "\n" + so101_workspace() + "\n"
    return config.loads(text)


class OwnTime:
    """Wall time that runs only while its loop has the turn (``running``), so that a loop's
    periodic reads (read-back, torque check, health), scheduled on its arm's clock, come at the
    rate they would with the loop running alone: with three loops taking turns, shared wall time
    would run three times as fast as each loop's own and charge it three times the reads."""

    def __init__(self) -> None:
        self._base = 0.0
        self._since: float | None = None

    def now(self) -> float:
        if self._since is None:
            return self._base
        return self._base + time.perf_counter() - self._since

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)

    @contextlib.contextmanager
    def running(self) -> Iterator[None]:
        self._since = time.perf_counter()
        try:
            yield
        finally:
            self._base = self.now()
            self._since = None


def make_pair(clock: Any = None) -> tuple[Arm, Arm]:
    clock = clock or RealClock()
    la = Arm.from_config(demo_cfg(), clock=clock).open()
    fa = Arm.from_config(demo_cfg(), clock=clock).open()
    for a in (la, fa):
        a.bus.sim.record_trace = False
    return la, fa


class Loop:
    """One loop under test: ``run(n)`` does n cycles, recording each cycle's latency (wall, leader
    read start -> follower write end) and its CPU time (this thread's: scheduling does not
    count), and each run's rates."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.lat: list[float] = []  # s, wall
        self.cost: list[float] = []  # s, CPU of each whole cycle (periodic reads included)
        self.cpu_rates: list[float] = []
        self.wall_rates: list[float] = []
        self.run: Callable[[int], None] = lambda n: None
        self._first = 0

    def measure(self, cycles: int) -> None:
        """A block of cycles; its rate from the process's CPU time (both threads, if two)."""
        w0, c0 = time.perf_counter(), time.process_time()
        self.run(cycles)
        w1, c1 = time.perf_counter(), time.process_time()
        self.cpu_rates.append(cycles / (c1 - c0))
        self.wall_rates.append(cycles / (w1 - w0))

    def mark(self) -> None:
        self._first = len(self.cost)

    def close_run(self, cycles: int) -> None:
        """After alternating cycles: this run's rate from the CPU time of its own cycles."""
        self.cpu_rates.append(cycles / sum(self.cost[self._first:]))

    def clear(self) -> None:
        self.lat.clear()
        self.cost.clear()
        self.cpu_rates.clear()
        self.wall_rates.clear()


def armctl_loop(la: Arm, fa: Arm, threaded: bool, loop: Loop) -> Teleop:
    hook = None
    if MOVING:
        from armctl.teleop.hand import ScriptedHand

        hand = ScriptedHand(la, amplitude=0.2)
        hook = hand
    tele = Teleop(la, fa, threaded=threaded, leader_hook=hook)
    tele.prepare()
    if threaded:
        tele.reader.start(0.0)
    cpu = time.thread_time
    own = fa.clock if isinstance(fa.clock, OwnTime) else None

    def run(n: int) -> None:
        if own is None:
            cycles(n)
            return
        with own.running():
            cycles(n)

    def cycles(n: int) -> None:
        cycle = tele.cycle
        tele.latencies.clear()
        cost = loop.cost
        done = 0
        while done < n:
            c0 = cpu()
            if cycle():
                done += 1
                cost.append(cpu() - c0)
        loop.lat.extend(tele.latencies)

    loop.run = run
    return tele


def raw_loop(la: Arm, fa: Arm, loop: Loop) -> None:
    import scservo_sdk as scs

    def port(wire: Any) -> Any:
        p = scs.PortHandler("sim")
        p.ser = wire
        p.is_open = True
        p.baudrate = BAUD
        p.tx_time_per_byte = 10000.0 / BAUD
        return p

    lp, fp = port(la.bus.sim), port(fa.bus.sim)
    ph = scs.PacketHandler(0)  # STS: little-endian
    present = la.bus.register(1, "present_position")
    goal = fa.bus.register(1, "goal_position")
    gsr = scs.GroupSyncRead(lp, ph, present.address, present.size)
    for i in IDS:
        gsr.addParam(i)
    gsw = scs.GroupSyncWrite(fp, ph, goal.address, goal.size)
    now = time.perf_counter
    cpu = time.thread_time
    lat, cost = loop.lat, loop.cost

    def run(n: int) -> None:
        for _ in range(n):
            c0 = cpu()
            t0 = now()
            res = gsr.txRxPacket()
            if res != scs.COMM_SUCCESS:
                raise RuntimeError(f"raw sync read failed: {ph.getTxRxResult(res)}")
            for i in IDS:
                if not gsr.isAvailable(i, present.address, present.size):
                    raise RuntimeError("raw sync read: data missing")
                v = gsr.getData(i, present.address, present.size)
                gsw.addParam(i, [scs.SCS_LOBYTE(v), scs.SCS_HIBYTE(v)])
            if gsw.txPacket() != scs.COMM_SUCCESS:
                raise RuntimeError("raw sync write failed")
            gsw.clearParam()
            lat.append(now() - t0)
            cost.append(cpu() - c0)

    loop.run = run


def wire_limits(la: Arm, fa: Arm) -> tuple[int, int, float, float]:
    """(leader bytes, follower bytes, cycles/s in turn, cycles/s overlapped), with return delay."""
    counts = []
    for a, fn in ((la, lambda: la.bus.read_positions(IDS)),
                  (fa, lambda: fa.bus.write_goals(fa.bus.read_positions(IDS)))):
        wire = a.bus.sim
        if a is fa:
            fa.bus.sim.record_trace = False
            goals = fa.bus.read_positions(IDS)
            wire.record_trace = True
            wire.clear_trace()
            fa.bus.write_goals(goals)
        else:
            wire.record_trace = True
            wire.clear_trace()
            fn()
        nbytes = sum(len(e.data) for e in wire.trace)
        replies = sum(1 for e in wire.trace if e.direction == "rx")
        wire.record_trace = False
        delay = a.bus.read(1, "return_delay") * a.bus.register(1, "return_delay").scale
        counts.append((nbytes, nbytes * 10 / BAUD + replies * delay))
    (lb, lt), (fb, ft) = counts
    return lb, fb, 1 / (lt + ft), 1 / max(lt, ft)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--block", type=int, default=100,
                    help="cycles a loop runs before the next takes its turn")
    ap.add_argument("--workspace", action="store_true",
                    help="both arms get the real SO-101's [workspace] (floor, base column)")
    ap.add_argument("--moving", action="store_true",
                    help="the leader moves every cycle (the dry run's scripted hand)")
    args = ap.parse_args()
    global WORKSPACE, MOVING
    WORKSPACE, MOVING = args.workspace, args.moving

    la, fa = make_pair(OwnTime())
    raw = Loop("raw SDK loop (sync read -> sync write)")
    seq = Loop("armctl teleop (default: one thread)")
    thr = Loop("armctl teleop, threaded (a thread per bus)")
    bare = Loop("  the same, no periodic reads (for the cost)")
    raw_loop(la, fa, raw)  # the same two wires as the default loop
    tele_s = armctl_loop(la, fa, False, seq)
    la2, fa2 = make_pair()  # the threaded loop's reader runs on: its own pair of wires
    tele_t = armctl_loop(la2, fa2, True, thr)
    la3, fa3 = make_pair(OwnTime())
    quiet = armctl_loop(la3, fa3, False, bare)
    # no read-back, watch or torque check: what the periodic reads cost, not a mode to run in
    quiet.readback_period = math.inf
    fa3.watch.enabled = False
    fa3.watch.torque_period = math.inf
    loops = (raw, seq, bare, thr)
    for lp in loops:
        lp.run(200)  # warm up (plan caches, SDK groups)
        lp.clear()
    for _ in range(args.repeats):
        # the raw loop and the default loop take turns in short blocks (tens of ms), on the same
        # two wires, so whatever else the machine does hits them alike; a block keeps each
        # loop's code warm in the caches as it is when running alone (cycle by cycle, the loop
        # that runs after the other pays for its cold caches); each cycle's CPU time is its
        # own thread's (being scheduled out does not count)
        la.bus.sim.reset_input_buffer()  # the SDK's clearPort() does not (armctl/bus/feetech.py)
        turns = (raw, seq, bare)
        for lp in turns:
            lp.mark()
        blocks = max(1, args.cycles // args.block)
        for k in range(blocks):
            for lp in turns[k % 3:] + turns[:k % 3]:  # each goes first, second, third in turn
                lp.run(args.block)
        for lp in turns:
            lp.close_run(blocks * args.block)
        thr.measure(args.cycles)  # its reader thread runs on: a block of its own
    tele_t.reader.close()
    base = statistics.median(raw.cpu_rates)
    print(f"{args.repeats} runs x {args.cycles} cycles per loop, taking turns in blocks of "
          f"{args.block} (the order rotating); leader + follower: 2 x 6 STS3215 on SimWire at "
          "1 Mbps")
    print("rate: median over the runs of cycles per CPU second (best in brackets); ratio: to "
          "the raw loop's median")
    print("latency: leader read start -> follower write end, wall, in ms and in cycles of the "
          "loop's own median CPU period;")
    print("cost p99: the 99th-percentile CPU time of one whole cycle (periodic reads "
          "included), in cycles")
    print(f"{'loop':44} {'cycles/s':>14} {'ratio':>6} {'p50 ms':>7} {'p99 ms':>7} "
          f"{'p50 cyc':>7} {'p99 cyc':>7} {'cost p99':>8}")
    for lp in loops:
        r = statistics.median(lp.cpu_rates)
        period = 1.0 / r
        p50, p99 = (float(np.percentile(np.array(lp.lat), q)) for q in (50, 99))
        c99 = float(np.percentile(np.array(lp.cost), 99))
        rates = f"{r:.0f} ({max(lp.cpu_rates):.0f})"
        print(f"{lp.label:44} {rates:>14} {r / base:6.3f} {p50 * 1e3:7.3f} {p99 * 1e3:7.3f} "
              f"{p50 / period:7.2f} {p99 / period:7.2f} {c99 / period:8.2f}")
    ratios = [s / r for s, r in zip(seq.cpu_rates, raw.cpu_rates, strict=True)]
    print(f"default loop / raw loop, run by run: median {statistics.median(ratios):.3f}, "
          f"range {min(ratios):.3f}..{max(ratios):.3f}")
    lb, fb, in_turn, overlapped = wire_limits(la, fa)
    print(f"wire limit at 1 Mbps: leader read {lb} B, follower write {fb} B per cycle: "
          f"{in_turn:.0f}/s in turn, {overlapped:.0f}/s with the buses overlapped")
    if WORKSPACE or MOVING:
        held = tele_s.summary().saturated
        print(f"default loop: {tele_s.cycles} cycles, held at an edge (cycles): {held or 'never'}")
    for a in (la, fa, la2, fa2, la3, fa3):
        a.close()


if __name__ == "__main__":
    main()
