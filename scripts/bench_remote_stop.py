"""How fast a served arm's Stop ends a grasp, and what a streamed target costs on the bus.

Serves one emulated SO-101 (simulated bus, real time) over Zenoh on loopback in this process,
with its gripper slowed to close at 10 deg/s (``[gripper] speed_deg_s``: its 80 deg travel in
8 s), and drives it from two clients, each with its own Zenoh session:

* **Stop during a grasp** (``--trials`` times): client A opens the gripper and starts
  ``grasp()`` (``gripper close``); after a random 0.3..2 s client B (no lease) sends Stop. Off the
  simulated wire: the delay from the moment B sent Stop to the last goal written to the gripper
  (the hold), the goals written after the stop, how far the hold is from the last goal written
  toward closed (deg; a hold never goes past it) and B's round trip for Stop, p50 / p99 / max.
* **A streamed target** (``--seconds``): A streams a target through ``follow()``; the sync reads
  of ``present_position`` on the wire per step the server's ``Follow`` wrote.

    python scripts/bench_remote_stop.py [--trials 20] [--seconds 2]

Nothing is asserted (tests/remote/test_grasp_stop.py and test_stream_reads.py check the
behaviour): these are the numbers docs/remote.md quotes.
"""

from __future__ import annotations

import argparse
import math
import random
import socket
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SO101 = ROOT / "config" / "so101.toml"


def pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, round(q * (len(s) - 1)))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=2.0)
    args = ap.parse_args()

    import numpy as np

    from armctl.arm.core import Arm
    from armctl.clock import RealClock
    from armctl.errors import MoveInterrupted
    from armctl.remote import connect
    from armctl.remote.net import open_session
    from armctl.remote.server import ArmServer

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    tmp = Path(tempfile.mkdtemp())
    cfg = tmp / "so101-slow-gripper.toml"
    cfg.write_text(SO101.read_text() + "\n[gripper]\nspeed_deg_s = 10\n")
    arm = Arm.from_config(cfg, dry_run=True, clock=RealClock())
    session = open_session(listen=[ep], serving=True)
    arm.open()
    server = ArmServer(arm, session, "bench/stop", say=lambda m: None, hold_after=1.0,
                       lease_ttl=5.0)
    done = threading.Event()
    loop = threading.Thread(target=server.serve, kwargs={"until": done.is_set}, daemon=True)
    loop.start()
    wire = arm.bus.sim
    g = arm.config.gripper
    assert g is not None
    sid, gi = g.servo_id, arm.names.index(g.name)
    deg_per_tick = math.degrees(1.0 / float(arm.joints.scale[gi]))
    closing = 1 if g.closed_rad > g.open_rad else -1  # direction = 1 on this config
    delays: list[float] = []
    rtts: list[float] = []
    after_counts: list[int] = []
    back: list[float] = []
    rng = random.Random(1)
    try:
        with connect("bench/stop", endpoints=[ep]) as a, connect("bench/stop",
                                                                  endpoints=[ep]) as b:
            for _ in range(args.trials):
                a.gripper(1.0)
                wire.record_trace = True
                wire.clear_trace()
                out: list[BaseException] = []

                def close(out: list[BaseException] = out) -> None:
                    try:
                        a.grasp()
                    except MoveInterrupted as exc:
                        out.append(exc)

                t = threading.Thread(target=close)
                t.start()
                time.sleep(rng.uniform(0.3, 2.0))
                t_stop = time.monotonic()
                b.stop()
                rtts.append(time.monotonic() - t_stop)
                t.join(timeout=20)
                if not out:
                    print("a grasp was not interrupted (it ended first?)", file=sys.stderr)
                    continue
                writes = [(wt, gl[sid]) for wt, gl in wire.goal_writes() if sid in gl]
                before = [tick for wt, tick in writes if wt < t_stop]
                after = [(wt, tick) for wt, tick in writes if wt >= t_stop]
                after_counts.append(len(after))
                delays.append(after[-1][0] - t_stop)
                furthest = max(tick * closing for _, tick in writes) * closing
                back.append(closing * (furthest - after[-1][1]) * deg_per_tick)
                assert before
            # a streamed target: reads per step
            lo = np.radians([a.info["ranges_deg"][n][0] for n in a.names]) + 0.01
            hi = np.radians([a.info["ranges_deg"][n][1] for n in a.names]) - 0.01
            q = np.clip(a.read_vector(), lo, hi)
            model = arm.bus.model_of(sid)
            present = model.register("present_position").address
            ids = tuple(arm.joints.ids)
            with a.follow() as f:
                follow = server._follow  # the server's own Follow: what it wrote
                assert follow is not None
                wire.clear_trace()
                s0 = follow.steps_written
                t_end = time.monotonic() + args.seconds
                k = 0
                while time.monotonic() < t_end:
                    q[0] = math.radians(20) * math.sin(k * 0.05)
                    f.set_vector(q)
                    k += 1
                    time.sleep(0.01)
                steps = follow.steps_written - s0
                reads = sum(1 for i in wire.instructions() if i.instruction == "sync_read"
                            and i.address == present and i.ids == ids)
    finally:
        done.set()
        loop.join(timeout=5)
        server.close()
        arm.close()
        session.close()

    def row(name: str, xs: list[float], unit: str, scale: float = 1.0) -> str:
        return (f"{name:<44} p50 {scale * statistics.median(xs):7.1f}  p99 "
                f"{scale * pct(xs, 0.99):7.1f}  max {scale * max(xs):7.1f} {unit}")

    print(f"stop during a grasp ({len(delays)} of {args.trials} trials, gripper closing at "
          "10 deg/s, control period 20 ms):")
    print(row("  stop sent -> last gripper goal (the hold)", delays, "ms", 1000))
    print(row("  client B's round trip for Stop", rtts, "ms", 1000))
    print(row("  hold behind the furthest goal toward closed", back, "deg"))
    print(f"  goals written to the gripper after the stop: {min(after_counts)}.."
          f"{max(after_counts)} (the hold included)")
    print(f"streamed target, {args.seconds:g} s: {steps} steps written, {reads} position reads "
          f"on the wire ({reads / max(steps, 1):.2f} per step)")


if __name__ == "__main__":
    main()
