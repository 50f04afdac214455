"""Teleop on wires that take their time: armctl's loop (one thread, and a thread per bus) against a
plain raw-SDK loop, on emulated 1 Mbps STS3215 buses served in their own processes on real ttys.

``scripts/bench_teleop.py`` runs the emulated servos in the loop's own interpreter, answering at
once: every cycle there is CPU work, so it measures the software's cost but cannot show what a
thread per bus gains when the wires are the limit. Here each bus is a child process (a
``SimWire`` of 6 STS3215, ids 1-6, at 1 Mbps, served by ``armctl.bus.sim.pty.PtyServer`` in real
time): a request's bytes, each servo's return delay and each reply's bytes (10 bits a byte) take
their time before the reply is written to the tty, and the loops open those ttys as they would
open a USB adapter (the raw SDK's ``PortHandler``, armctl configs whose ``[bus] port`` is the
tty). The tty path itself adds what a pty costs (two context switches, 0.05-0.3 ms a reply on a
2-core machine), standing in for a USB adapter's own latency. The bus processes run at real-time
priority where allowed (``_servo_priority``): real servos do not wait for the host's CPU, and
the SDKs' replies are waited for by polling, which keeps a core busy.

The loops, side by side in one run, taking turns in blocks (the order rotating):

* raw: scservo_sdk ``GroupSyncRead`` of the leader's 6 present positions, ``GroupSyncWrite`` of
  those ticks as the follower's 6 goals (nothing checked, nothing mapped);
* armctl ``Teleop.cycle``, one thread (the default), on the same two buses as the raw loop;
* armctl ``Teleop(threaded=True)`` (CLI ``--threads``): the leader read on its own thread,
  pipelined with the follower's writes; on a second pair of buses (its reader thread holds the
  leader's port; between its blocks it is left idle, its reading in hand thrown away, so each
  block starts from a fresh read);
* with ``--compare-handover``, the same without the 0.1 ms hand-over pause that lets the leader's
  thread send its next request while the follower's computes (``Teleop.cycle``), on a third pair.

Rate is wall-clock cycles per second over each loop's own blocks (the wires' time is the point);
latency is wall time from the start of the leader read to the end of the follower write, in ms
and in cycles of the loop's own median period. armctl's periodic reads (the follower's read-back
at 30 Hz, the watch's torque and health reads) run on a clock that moves only while that loop has
its turn, so they come as often as running alone.

    python scripts/bench_teleop_wire.py [--cycles 1000] [--repeats 5] [--block 100]
                                        [--switch-interval S] [--compare-handover]
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import multiprocessing as mp
import os
import signal
import statistics
import sys
import time
from collections.abc import Callable
from importlib import resources
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
from bench_teleop import OwnTime  # the same clock as the in-process bench (scripts/ is on the path)

IDS = [1, 2, 3, 4, 5, 6]
BAUD = 1_000_000


# ---------------------------------------------------------------- the emulated buses (children)
def serve(role: str, conn: Connection) -> None:
    """A child process: one emulated bus on a new pty, until told to stop or the bench is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the bench's: it stops us
    from armctl.bus.sim import SimWire
    from armctl.bus.sim.pty import PtyServer

    wire = SimWire("feetech", None, dict.fromkeys(IDS, "sts3215"), baudrate=BAUD, realtime=True)
    wire.record_trace = False  # a long run must not grow a trace nobody reads
    if role.startswith("leader"):
        for servo in wire.servos.values():
            servo.set("torque_enable", 0)  # a person moves the leader
    policy = _servo_priority()
    server = PtyServer(wire, realtime=True)  # its thread inherits the policy
    conn.send((server.start(), policy))
    try:
        conn.recv()  # "stop", or EOF when the bench has died
    except (EOFError, OSError):
        pass
    finally:
        server.stop()


def _servo_priority() -> str:
    """Real servos answer on their own silicon whatever the host is doing; emulated ones share
    the host's CPUs with the loops under test (and a loop that polls for its replies keeps a
    core busy). So the bus processes ask for real-time priority (SCHED_FIFO, where allowed:
    root or CAP_SYS_NICE): a reply then leaves when it is due even on a busy machine. They
    sleep between replies, so they take little from anyone. Without it they run as usual, and
    the header says so."""
    with contextlib.suppress(AttributeError, OSError):
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        return "real-time priority (SCHED_FIFO)"
    return "normal priority (no permission for real time: a busy machine delays the replies)"


