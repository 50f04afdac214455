"""Helpers of the file tests (``tests/robustness/test_files_*.py``): a simulated SO-101
config, the files of a directory, and armctl in a subprocess under a file size limit (the full
disk of issue 19, as ``ulimit -f``)."""

from __future__ import annotations

import csv
import os
import resource
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tests.support.teleop import demo_text

ROOT = Path(__file__).resolve().parents[2]


def calibrated(tmp_path: Path, name: str = "arm.toml", extra: str = "") -> Path:
    """The simulated SO-101 (backend sim: its bus is the one a real run would use)."""
    p = tmp_path / name
    p.write_text(demo_text() + "\n" + extra)
    return p


def files(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


def limited(limit: int) -> Callable[[], None]:
    def cap() -> None:  # in the child, before armctl: `ulimit -f`
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.getrlimit(
            resource.RLIMIT_FSIZE)[1]))
    return cap


def run_limited(tmp_path: Path, limit: int, *args: str, timeout: float = 120) -> Any:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.run([sys.executable, "-m", "armctl", *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=timeout,
                          preexec_fn=limited(limit))


def whole_rows(path: Path) -> list[list[str]]:
    text = path.read_text()
    assert text.endswith("\n"), text[-80:]  # never a half row at the end
    rows = list(csv.reader(text.splitlines()))
    assert all(len(r) == len(rows[0]) for r in rows)
    return rows


def one_error_line(stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    errors = [ln for ln in stderr.splitlines() if ln.startswith("armctl: error: ")]
    assert len(errors) == 1, stderr
    return errors[0]


def header_of_so101() -> list[str]:
    return [f"{n}_deg" for n in ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex",
                                 "wrist_roll", "gripper")]
