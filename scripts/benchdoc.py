"""Run a benchmark and write what it printed into docs/benchmarks.md, so the figures in the
manual are the ones a script measured, dated, with the machine's load beside them.

    python scripts/benchdoc.py bench_ik             # runs scripts/bench_ik.py
    python scripts/benchdoc.py bench_bus --all      # arguments go to the benchmark

The figures go between ``<!-- bench:NAME -->`` and ``<!-- /bench:NAME -->`` in the page (a new
section at the end if the page has none yet); the text around them is the prose that explains
them, written by people. Nothing is asserted: speed is measured, not tested.
"""

from __future__ import annotations

import datetime
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "benchmarks.md"


def block(name: str, args: list[str], output: str) -> str:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    day = datetime.date.today().isoformat()
    cmd = " ".join(["python", f"scripts/{name}.py", *args])
    return (f"<!-- bench:{name} -->\nMeasured {day} by `{cmd}` on {os.cpu_count()} cores "
            f"(load {load:.1f} when it started), Python {sys.version.split()[0]}:\n\n"
            f"```text\n{output.rstrip()}\n```\n<!-- /bench:{name} -->")


def publish(name: str, args: list[str], output: str, page: Path = PAGE) -> None:
    text = page.read_text(encoding="utf-8")
    begin, end = f"<!-- bench:{name} -->", f"<!-- /bench:{name} -->"
    new = block(name, args, output)
    if begin in text and end in text:
        a, b = text.index(begin), text.index(end) + len(end)
        text = text[:a] + new + text[b:]
    else:
        text = text.rstrip() + f"\n\n## {name}\n\n{new}\n"
    tmp = page.with_suffix(".md.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(page)


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    name, args = argv[0].removesuffix(".py").removeprefix("scripts/"), argv[1:]
    script = ROOT / "scripts" / f"{name}.py"
    if not script.is_file():
        print(f"benchdoc: no benchmark {script}", file=sys.stderr)
        return 2
    res = subprocess.run([sys.executable, str(script), *args], cwd=ROOT, capture_output=True,
                         text=True)
    sys.stdout.write(res.stdout)
    sys.stderr.write(res.stderr)
    if res.returncode != 0:
        print(f"benchdoc: {name} failed (exit {res.returncode}); the page is unchanged",
              file=sys.stderr)
        return res.returncode
    publish(name, args, res.stdout)
    print(f"benchdoc: figures written to {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