class Buses:
    """The emulated buses' processes, by role. ``close`` ends them all; it runs on every way out
    (a ``finally``, ``atexit``, SIGTERM and SIGHUP turned into an exit), and a child whose bench
    vanished without either (SIGKILL) sees its pipe close and ends itself."""

    def __init__(self, roles: list[str]) -> None:
        self.procs: list[tuple[Any, Connection]] = []
        self.path: dict[str, str] = {}
        self.priority = ""
        atexit.register(self.close)
        ctx = mp.get_context("spawn")  # a clean interpreter: nothing of the bench's state
        for role in roles:
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=serve, args=(role, child), name=f"bus-{role}", daemon=True)
            proc.start()
            child.close()
            self.procs.append((proc, parent))
        for role, (_proc, parent) in zip(roles, self.procs, strict=True):
            if not parent.poll(30):
                raise RuntimeError(f"the emulated {role} bus did not start")
            self.path[role], self.priority = parent.recv()

    def close(self) -> None:
        procs, self.procs = self.procs, []
        for _proc, conn in procs:
            with contextlib.suppress(OSError, ValueError):
                conn.send("stop")
        for proc, conn in procs:
            proc.join(2)
            if proc.is_alive():
                proc.terminate()
                proc.join(2)
            if proc.is_alive():
                proc.kill()
                proc.join(2)
            conn.close()


def _exit_on(signum: int, _frame: object) -> None:
    raise SystemExit(128 + signum)


# ---------------------------------------------------------------- the loops (the bench process)
class Loop:
    """One loop under test: ``block(n)`` runs n cycles; each run's cycles and wall time over its
    own blocks, and every cycle's latency (s)."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.lat: list[float] = []
        self.reads: list[float] = []  # each cycle's leader read, request to last reply (s)
        self.errors: list[str] = []  # cycles that failed (the raw loop's; armctl retries)
        self.rates: list[float] = []  # one per run: cycles / wall seconds of its blocks
        self.run_cycles = 0
        self.run_wall = 0.0
        self.cycles: Callable[[int], None] = lambda n: None
        self.around: Callable[[], contextlib.AbstractContextManager[None]] = contextlib.nullcontext
        self.before: Callable[[], None] = lambda: None
        self.after: Callable[[], None] = lambda: None

    def block(self, n: int) -> None:
        with self.around():
            self.before()  # untimed: the threaded loop's fresh start
            w0 = time.perf_counter()
            self.cycles(n)
            w1 = time.perf_counter()
            self.after()  # untimed: the threaded loop's reader left idle
        self.run_cycles += n
        self.run_wall += w1 - w0

    def end_run(self) -> None:
        self.rates.append(self.run_cycles / self.run_wall)
        self.run_cycles, self.run_wall = 0, 0.0

    def clear(self) -> None:
        self.lat.clear()
        self.reads.clear()
        self.rates.clear()
        self.run_cycles, self.run_wall = 0, 0.0


def arm_on(port: str, clock: Any) -> Any:
    """The calibrated demo SO-101 (armctl/data/demo-so101.toml) as a Feetech arm on ``port``."""
    from armctl.arm.core import Arm
    from armctl.config import loader as config

    text = resources.files("armctl").joinpath("data/demo-so101.toml").read_text(encoding="utf-8")
    old = 'backend = "sim"'
    assert old in text
    text = text.replace(old, f'backend = "feetech"\nport = "{port}"')
    return Arm.from_config(config.loads(text), clock=clock).open()


def raw_loop(leader_tty: str, follower_tty: str, loop: Loop) -> Callable[[], None]:
    """The raw SDK loop on the two ttys; returns what closes its ports."""
    import scservo_sdk as scs

    from armctl.bus.models import model_by_name

    sts = model_by_name("sts3215")
    present, goal = sts.register("present_position"), sts.register("goal_position")
    ports = []
    for path in (leader_tty, follower_tty):
        port = scs.PortHandler(path)
        port.baudrate = BAUD
        if not port.openPort():
            raise RuntimeError(f"raw SDK: cannot open {path}")
        ports.append(port)
    lp, fp = ports
    ph = scs.PacketHandler(0)  # STS: little-endian
    gsr = scs.GroupSyncRead(lp, ph, present.address, present.size)
    for i in IDS:
        gsr.addParam(i)
    gsw = scs.GroupSyncWrite(fp, ph, goal.address, goal.size)
    now = time.perf_counter
    lat, reads = loop.lat, loop.reads

    def cycles(n: int) -> None:
        done = 0
        while done < n:
            t0 = now()
            res = gsr.txRxPacket()
            reads.append(now() - t0)
            if res != scs.COMM_SUCCESS:
                # the SDK looks at its 34 ms timer after a read that found nothing, not before
                # another: a bench process scheduled out that long fails a sync read whose
                # replies are all there. Counted, the line cleared (the SDK would read those
                # replies as the next cycle's), and the cycle done again, as a loop would
                loop.errors.append(ph.getTxRxResult(res))
                lp.ser.reset_input_buffer()
                continue
            for i in IDS:
                if not gsr.isAvailable(i, present.address, present.size):
                    raise RuntimeError("raw sync read: data missing")
                v = gsr.getData(i, present.address, present.size)
                gsw.addParam(i, [scs.SCS_LOBYTE(v), scs.SCS_HIBYTE(v)])
            if gsw.txPacket() != scs.COMM_SUCCESS:
                raise RuntimeError("raw sync write failed")
            gsw.clearParam()
            lat.append(now() - t0)
            done += 1

    loop.cycles = cycles

    def close() -> None:
        for port in ports:
            port.closePort()

    return close


def armctl_loop(la: Any, fa: Any, threaded: bool, loop: Loop) -> Any:
    from armctl.teleop.loop import Teleop

    tele = Teleop(la, fa, threaded=threaded)
    tele.prepare()
    own: OwnTime = fa.clock
    loop.around = own.running

    r = tele.reader
    reads = loop.reads

    def cycles(n: int) -> None:
        cycle = tele.cycle
        tele.latencies.clear()
        done = 0
        while done < n:
            if cycle():
                done += 1
                reads.append(r.t_ok - r.t_read)  # the reading this cycle used (arm clock)
        loop.lat.extend(tele.latencies)

    loop.cycles = cycles
    if not threaded:
        # the default loop asks for its next leader reading as it takes one (pipelined): at the
        # end of its block that request's replies are dropped, so the next loop on these buses
        # starts on a clean line (scservo_sdk's clearPort does not clear input: the raw loop
        # would take them as its own answers, and stay one request behind from then on)
        loop.after = la.bus.sync_read_drop
    if threaded:
        tele.reader.start(0.0)

        def idle() -> None:
            """Wait until the reader's read in flight has landed: it then waits for the
            follower to take it, touching no bus while the other loops have their turn."""
            with r.cond:
                while r.seq == r.consumed and r.fatal is None:
                    r.cond.wait(0.01)

        def fresh() -> None:
            """Throw away the reading taken before this block (it is as old as the last turn)
            and let the reader start a new one: the block's first cycle waits for it."""
            idle()
            with r.cond:
                tele._used_seq = r.consumed = r.seq
                r.cond.notify_all()

        loop.before, loop.after = fresh, idle
    return tele


