#!/usr/bin/env python3
"""Start-up time of `armctl --help`, side by side with `feetech --help` (feetech-cli) and with
typer's rich help formatting switched on, in one run.

A user runs armctl many times a minute, so start-up is part of the product. The target (issue
22): `armctl --help` within 1.3x of feetech-cli's `--help` on the same machine. Besides the
median wall time, the CPU time (user + sys, the fastest run) is printed: on a machine shared with
other work the wall time mostly measures the queue, the CPU time what the program does.

    pip install -e '.[bench]' && python scripts/bench_startup.py
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import time

RUNS = int(os.environ.get("RUNS", "15"))


CPU: dict[str, float] = {}


def measure(cmd: list[str], env: dict[str, str] | None = None) -> float:
    import resource

    times = []
    cpu = []
    for _ in range(RUNS + 2):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True,
                       env=env)
        times.append(time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    CPU[" ".join(cmd)] = min(cpu[2:])
    return statistics.median(times[2:])  # first runs warm the page cache


RICH = (
    "import sys, typer; from armctl.cli import main as m; "
    "m.app.rich_markup_mode = 'rich'; "
    "import armctl.cli.app as a; a.app.rich_markup_mode = 'rich'; "
    "sys.argv = ['armctl', '--help']; m.main()"
)


def main() -> None:
    py = sys.executable
    # Normal use: Python caches compiled bytecode (.pyc) after the first run. Some sandboxes set
    # PYTHONDONTWRITEBYTECODE=1, so an editable (source) install would compile every module on
    # every run (~25 ms more here), while an installed wheel such as feetech-cli has its .pyc
    # files from install time. Measure what a user sees: let the first run write them.
    cached = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    subprocess.run([py, "-m", "armctl", "--help"], env=cached, stdout=subprocess.DEVNULL,
                   check=True)  # writes the .pyc files
    rows: list[tuple[str, float, float]] = []

    def row(name: str, cmd: list[str]) -> None:
        t = measure(cmd, cached)
        rows.append((name, t, CPU[" ".join(cmd)]))

    row("python -c pass (interpreter floor)", [py, "-c", "pass"])
    row("armctl --help", [py, "-m", "armctl", "--help"])
    try:
        import rich  # noqa: F401

        row("armctl --help, rich formatting on", [py, "-c", RICH])
    except ImportError:
        pass
    # the peer installed beside this interpreter (a venv not on PATH) counts as installed
    here = os.pathsep.join([os.path.dirname(sys.executable), os.environ.get("PATH", "")])
    feetech = shutil.which("feetech", path=here) or shutil.which("feetech-cli", path=here)
    if feetech:
        row("feetech --help (feetech-cli)", [feetech, "--help"])
    else:
        print("feetech-cli not installed (pip install -e '.[bench]'): no reference figure")
    ref = next(((t, c) for n, t, c in rows if n.startswith("feetech")), None)
    print(f"median wall time of {RUNS} runs each; CPU time (user + sys) of the fastest")
    print(f"{'command':<40} {'ms':>8} {'vs feetech':>11} {'CPU ms':>8} {'vs feetech':>11}")
    for name, t, c in rows:
        ratio = f"{t / ref[0]:.2f}x" if ref else "-"
        cratio = f"{c / ref[1]:.2f}x" if ref else "-"
        print(f"{name:<40} {t * 1000:8.1f} {ratio:>11} {c * 1000:8.1f} {cratio:>11}")


if __name__ == "__main__":
    main()
