"""What publishing telemetry costs the control loop (``armctl.telemetry``).

Three figures:

* the hooks alone: ``note_write`` + ``note_read`` of one cycle (6 servos), in ns;
* a control-loop cycle (sync write of 6 goals + sync read of 6 positions, on the simulated
  STS3215 wire) without a publisher, with one nobody follows, and with one a follower (another
  process, reading at 10 Hz like the view) subscribes to; rounds interleaved, medians; the
  differences per cycle are the amortised costs, the sends included (at most 30 a second);
* one send (the JSON document and a Zenoh ``put`` on the Unix-socket link), in us.

    python scripts/bench_telemetry.py [--cycles 3000] [--repeats 7]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from typing import Any

from armctl.bus.simbus import create_sim_bus
from armctl.clock import VirtualClock
from armctl.telemetry import Publisher

IDS = [1, 2, 3, 4, 5, 6]
FOLLOW = """
import time
from armctl.view.channel import Follower
f = Follower("/dev/ttyBENCH0")
while True:
    f.read()
    time.sleep(0.1)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    bus = create_sim_bus("feetech", servos={i: "sts3215" for i in IDS}, clock=VirtualClock())
    bus.open()
    bus.set_torque(IDS, True)
    bus.sim.record_trace = False
    followed = Publisher("/dev/ttyBENCH0")
    alone = Publisher("/dev/ttyBENCH1")  # nobody follows this one
    follower: subprocess.Popen[bytes] | None = None
    try:
        hook = hook_ns(alone)
        # what the view does, in a process of its own: read (and renew) ten times a second
        follower = subprocess.Popen([sys.executable, "-c", FOLLOW])
        while not followed.following:
            time.sleep(0.01)
        times: dict[str, list[float]] = {"none": [], "alone": [], "followed": []}
        sent0, t_followed = followed.sent, 0.0
        run_once(bus, None, args.cycles)  # warm-up: sync plans built
        order = [("none", None), ("alone", alone), ("followed", followed)]
        for r in range(args.repeats):  # interleaved, in turn first: load drifts hit all alike
            for name, pub in order[r % 3:] + order[:r % 3]:
                dt = run_once(bus, pub, args.cycles)
                times[name].append(dt)
                if name == "followed":
                    t_followed += dt * args.cycles / 1e6
        rate = (followed.sent - sent0) / t_followed
        t0 = time.perf_counter()
        for _ in range(500):
            followed.send()
        send_us = (time.perf_counter() - t0) / 500 * 1e6
        med = {k: statistics.median(v) for k, v in times.items()}
        cycle_s = med["none"] / 1e6
        model = hook / 1e3 + send_us * rate * cycle_s
        print(f"one send (document + Zenoh put, 1 follower): {send_us:.0f} us; "
              f"{rate:.1f} sends a second while followed")
        print(f"amortised cost a cycle, from the parts: nobody following {hook / 1e3:.2f} us, "
              f"followed {model:.2f} us (hooks + sends x rate / cycles a second)")
        print(f"loop, median us a cycle over {args.repeats} x {args.cycles} interleaved: "
              f"none {med['none']:.1f}, nobody following {med['alone']:.1f} "
              f"({med['alone'] - med['none']:+.1f}), followed {med['followed']:.1f} "
              f"({med['followed'] - med['none']:+.1f}); on a loaded machine these differences "
              "are within the noise (compare sets)")
    finally:
        if follower is not None:
            follower.terminate()
            follower.wait()
        followed.close()
        alone.close()
        bus.close()


def hook_ns(pub: Publisher) -> float:
    goals = {i: 2048 for i in IDS}
    read = {i: 2048 for i in IDS}
    n = 200_000
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            pub.note_write("goal_position", goals)
            pub.note_read("present_position", read)
        best = min(best, (time.perf_counter() - t0) / n * 1e9)
    print(f"hooks per cycle, nobody following (note_write + note_read, 6 servos): {best:.0f} ns "
          "(best of 5)")
    return best


def run_once(bus: Any, pub: Publisher | None, cycles: int) -> float:
    """us per cycle of ``cycles`` control-loop cycles with ``pub`` attached (or none)."""
    goals_a = {i: 2000 + i for i in IDS}
    goals_b = {i: 2100 + i for i in IDS}
    bus.telemetry = pub
    write, read = bus.write_goals, bus.read_positions
    try:
        t0 = time.perf_counter()
        for k in range(cycles):
            write(goals_a if k & 1 else goals_b)
            read(IDS)
        return (time.perf_counter() - t0) / cycles * 1e6
    finally:
        bus.telemetry = None


if __name__ == "__main__":
    main()
