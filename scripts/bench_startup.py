#!/usr/bin/env python3
"""Start-up time of `armctl --help`, side by side with `feetech --help` (feetech-cli) and with
typer's rich help formatting switched on, in one run.

A user runs armctl many times a minute, so start-up is part of the product. The issue's target:
`armctl --help` within 1.5x of feetech-cli's `--help` on the same machine.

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


def measure(cmd: list[str], env: dict[str, str] | None = None) -> float:
    times = []
    for _ in range(RUNS + 2):
        t0 = time.perf_counter()
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True,
                       env=env)
        times.append(time.perf_counter() - t0)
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
    rows: list[tuple[str, float]] = []
    rows.append(("python -c pass (interpreter floor)", measure([py, "-c", "pass"], cached)))
    rows.append(("armctl --help", measure([py, "-m", "armctl", "--help"], cached)))
    try:
        import rich  # noqa: F401

        rows.append(("armctl --help, rich formatting on", measure([py, "-c", RICH], cached)))
    except ImportError:
        pass
    feetech = shutil.which("feetech") or shutil.which("feetech-cli")
    if feetech:
        rows.append(("feetech --help (feetech-cli)", measure([feetech, "--help"], cached)))
    else:
        print("feetech-cli not installed (pip install -e '.[bench]'): no reference figure")
    ref = dict(rows).get("feetech --help (feetech-cli)")
    print(f"median of {RUNS} runs each")
    print(f"{'command':<40} {'ms':>8} {'vs feetech':>11}")
    for name, t in rows:
        ratio = f"{t / ref:.2f}x" if ref else "-"
        print(f"{name:<40} {t * 1000:8.1f} {ratio:>11}")


if __name__ == "__main__":
    main()
