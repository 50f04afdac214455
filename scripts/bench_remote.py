"""Served arms at scale: N emulated SO-101s served by one ``armctl serve``-like process over Zenoh
on loopback, driven by a client process (this one), for N = 1, 4, 16.

Per N it reports:

* the round trip of a control query (``ctl``: answered on Zenoh's thread, no arm involved) and of
  a command (``read``: queued to the arm's loop, which reads the six servos on the simulated bus,
  then replies), p50 / p99 over all arms;
* the state latency: from the server stamping a state to this process receiving it (the server's
  clock offset estimated by ``RemoteArm.sync_clock``; on one host it is ~0), p50 / p99;
* the server process's CPU per arm (``/proc/PID/stat``, user + system) idle-serving and while
  every arm follows a stream, in percent of one core;
* the streamed-target rate: targets this client puts per second per arm, the streams the
  fail-safe held (a server too starved to hear its client within ``hold_after``, 1 s here),
  and the targets each server applies per second (distinct stream sequence numbers in its
  states: at most its control rate, 50 Hz, by design), beside a local ``Follow`` stepped on
  the same simulated bus as fast as it goes (what local teleop's follower side costs).

    python scripts/bench_remote.py [--arms 1 4 16] [--seconds 3] [--processes]

The servers are one process with one Zenoh session and one thread per arm's loop (``ArmServer.
serve``), each arm with its own simulated bus; with ``--processes``, one process per arm (as
``armctl serve`` runs), each with its own session.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SO101 = ROOT / "config" / "so101.toml"


def serve(n: int, endpoint: str, first: int = 0) -> None:
    """The server process: N arms under bench/armFIRST.., until stdin closes."""
    from armctl.arm.core import Arm
    from armctl.clock import RealClock
    from armctl.remote.net import open_session
    from armctl.remote.server import ArmServer

    session = open_session(listen=[endpoint], serving=True)
    stop = threading.Event()
    servers, threads = [], []
    for k in range(n):
        arm = Arm.from_config(SO101, dry_run=True, clock=RealClock())
        arm.open()
        srv = ArmServer(arm, session, f"bench/arm{first + k}", say=lambda m: None, hold_after=1.0)
        servers.append(srv)
        t = threading.Thread(target=srv.serve, kwargs={"until": stop.is_set}, daemon=True)
        t.start()
        threads.append(t)
    print("ready", flush=True)
    sys.stdin.read()
    stop.set()
    for t in threads:
        t.join(timeout=5)
    for s in servers:
        s.close()
        s.arm.close()
    session.close()


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def local_follow_rate(seconds: float) -> float:
    """A local Follow stepped on the simulated bus as fast as it goes (steps/s)."""
    import numpy as np

    from armctl.arm.core import Arm

    with Arm.from_config(SO101, dry_run=True) as arm:
        f = arm.follow(thread=False)
        f.start()
        q = np.clip(arm.read_vector(), arm.joints.lower + 0.01, arm.joints.upper - 0.01)
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            q[0] = 0.3 * np.sin(n / 50)
            f.set_vector(q)
            f.step()
            n += 1
        return n / (time.perf_counter() - t0)


def bench(n: int, seconds: float, processes: bool = False) -> dict[str, Any]:
    import numpy as np

    from armctl.errors import ArmError
    from armctl.remote import connect
    from armctl.remote import protocol as p

    servers: list[subprocess.Popen[str]] = []
    eps: list[str] = []
    for k in range(n if processes else 1):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        ep = f"tcp/127.0.0.1:{port}"
        # one process serving all N, or (--processes) one process per arm
        args = ["--serve", "1", ep, "--first", str(k)] if processes else ["--serve", str(n), ep]
        servers.append(subprocess.Popen([sys.executable, __file__, *args],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True))
        eps.append(ep)
    for server in servers:
        assert server.stdout is not None
        assert server.stdout.readline().strip() == "ready"
    arms = [connect(f"bench/arm{k}", endpoints=[eps[k] if processes else eps[0]])
            for k in range(n)]
    out: dict[str, Any] = {"arms": n}
    try:
        ctl, cmd = [], []
        for i in range(max(200, 20 * n)):
            a = arms[i % n]
            t0 = time.perf_counter()
            a.command("read", control=False) if i % 2 else a.sync_clock(1)
            (cmd if i % 2 else ctl).append(time.perf_counter() - t0)
        out["ctl_rtt_ms"] = (pct(ctl, 0.5) * 1e3, pct(ctl, 0.99) * 1e3)
        out["cmd_rtt_ms"] = (pct(cmd, 0.5) * 1e3, pct(cmd, 0.99) * 1e3)
        # state latency, on one raw subscriber of every arm's state
        offset = arms[0].sync_clock(9)
        lat: list[float] = []

        def on_state(sample: Any) -> None:
            st = p.decode_json(bytes(sample.payload.to_bytes()), "state")
            lat.append(time.monotonic() + offset - float(st["t"]))

        from armctl.remote.net import direct

        subs = [a.session.declare_subscriber(p.key(a.name, "state"), direct(on_state))
                for a in arms]  # each on its own session (with --processes, its own server)
        c0 = sum(cpu_s(sv.pid) for sv in servers)
        time.sleep(seconds)
        idle = (sum(cpu_s(sv.pid) for sv in servers) - c0) / seconds / n * 100
        for sub in subs:
            sub.undeclare()
        out["state_latency_ms"] = (pct(lat, 0.5) * 1e3, pct(lat, 0.99) * 1e3)
        out["states_per_s_per_arm"] = len(lat) / seconds / n
        out["cpu_idle_pct_per_arm"] = idle
        # every arm follows a stream at 100 targets/s
        follows = [a.follow() for a in arms]
        for f in follows:
            f.start()
        info = arms[0].info
        lo = np.radians([info["ranges_deg"][nm][0] for nm in arms[0].names]) + 0.01
        hi = np.radians([info["ranges_deg"][nm][1] for nm in arms[0].names]) - 0.01
        q = np.clip(arms[0].read_vector(), lo, hi)
        seqs: list[set[int]] = [set() for _ in arms]
        lost: dict[int, str] = {}
        sent = 0
        c0, t0 = sum(cpu_s(sv.pid) for sv in servers), time.monotonic()
        while time.monotonic() - t0 < seconds:
            q[0] = 0.5 * np.sin(time.monotonic() - t0)
            for k, f in enumerate(follows):
                if k in lost:
                    continue
                try:
                    f.set_vector(q)
                except ArmError as exc:  # the fail-safe: the server held it (starved, silent)
                    lost[k] = exc.message
                    continue
                st = arms[k].latest_state or {}
                seq = (st.get("stream") or {}).get("seq")
                if isinstance(seq, int) and seq >= 0:
                    seqs[k].add(seq)
            sent += 1
            time.sleep(0.01)
        took = time.monotonic() - t0
        out["cpu_stream_pct_per_arm"] = (sum(cpu_s(sv.pid) for sv in servers) - c0) / took \
            / n * 100
        out["targets_put_per_s_per_arm"] = sent / took
        out["targets_applied_per_s_per_arm"] = statistics.mean(len(s) for s in seqs) / took
        out["streams_held"] = len(lost)
        for f in follows:
            with contextlib.suppress(ArmError):
                f.close()
    finally:
        for a in arms:
            a.close()
        for server in servers:
            assert server.stdin is not None
            server.stdin.close()
            server.wait(timeout=30)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", type=int, nargs="+", default=[1, 4, 16])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--processes", action="store_true",
                    help="one server process per arm (default: one process serving all)")
    ap.add_argument("--serve", nargs=2, metavar=("N", "ENDPOINT"), help=argparse.SUPPRESS)
    ap.add_argument("--first", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serve:
        serve(int(args.serve[0]), args.serve[1], args.first)
        return
    print(f"local Follow.step on the simulated bus: {local_follow_rate(args.seconds):.0f} "
          "steps/s (one arm, this process)")
    print(f"{'arms':>4} {'ctl rtt ms':>13} {'cmd rtt ms':>13} {'state lat ms':>13} "
          f"{'states/s':>8} {'cpu%/arm idle':>13} {'stream':>7} {'put/s':>6} {'applied/s':>9} "
          f"{'held':>4}")
    for n in args.arms:
        r = bench(n, args.seconds, args.processes)
        print(f"{n:>4} {r['ctl_rtt_ms'][0]:6.2f}/{r['ctl_rtt_ms'][1]:6.2f} "
              f"{r['cmd_rtt_ms'][0]:6.2f}/{r['cmd_rtt_ms'][1]:6.2f} "
              f"{r['state_latency_ms'][0]:6.2f}/{r['state_latency_ms'][1]:6.2f} "
              f"{r['states_per_s_per_arm']:8.1f} {r['cpu_idle_pct_per_arm']:13.1f} "
              f"{r['cpu_stream_pct_per_arm']:7.1f} {r['targets_put_per_s_per_arm']:6.0f} "
              f"{r['targets_applied_per_s_per_arm']:9.1f} {r['streams_held']:4d}", flush=True)


if __name__ == "__main__":
    main()
