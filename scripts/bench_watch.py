"""What watching the servos costs the control loop (armctl.arm.watch).

The same long joint move of the SO-101 (six STS3215, 1 Mbps, 50 Hz control) on the simulated
bus, with the watch on (the default: one servo's load/voltage/temperature read per due cycle, at
``[watch] rate_hz``) and off. Reported per control cycle: the host's time (CPU, SDK, emulator:
how fast the loop could run), and the bytes on the wire with the time they take on a real 1 Mbps
bus (10 bits a byte, plus each reply's return delay). A real USB adapter's latency timer comes on
top of both; a health read is one more request/reply, so on an adapter at 16 ms latency it costs
one more latency wait in the cycles it happens in.

    python scripts/bench_watch.py [--seconds 20] [--rate 5] [--repeats 3] [--physics]

Host times are the best of ``--repeats`` runs (the machine may be shared).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def run(watch_on: bool, seconds: float, rate: float, physics: bool) -> dict[str, float]:
    from armctl.arm.core import Arm
    from armctl.config.loader import load
    from armctl.config.physics import WatchSettings

    cfg = load(ROOT / "config" / "so101.toml")
    cfg = dataclasses.replace(cfg, watch=WatchSettings(rate_hz=rate))
    arm = Arm.from_config(cfg, dry_run=True)
    if physics:
        from armctl.physics.world import attach

        arm.physics = attach(cfg, arm.bus)
    arm.watch.enabled = watch_on
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.move_joints({"shoulder_pan": math.radians(-90)})
        plan = arm.plan_move_joints({"shoulder_pan": math.radians(90)}, duration=seconds)
        wire: Any = arm.bus.sim
        wire.clear_trace()
        t0 = time.perf_counter()
        arm.execute(plan, wait=False)
        wall = time.perf_counter() - t0
        cycles = plan.path.steps - 1
        nbytes = sum(len(e.data) for e in wire.trace)
        delays = sum(wire.servo(sid).get("return_delay") * 2e-6 for sid, _ in wire.reply_times)
        return {
            "cycles": cycles,
            "host_us": 1e6 * wall / cycles,
            "bytes": nbytes / cycles,
            "wire_us": 1e6 * (nbytes * 10 / 1_000_000 + delays) / cycles,
            "health_reads": arm.watch.health_reads,
        }


def read_cost(reads: int = 300) -> tuple[float, float]:
    """(us per health read, us per cycle's sync write + sync read), measured back to back on
    the same simulated bus: the deterministic part of the watch's cost."""
    from armctl.arm.core import Arm
    from armctl.arm.watch import read_health
    from armctl.config.loader import load

    arm = Arm.from_config(load(ROOT / "config" / "so101.toml"), dry_run=True)
    with arm:
        ids = list(arm.joints.ids)
        hold = arm.joints.hold_ticks(arm.read_vector())
        arm.bus.engage(hold)
        t0 = time.perf_counter()
        for k in range(reads):
            read_health(arm.bus, ids[k % len(ids)])
        health = 1e6 * (time.perf_counter() - t0) / reads
        t0 = time.perf_counter()
        for _ in range(reads):
            arm.bus.write_goals(hold)
            arm.bus.read_positions(ids)
        cycle = 1e6 * (time.perf_counter() - t0) / reads
    return health, cycle


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=5.0, help="[watch] rate_hz")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--physics", action="store_true", help="on the MuJoCo simulation")
    args = ap.parse_args()
    offs, ons = [], []
    for _ in range(max(1, args.repeats)):
        offs.append(run(False, args.seconds, args.rate, args.physics))
        ons.append(run(True, args.seconds, args.rate, args.physics))
    off = min(offs, key=lambda r: r["host_us"])
    on = min(ons, key=lambda r: r["host_us"])
    print(f"SO-101, {off['cycles']:.0f} cycles at 50 Hz, watch rate {args.rate:g} Hz"
          f"{' (physics)' if args.physics else ''}")
    print(f"{'':>10} {'host us/cycle':>14} {'wire bytes/cycle':>17} {'wire us/cycle':>14}")
    for name, r in (("watch off", off), ("watch on", on)):
        print(f"{name:>10} {r['host_us']:14.0f} {r['bytes']:17.1f} {r['wire_us']:14.0f}")
    print(f"health reads: {on['health_reads']:.0f} "
          f"({on['health_reads'] / (off['cycles'] / 50):.1f} per second)")
    health, cycle = read_cost()
    per_cycle = args.rate / 50.0
    print(f"one health read {health:.0f} us, one cycle's write + read {cycle:.0f} us (host): "
          f"at {per_cycle:.2f} reads per cycle the watch adds {per_cycle * health:.0f} us "
          f"({100 * per_cycle * health / cycle:.1f} %) per cycle")
    print(f"A/B cost: host {100 * (on['host_us'] / off['host_us'] - 1):+.1f} %, "
          f"wire {100 * (on['wire_us'] / off['wire_us'] - 1):+.1f} %; "
          f"max loop rate on the wire {1e6 / off['wire_us']:.0f} -> {1e6 / on['wire_us']:.0f} Hz")


if __name__ == "__main__":
    main()
