"""Issue 19: a SIGTERM in armctl's first moments exits 130 like Ctrl-C, not 143 (killed).

The command modules take 0.1-0.4 s to import; the handlers used to be installed after that, so a
SIGTERM then met Python's default action. Here the signal is sent at a known moment instead of
after a guessed delay (which a busy machine would make flaky): the child process sends it to
itself when the first heavy module (typer) is imported, which is the CLI's start-up window.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

CHILD = r"""
import importlib.abc, os, signal, sys

class SigtermOnImport(importlib.abc.MetaPathFinder):
    # sends SIGTERM to this process the moment `typer` is first imported: the command line's
    # start-up (importing every command module), where no command runs yet
    def find_spec(self, name, path=None, target=None):
        if name == "typer":
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.SIGTERM)
        return None

sys.meta_path.insert(0, SigtermOnImport())
sys.argv = ["armctl", "--dry-run", "status"]
from armctl.cli.main import main
main()
"""


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_sigterm_while_the_cli_starts_exits_130() -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                         timeout=120, env=env, cwd=ROOT)
    assert res.returncode == 130, (res.returncode, res.stderr[-2000:])
    assert "interrupted (SIGTERM)" in res.stderr
    assert "Traceback" not in res.stderr


def test_importing_the_entry_point_imports_no_command() -> None:
    """The window before the handlers is the entry module's import: it must stay that small."""
    code = ("import sys; import armctl.cli.main; "
            "print(sorted(m for m in sys.modules if m.startswith(('typer', 'click', 'numpy', "
            "'armctl.cli.commands'))))")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, env=env, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"
