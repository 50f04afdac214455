"""Control-loop cycles per second: armctl's bus against the raw vendor SDK, on the same wire.

One cycle = a sync write of 6 goal positions + a sync read of 6 present positions (on protocols
without sync read, the backend's fallback: bulk read on MX, one read per servo on AX/SCS). The raw
cycle is the SDK's own idiom (GroupSyncWrite addParam/txPacket/clearParam, GroupSyncRead
txRxPacket/getData) on the very same ``SimWire``; the ratio is armctl / raw (target >= 0.90).

Next to it, the physical limit of the same cycle on a real 1 Mbps bus, from the packets' byte
counts as they crossed the simulated wire (10 bits a byte) plus each servo's return delay. A USB
adapter's latency timer (16 ms default on FTDI) comes on top of that on real hardware.

    python scripts/bench_bus.py [--cycles 2000] [--repeats 5] [--all]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

from armctl.bus.base import Bus
from armctl.bus.simbus import create_sim_bus
from armctl.clock import VirtualClock

IDS = [1, 2, 3, 4, 5, 6]
BAUD = 1_000_000


def make_bus(family: str, protocol: float | None, model: str, fallback: str | None) -> Bus:
    bus = create_sim_bus(family, protocol=protocol, servos={i: model for i in IDS},
                         clock=VirtualClock(), baudrate=BAUD)
    if fallback is not None:
        bus.read_fallback = fallback  # type: ignore[attr-defined]  (DynamixelBus option)
    bus.open()
    bus.set_torque(IDS, True)
    bus.sim.record_trace = False
    return bus


def _home(bus: Bus) -> int:
    return bus.register(1, "present_position").default


def armctl_cycle(bus: Bus) -> Callable[[int], None]:
    home = _home(bus)
    goals_a = {i: home - 50 + i for i in IDS}
    goals_b = {i: home + 50 + i for i in IDS}

    def run(n: int) -> None:
        write, read = bus.write_goals, bus.read_positions
        for k in range(n):
            write(goals_a if k & 1 else goals_b)
            read(IDS)

    return run


def raw_dynamixel_cycle(bus: Bus, protocol: float) -> Callable[[int], None]:
    import dynamixel_sdk as dxl

    port = dxl.PortHandler("sim")
    port.ser = bus.sim
    port.is_open = True
    port.baudrate = BAUD
    port.tx_time_per_byte = 10000.0 / BAUD
    ph = dxl.PacketHandler(protocol)
    goal = bus.register(1, "goal_position")
    present = bus.register(1, "present_position")
    gsw = dxl.GroupSyncWrite(port, ph, goal.address, goal.size)
    home = _home(bus)
    if protocol == 2.0:
        gsr = dxl.GroupSyncRead(port, ph, present.address, present.size)
        for i in IDS:
            gsr.addParam(i)

    def run(n: int) -> None:
        for k in range(n):
            base = home - 50 if k & 1 else home + 50
            for i in IDS:
                v = base + i
                lo, hi = dxl.DXL_LOWORD(v), dxl.DXL_HIWORD(v)
                data = [dxl.DXL_LOBYTE(lo), dxl.DXL_HIBYTE(lo), dxl.DXL_LOBYTE(hi),
                        dxl.DXL_HIBYTE(hi)]
                gsw.addParam(i, data[: goal.size])
            if gsw.txPacket() != dxl.COMM_SUCCESS:
                raise RuntimeError("raw sync write failed")
            gsw.clearParam()
            if protocol == 2.0:
                if gsr.txRxPacket() != dxl.COMM_SUCCESS:
                    raise RuntimeError("raw sync read failed")
                for i in IDS:
                    if not gsr.isAvailable(i, present.address, present.size):
                        raise RuntimeError("raw sync read: data missing")
                    gsr.getData(i, present.address, present.size)
            else:  # protocol 1.0 has no sync read: the SDK user reads servo by servo
                for i in IDS:
                    _, res, _ = ph.read2ByteTxRx(port, i, present.address)
                    if res != dxl.COMM_SUCCESS:
                        raise RuntimeError("raw read failed")

    return run


def raw_feetech_cycle(bus: Bus) -> Callable[[int], None]:
    import scservo_sdk as scs

    port = scs.PortHandler("sim")
    port.ser = bus.sim
    port.is_open = True
    port.baudrate = BAUD
    port.tx_time_per_byte = 10000.0 / BAUD
    big = bus.model_of(1).big_endian
    # STS: 0 = little-endian, SCS: 1 = big-endian (sets the SDK's global, as its users do)
    ph = scs.PacketHandler(1 if big else 0)
    goal = bus.register(1, "goal_position")
    present = bus.register(1, "present_position")
    gsw = scs.GroupSyncWrite(port, ph, goal.address, goal.size)
    home = _home(bus)
    gsr = scs.GroupSyncRead(port, ph, present.address, present.size)
    for i in IDS:
        gsr.addParam(i)

    def run(n: int) -> None:
        for k in range(n):
            base = home - 50 if k & 1 else home + 50
            for i in IDS:
                v = base + i
                gsw.addParam(i, [scs.SCS_LOBYTE(v), scs.SCS_HIBYTE(v)])
            if gsw.txPacket() != scs.COMM_SUCCESS:
                raise RuntimeError("raw sync write failed")
            gsw.clearParam()
            if big:  # SCS has no sync read
                for i in IDS:
                    _, res, _ = ph.read2ByteTxRx(port, i, present.address)
                    if res != scs.COMM_SUCCESS:
                        raise RuntimeError("raw read failed")
                continue
            if gsr.txRxPacket() != scs.COMM_SUCCESS:
                raise RuntimeError("raw sync read failed")
            for i in IDS:
                if not gsr.isAvailable(i, present.address, present.size):
                    raise RuntimeError("raw sync read: data missing")
                gsr.getData(i, present.address, present.size)

    return run


def rate(run: Callable[[int], None], cycles: int) -> float:
    """Cycles per second of this process's CPU time: the wire answers synchronously and nothing
    sleeps, so CPU time is the cycle's cost, and other programs on the machine do not count."""
    t0 = time.process_time()
    run(cycles)
    return cycles / (time.process_time() - t0)


