"""What a dry run's read-only look at the real arm costs, and what a move's progress bar costs
the control loop.

1. ``read_start`` (ping + model check per joint, one sync read of the positions, one homing
   offset read per joint, all through ``ReadOnlyBus`` and its wire guard) on an emulated arm, in
   wall time, next to the same reads on the plain bus: the guard's share. Also the packets and
   bytes on the wire both ways, and their time on a real 1 Mbps bus (10 bits a byte plus each
   reply's return delay), what it costs on hardware before the adapter's latency timer (a USB
   round trip per transaction: 1 ms each at a 1 ms timer).
2. The cost per control step of ``MoveProgress``'s ``on_step`` (one store; drawing is another
   thread's), against the 20 ms period of a 50 Hz loop.

    python scripts/bench_dryrun.py [--repeats 200]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from armctl.arm.connect import make_bus, read_start
from armctl.config import loader as config

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ["planar-2link.toml", "so101.toml", "koch.toml"]


def plain_reads(cfg: config.ArmConfig) -> None:
    bus = make_bus(cfg, simulate=True)
    with bus:
        for j in cfg.joints:
            bus.ping(j.servo_id)
        bus.read_positions([j.servo_id for j in cfg.joints])
        for j in cfg.joints:
            if "homing_offset" in bus.model_of(j.servo_id).registers:
                bus.read(j.servo_id, "homing_offset")


def best(fn: object, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    print(f"{'config':<14} {'read_start':>11} {'plain reads':>12} {'packets':>8} {'bytes':>6} "
          f"{'on 1 Mbps':>10}")
    for name in CONFIGS:
        cfg = config.load(ROOT / "config" / name)
        t_ro = best(lambda cfg=cfg: read_start(cfg, bus=make_bus(cfg, simulate=True)),
                    args.repeats)
        t_plain = best(lambda cfg=cfg: plain_reads(cfg), args.repeats)
        bus = make_bus(cfg, simulate=True)
        read_start(cfg, bus=bus)
        wire = bus.sim
        tx = [e for e in wire.trace if e.direction == "tx"]
        nbytes = sum(len(e.data) for e in wire.trace)
        delays = sum(wire.servos[sid].get("return_delay") * 2e-6 for sid, _ in wire.reply_times)
        on_wire = nbytes * 10 / wire.baudrate + delays
        print(f"{name:<14} {t_ro * 1e3:9.2f}ms {t_plain * 1e3:10.2f}ms {len(tx):8d} {nbytes:6d} "
              f"{on_wire * 1e3:8.2f}ms")
    # on_step: the control loop's side of the progress bar
    from armctl.arm.core import Arm
    from armctl.cli.common import MoveProgress

    cfg = config.load(ROOT / "config" / "so101.toml")
    with Arm.from_config(cfg, dry_run=True) as arm:
        plan = arm.plan_move_to([0.2, 0.05, 0.1])
    progress = MoveProgress(arm, plan)
    n = 100_000
    t0 = time.perf_counter()
    for k in range(n):
        progress._step(k, None)
    per = (time.perf_counter() - t0) / n
    print(f"MoveProgress.on_step: {per * 1e9:.0f} ns per control step "
          f"({per / 0.02 * 100:.5f} % of a 50 Hz period)")


if __name__ == "__main__":
    main()