def wire_limits() -> tuple[int, int, float, float]:
    """From the packets armctl sends, counted on an in-process emulated pair (as
    ``scripts/bench_teleop.py``'s ``wire_limits``): (leader bytes, follower bytes, cycles/s with
    the two exchanges in turn, and overlapped), return delays in."""
    from armctl.arm.core import Arm
    from armctl.config import loader as config

    text = resources.files("armctl").joinpath("data/demo-so101.toml").read_text(encoding="utf-8")
    out = []
    for role in ("leader", "follower"):
        a = Arm.from_config(config.loads(text)).open()
        try:
            wire = a.bus.sim
            a.bus.set_torque(IDS, True)  # a Feetech goal with torque off is refused
            goals = a.bus.read_positions(IDS)
            wire.clear_trace()
            if role == "leader":
                a.bus.read_positions(IDS)
            else:
                a.bus.write_goals(goals)
            nbytes = sum(len(e.data) for e in wire.trace)
            replies = sum(1 for e in wire.trace if e.direction == "rx")
            delay = a.bus.read(1, "return_delay") * a.bus.register(1, "return_delay").scale
        finally:
            a.close()
        out.append((nbytes, nbytes * 10 / BAUD + replies * delay))
    (lb, lt), (fb, ft) = out
    return lb, fb, 1 / (lt + ft), 1 / max(lt, ft)


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--cycles", type=int, default=1000, help="cycles per loop per run")
    ap.add_argument("--repeats", type=int, default=5, help="runs")
    ap.add_argument("--block", type=int, default=100,
                    help="cycles a loop runs before the next takes its turn")
    ap.add_argument("--switch-interval", type=float, default=None,
                    help="sys.setswitchinterval(S) for the bench process: how long a thread "
                    "holds the interpreter before another waiting one gets it (default 5 ms)")
    ap.add_argument("--compare-handover", action="store_true",
                    help="also run --threads without its hand-over pause (Teleop.cycle), on a "
                    "third pair of buses")
    args = ap.parse_args()
    if args.switch_interval:
        sys.setswitchinterval(args.switch_interval)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _exit_on)

    buses = Buses(["leader", "follower", "leader-threaded", "follower-threaded"]
                  + (["leader-plain", "follower-plain"] if args.compare_handover else []))
    closers: list[Callable[[], None]] = []
    try:
        p = buses.path
        raw = Loop("raw SDK loop (sync read -> sync write)")
        seq = Loop("armctl teleop (default: one thread)")
        thr = Loop("armctl teleop, threaded (--threads)")
        closers.append(raw_loop(p["leader"], p["follower"], raw))
        clock_a, clock_b = OwnTime(), OwnTime()
        la, fa = arm_on(p["leader"], clock_a), arm_on(p["follower"], clock_a)
        closers += [la.close, fa.close]
        with clock_a.running():
            armctl_loop(la, fa, False, seq)
        lb_, fb_ = arm_on(p["leader-threaded"], clock_b), arm_on(p["follower-threaded"], clock_b)
        closers += [lb_.close, fb_.close]
        with clock_b.running():
            tele_t = armctl_loop(lb_, fb_, True, thr)
        closers.insert(0, tele_t.reader.close)
        loops: tuple[Loop, ...] = (raw, seq, thr)
        if args.compare_handover:
            plain = Loop("  the same without the hand-over pause")
            clock_c = OwnTime()
            lc, fc = arm_on(p["leader-plain"], clock_c), arm_on(p["follower-plain"], clock_c)
            closers += [lc.close, fc.close]
            with clock_c.running():
                tele_p = armctl_loop(lc, fc, True, plain)
            tele_p.reader.handover_s = 0.0
            closers.insert(0, tele_p.reader.close)
            loops = (raw, seq, thr, plain)
        load0 = os.getloadavg()[0]
        for lp in loops:
            lp.block(200)  # warm up (plan caches, SDK groups, the servers' first packets)
            lp.clear()
        blocks = max(1, args.cycles // args.block)
        for _ in range(args.repeats):
            for k in range(blocks):
                m = k % len(loops)
                for lp in loops[m:] + loops[:m]:  # each goes first, second, third in turn
                    lp.block(args.block)
            for lp in loops:
                lp.end_run()
        report(args, loops, raw, (load0, os.getloadavg()[0]), buses.priority)
    finally:
        for close in closers:
            with contextlib.suppress(Exception):
                close()
        buses.close()


def report(args: argparse.Namespace, loops: tuple[Loop, ...], raw: Loop,
           load: tuple[float, float], priority: str) -> None:
    base = statistics.median(raw.rates)
    print("teleop on wire-paced buses: leader + follower, 6 STS3215 each at 1 Mbps, each bus a "
          "SimWire in its own process on a pty (bytes and return delays take real time), "
          f"at {priority};")
    print(f"{args.repeats} runs x {args.cycles} cycles per loop, taking turns in blocks of "
          f"{args.block} (the order rotating); load average {load[0]:.2f} at the start, "
          f"{load[1]:.2f} at the end, {os.cpu_count()} CPUs; switch interval "
          f"{sys.getswitchinterval() * 1e3:g} ms")
    print("rate: median over the runs of wall-clock cycles per second (range in brackets); "
          "ratio: to the raw loop's median")
    print("latency: leader read start -> follower write end, wall, in ms and in cycles of the "
          "loop's median period")
    print("read: the leader's sync read alone (request to last reply), median, ms")
    print(f"{'loop':40} {'cycles/s':>18} {'ratio':>6} {'p50 ms':>7} {'p99 ms':>7} "
          f"{'p50 cyc':>7} {'p99 cyc':>7} {'read':>6}")
    for lp in loops:
        r = statistics.median(lp.rates)
        p50, p99 = (float(np.percentile(np.array(lp.lat), q)) for q in (50, 99))
        rates = f"{r:.0f} ({min(lp.rates):.0f}-{max(lp.rates):.0f})"
        print(f"{lp.label:40} {rates:>18} {r / base:6.3f} {p50 * 1e3:7.3f} {p99 * 1e3:7.3f} "
              f"{p50 * r:7.2f} {p99 * r:7.2f} {statistics.median(lp.reads) * 1e3:6.3f}")
    for lp in loops:
        if lp.errors:
            print(f"{lp.label}: {len(lp.errors)} failed cycles, done again "
                  f"({'; '.join(sorted(set(lp.errors)))})")
    for lp in loops[1:]:
        ratios = [a / b for a, b in zip(lp.rates, raw.rates, strict=True)]
        print(f"{lp.label} / raw, run by run: median {statistics.median(ratios):.3f}, "
              f"range {min(ratios):.3f}..{max(ratios):.3f}")
    lb, fb, in_turn, overlapped = wire_limits()
    print(f"wire limit at 1 Mbps: leader read {lb} B, follower write {fb} B per cycle: "
          f"{in_turn:.0f}/s in turn, {overlapped:.0f}/s with the buses overlapped "
          f"(the follower's sync write has no reply: its bytes can cross its wire while the "
          f"next leader read crosses the other, even from one thread)")
    sys.stdout.flush()


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:  # the buses' processes are already ended (main's finally)
        print("bench_teleop_wire: interrupted", file=sys.stderr)
        sys.exit(130)
