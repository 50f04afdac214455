"""What every bad input must end in: one line, a code from the README's table, no traceback."""

from __future__ import annotations

import contextlib
import re
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from typer.testing import CliRunner

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "armctl" / "data" / "demo-arm.toml"


def readme_exit_codes() -> set[int]:
    """The codes of the README's exit-code table (the promise the tests hold armctl to)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    table = text.split("## Exit codes", 1)[1].split("\n\n", 2)[1]
    return {int(m) for m in re.findall(r"^\| (\d+) \|", table, flags=re.M)}


EXIT_CODES = readme_exit_codes()


class TookTooLong(BaseException):
    """Raised in the main thread when a bounded call overruns (a BaseException, so neither
    armctl nor CliRunner can mistake it for an error of the command)."""


@contextlib.contextmanager
def time_bound(seconds: float) -> Iterator[None]:
    """Fail, instead of hanging the suite, when the body takes longer than ``seconds``."""

    def alarm(signum: int, frame: Any) -> None:
        raise TookTooLong(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def invoke(*args: str, input: str | None = None, timeout: float = 30.0) -> Any:
    """The CLI, in this process (a subprocess per example would be far too slow to fuzz),
    within a time bound: an input that hangs armctl fails the test."""
    from armctl.cli.main import app

    with time_bound(timeout):
        return CliRunner().invoke(app, list(args), input=input)


def assert_clean(res: Any, *, code: int | None = None) -> str:
    """A clean end: a README exit code, no traceback, and on failure exactly one error line
    (returned) in armctl's form."""
    out = res.stdout + res.stderr
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in out, out
    assert res.exit_code in EXIT_CODES, (res.exit_code, out)
    if code is not None:
        assert res.exit_code == code, (res.exit_code, out)
    if res.exit_code == 0:
        return ""
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("armctl: error: ")]
    assert len(errors) == 1, res.stderr
    assert "Usage:" not in out, out
    return errors[0]


def demo_variant(tmp_path: Path, old: str, new: str, name: str = "arm.toml") -> Path:
    """The demo arm's config with one edit, as a file."""
    text = DEMO.read_text(encoding="utf-8")
    assert old in text, old
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path