def wire_limit(bus: Bus) -> tuple[int, int, float, float]:
    """(tx bytes, rx bytes, cycles/s without return delay, with the servos' return delay)."""
    wire: Any = bus.sim
    wire.record_trace = True
    wire.clear_trace()
    armctl_cycle(bus)(1)
    tx = sum(len(e.data) for e in wire.trace if e.direction == "tx")
    rx = sum(len(e.data) for e in wire.trace if e.direction == "rx")
    replies = sum(1 for e in wire.trace if e.direction == "rx")
    wire.record_trace = False
    delay = sum(bus.read(i, "return_delay") for i in IDS) / len(IDS)
    delay_s = delay * bus.register(1, "return_delay").scale
    wire_s = (tx + rx) * 10 / BAUD
    return tx, rx, 1 / wire_s, 1 / (wire_s + replies * delay_s)


Case = tuple[str, str, float | None, str, str | None]
CASES: list[Case] = [
    ("Dynamixel 2.0 (XL430-W250)", "dynamixel", 2.0, "xl430-w250", None),
    ("Feetech STS (STS3215)", "feetech", None, "sts3215", None),
]
# Protocol 1.0 has no sync read; the raw column reads servo by servo (the SDK's 1.0
# GroupBulkRead raises TypeError), armctl uses its fallback: bulk read on MX, reads on AX.
EXTRA: list[Case] = [
    ("Dynamixel 1.0 (MX-28, bulk read)", "dynamixel", 1.0, "mx-28", None),
    ("Dynamixel 1.0 (MX-28, 6 reads)", "dynamixel", 1.0, "mx-28", "sequential"),
    ("Dynamixel 1.0 (AX-12A, 6 reads)", "dynamixel", 1.0, "ax-12a", None),
    ("Feetech SCS (SCS0009, 6 reads)", "feetech", None, "scs0009", None),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--all", action="store_true", help="also protocol 1.0 (MX-28, AX-12A)")
    args = ap.parse_args()

    print(f"{args.repeats} x {args.cycles} cycles of sync write 6 goals + sync read 6 positions,"
          " on SimWire")
    print(f"{'bus':34} {'armctl/s':>9} {'raw SDK/s':>9} {'ratio':>6}   wire limit @1 Mbps")
    for label, family, protocol, model, fallback in CASES + (EXTRA if args.all else []):
        bus = make_bus(family, protocol, model, fallback)
        ours = armctl_cycle(bus)
        raw = (raw_feetech_cycle(bus) if family == "feetech"
               else raw_dynamixel_cycle(bus, protocol or 2.0))
        ours(50)
        raw(50)  # warm up (plan caches, SDK groups)
        a_rates, r_rates = [], []
        for _ in range(args.repeats):  # interleave so drift hits both alike
            a_rates.append(rate(ours, args.cycles))
            r_rates.append(rate(raw, args.cycles))
        # best of N (as timeit does): other processes on the machine only ever slow a run down
        a, r = max(a_rates), max(r_rates)
        tx, rx, lim0, lim_delay = wire_limit(bus)
        delay_us = bus.read(1, "return_delay") * bus.register(1, "return_delay").scale * 1e6
        print(f"{label:34} {a:9.0f} {r:9.0f} {a / r:6.3f}   {tx + rx} B/cycle ({tx} tx, {rx} rx):"
              f" {lim0:.0f}/s, {lim_delay:.0f}/s with {delay_us:.0f} us return delay")
        bus.close()


if __name__ == "__main__":
    main()
