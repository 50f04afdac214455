#!/usr/bin/env python3
"""What each lazy import of the library saves: the time ``import TARGET`` takes in a fresh
interpreter that has already imported the module that defers it (so only what the module itself
does not load is counted). The figures the ``# lazy imports:`` comments quote
(tests/architecture/test_imports_at_top.py); median of RUNS fresh processes each, CPU time
(user + sys of the process: on a machine shared with other work the wall time mostly measures
the queue) and wall time.

    python scripts/bench_lazy_imports.py [MODULE_PREFIX ...]

A target that is not installed (an optional extra) is reported as such. The modules the CLI's
and the kinematics/plan owners convert are left out unless asked for by prefix.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.architecture.imports import all_statements, is_armctl, is_stdlib  # noqa: E402

RUNS = int(os.environ.get("RUNS", "7"))
SKIP = ("armctl.cli", "armctl.kinematics", "armctl.plan")

PROBE = """
import importlib, json, sys, time
importlib.import_module(sys.argv[1])
t0, c0 = time.perf_counter(), time.process_time()
try:
    importlib.import_module(sys.argv[2])
    err = None
except ImportError as e:
    err = str(e)
c1, t1 = time.process_time(), time.perf_counter()
print(json.dumps({"wall": (t1 - t0) * 1e3, "cpu": (c1 - c0) * 1e3, "err": err}))
"""


def pairs(prefixes: list[str]) -> list[tuple[str, str]]:
    out: set[tuple[str, str]] = set()
    for name, statements in all_statements().items():
        wanted = any(name.startswith(p) for p in prefixes) if prefixes else \
            not name.startswith(SKIP)
        if not wanted:
            continue
        for st in statements:
            if st.lazy and (is_armctl(st.target) or not is_stdlib(st.target)):
                out.add((name, st.target))
    return sorted(out)


def measure(module: str, target: str) -> tuple[float, float, str | None]:
    walls, cpus, err = [], [], None
    for _ in range(RUNS):
        res = subprocess.run([sys.executable, "-c", PROBE, module, target], cwd=ROOT,
                             capture_output=True, text=True, check=True)
        row = json.loads(res.stdout)
        walls.append(row["wall"])
        cpus.append(row["cpu"])
        err = row["err"]
    return statistics.median(cpus), statistics.median(walls), err


def main() -> None:
    print(f"median of {RUNS} fresh processes; ms to import TARGET after MODULE")
    print(f"{'module':32} {'lazily imports':30} {'CPU ms':>7} {'wall ms':>8}")
    for module, target in pairs(sys.argv[1:]):
        cpu, wall, err = measure(module, target)
        note = f"  (not installed: {err})" if err else ""
        print(f"{module:32} {target:30} {cpu:7.1f} {wall:8.1f}{note}")


if __name__ == "__main__":
    main()
