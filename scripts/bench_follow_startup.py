"""What the view's following costs a command nobody follows, at start-up (``armctl.telemetry``).

The port's holder sets up its telemetry channel when it opens the port. Since the following runs
on Zenoh, the Zenoh session opens only at a follower's ring; this measures that the start-up did
not grow, and what the link costs when someone does follow:

* ``Publisher()`` + ``close()`` (the head file, the doorbell socket, its thread), in a process
  that never imports zenoh, ms (median);
* the link: ``import zenoh`` and opening the session on its Unix socket, in a fresh process, ms;
* a whole command on a port held for real (the simulated servos served on a pty, as the view's
  tests do): ``armctl --port PTY status`` wall time, this tree against another (``--before``, e.g.
  an unpacked ``git archive`` of the commit before), interleaved, medians.

    python scripts/bench_follow_startup.py [--runs 9] [--before /tmp/armctl-before]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PUBLISHER = """
import sys, time
from armctl.telemetry import Publisher
t0 = time.perf_counter()
p = Publisher("/dev/ttyBENCHSTART0")
p.close()
print((time.perf_counter() - t0) * 1e3, 'zenoh' in sys.modules)
"""
LINK = """
import time
from armctl.telemetry import Publisher
p = Publisher("/dev/ttyBENCHSTART1")
t0 = time.perf_counter()
assert p.open_link()
print((time.perf_counter() - t0) * 1e3)
p.close()
"""


def run(code: str, env: dict[str, str]) -> list[str]:
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, timeout=120)
    return out.stdout.split()


def command(tree: Path, pty: str, config: str, env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "armctl", "--config", config, "--port", pty,
                    "--allow-uncalibrated", "status"], env={**env, "PYTHONPATH": str(tree)},
                   capture_output=True, check=True, timeout=120, cwd=tree)
    return (time.perf_counter() - t0) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=9)
    ap.add_argument("--before", type=Path, help="another armctl tree to compare the command with")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    runtime = tempfile.mkdtemp(prefix="armctl-b", dir="/tmp")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "XDG_RUNTIME_DIR": runtime,
           "ARMCTL_LOCK_DIR": runtime}
    pub = [run(PUBLISHER, env) for _ in range(args.runs)]
    if args.before:  # the same in the other tree (its Publisher: the Unix datagram channel)
        old = [float(run(PUBLISHER, {**env, "PYTHONPATH": str(args.before)})[0])
               for _ in range(args.runs)]
        print(f"Publisher() + close() in {args.before}: {statistics.median(old):.2f} ms")
    assert all(z == "False" for _, z in pub), "a Publisher imported zenoh"
    link = [float(run(LINK, env)[0]) for _ in range(args.runs)]
    print(f"Publisher() + close(), nobody following: "
          f"{statistics.median(float(t) for t, _ in pub):.2f} ms (median of {args.runs}; "
          "zenoh never imported)")
    print(f"the link at a ring (import zenoh + session on its socket): "
          f"{statistics.median(link):.1f} ms (median of {args.runs})")

    from armctl.arm.core import Arm
    from armctl.clock import RealClock
    from armctl.view.share import SharedBus

    config = str(ROOT / "config" / "so101.toml")
    sim = Arm.from_config(config, dry_run=True, clock=RealClock()).open()
    shared = SharedBus(sim.bus)
    try:
        trees = [("this tree", ROOT)] + ([("before", args.before)] if args.before else [])
        times: dict[str, list[float]] = {name: [] for name, _ in trees}
        for _name, tree in trees:  # warm-up (bytecode caches)
            command(tree, str(shared.path), config, env)
        for r in range(args.runs):
            for name, tree in trees[r % len(trees):] + trees[:r % len(trees)]:
                times[name].append(command(tree, str(shared.path), config, env))
        for name, ts in times.items():
            print(f"armctl --port PTY status, {name}: {statistics.median(ts):.0f} ms wall "
                  f"(median of {args.runs}; min {min(ts):.0f}, max {max(ts):.0f})")
    finally:
        shared.close()
        sim.close()


if __name__ == "__main__":
    main()
