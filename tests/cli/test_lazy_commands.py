"""Lazy command registration (armctl.cli.lazy, issue 22): ``armctl --help`` imports no command
module, builds no command and lists exactly what typer's eager build lists; a command is built
when it runs, and its help, its completion and a mistyped name's error are what they were.

``armctl.cli.listing`` is generated from the registered commands: after adding a command or
changing the first paragraph of its help, run ``python tests/cli/test_lazy_commands.py``."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest
import typer
from typer.core import TyperGroup

from armctl.cli import listing
from armctl.cli.lazy import LazyCommands, Listed, lazy_group, listed
from armctl.cli.main import app

try:
    from typer._click import Context
    from typer._completion_classes import BashComplete
except ImportError:  # pragma: no cover - older typer, on click itself
    from click import Context  # type: ignore
    from click.shell_completion import BashComplete  # type: ignore

ROOT = Path(__file__).resolve().parents[2]
WIDTH = 78  # what click makes of COLUMNS=80


def _ctx(cmd: Any, name: str, parent: Any = None) -> Any:
    """The context click makes for ``cmd`` (its settings: ``-h``), at 80 columns."""
    return Context(cmd, info_name=name, parent=parent, terminal_width=WIDTH,
                   **cmd.context_settings)


def _help(group: Any, *path: str) -> str:
    """The help text of ``armctl PATH...`` as ``--help`` prints it."""
    ctx = _ctx(group, "armctl")
    cmd = group
    for name in path:
        cmd = cmd.get_command(ctx, name)
        ctx = _ctx(cmd, name, parent=ctx)
    return cmd.get_help(ctx)


def _lazy() -> Any:
    group = lazy_group(app)
    assert isinstance(group.commands, LazyCommands)
    return group


def _names() -> list[str]:
    return list(typer.main.get_command(app).commands)  # type: ignore[attr-defined]


def test_help_lists_what_the_eager_build_lists_and_builds_nothing() -> None:
    lazy, eager = _lazy(), typer.main.get_command(app)
    text = _help(lazy)
    assert text == _help(eager)
    assert lazy.commands.built() == []
    assert len(_names()) >= 28 and all(f"  {n} " in text for n in _names())
    # and what typer's own TyperGroup.format_commands writes from the built commands
    ctx = _ctx(eager, "armctl")
    theirs, ours = ctx.make_formatter(), ctx.make_formatter()
    TyperGroup.format_commands(eager, ctx, theirs)  # type: ignore[arg-type]
    lazy.format_commands(_ctx(lazy, "armctl"), ours)
    assert ours.getvalue() == theirs.getvalue() and "Commands:" in ours.getvalue()


EAGER = ("import sys, typer; from armctl.cli.main import app; "
         "typer.main.get_command(app)(['--help'], prog_name='python -m armctl')")


def test_the_entry_point_prints_what_the_eager_build_prints() -> None:
    # in a process of its own each: the listing's order is the order the modules registered in
    env = {**os.environ, "COLUMNS": "80", "PYTHONPATH": str(ROOT)}

    def run(*argv: str) -> str:
        return subprocess.run([sys.executable, *argv], capture_output=True, text=True, env=env,
                              check=True, timeout=60).stdout

    lazy = run("-m", "armctl", "--help")
    assert lazy == run("-c", EAGER)
    assert "Commands:" in lazy and "  move-to-xy  " in lazy


@pytest.mark.parametrize("name", _names())
def test_every_command_help_is_the_eager_one(name: str) -> None:
    lazy = _lazy()
    assert _help(lazy, name) == _help(typer.main.get_command(app), name)
    assert lazy.commands.built() == [name]  # that one, and no other


def test_running_a_command_builds_only_that_one(capsys: pytest.CaptureFixture[str]) -> None:
    lazy = _lazy()
    code = lazy.main(["fk", "0", "0"], prog_name="armctl", standalone_mode=False)
    assert code == 0, capsys.readouterr()
    assert "tip" in capsys.readouterr().out
    assert lazy.commands.built() == ["fk"]


@pytest.mark.parametrize("argv", [["movee"], ["mov-to-xy", "1", "2"], ["--dry-run", "hoem"]])
def test_an_unknown_command_is_refused_as_before(argv: list[str],
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    said = []
    for group in (_lazy(), typer.main.get_command(app)):
        code = group.main(list(argv), prog_name="armctl", standalone_mode=False)
        said.append((code, capsys.readouterr().err))
    assert said[0] == said[1]
    assert said[0][0] == 2 and said[0][1].startswith("armctl: error: no such command")


def _completions(group: Any, args: list[str], incomplete: str) -> list[tuple[str, str]]:
    comp = BashComplete(group, {}, "armctl", "_ARMCTL_COMPLETE")
    return [(c.value, c.help or "") for c in comp.get_completions(args, incomplete)]


@pytest.mark.parametrize(("args", "incomplete"), [
    ([], "mo"), ([], ""), ([], "--dr"), (["move-to-xy"], "--sp"), (["--dry-run", "jog"], "--"),
])
def test_completion_is_the_eager_one(args: list[str], incomplete: str) -> None:
    lazy = _lazy()
    got = _completions(lazy, args, incomplete)
    assert got == _completions(typer.main.get_command(app), args, incomplete)
    assert got, "something completes"
    if not args:
        assert lazy.commands.built() == []  # a command's name completes from the listing


def test_a_remote_variant_is_built_alone_and_the_refusal_names_them_all() -> None:
    # imported here: the module's top imports no command module, so that run as a script it
    # sees the commands registered in the entry point's order
    from armctl.cli.commands_remote import remote_app, remote_command

    eager = typer.main.get_command(remote_app).commands  # type: ignore[attr-defined]
    home = remote_command("home")
    assert [p.name for p in home.params] == [p.name for p in eager["home"].params]
    refusal = remote_command("calibrate")
    assert refusal is not None and refusal.name == "calibrate"
    assert remote_command("list") is None
    lazy = lazy_group(remote_app)
    assert list(lazy.commands) == list(eager) and lazy.commands.built() == []


LISTING = ROOT / "armctl" / "cli" / "listing.py"
REGENERATE = "armctl/cli/listing.py is out of date: run python tests/cli/test_lazy_commands.py"
HEAD = '''"""The commands ``armctl --help`` lists, with the module that registers each and the first
paragraph of its help: what ``armctl.cli.lazy`` lists without importing a command module.

Generated from the registered commands by ``python tests/cli/test_lazy_commands.py``; the test
there fails while this differs from them (a command added, renamed or its help changed).
"""

from __future__ import annotations

from armctl.cli.lazy import Listed

COMMANDS: list[Listed] = [
'''


def render(commands: list[Listed]) -> str:
    """The text of ``armctl/cli/listing.py`` for ``commands``."""
    out = [HEAD]
    for c in commands:
        out.append(f"    Listed({c.name!r}, {c.module!r},\n")
        chunks = textwrap.wrap(c.help or "", 84, drop_whitespace=False) if c.help else []
        texts = [repr(t) for t in chunks] or ["None"]
        extra = "".join(f", {k}={getattr(c, k)!r}" for k in ("short_help", "hidden", "deprecated")
                        if getattr(c, k) != getattr(Listed, k))
        out.append("".join(f"           {t}\n" for t in texts[:-1]))
        out.append(f"           {texts[-1]}{extra}),\n")
    out.append("]\n")
    return "".join(out)


def test_the_listing_is_the_registered_commands() -> None:
    # in this process the order is the order the test modules imported the command modules in
    by_name = sorted(listed(app), key=lambda c: c.name)
    assert sorted(listing.COMMANDS, key=lambda c: c.name) == by_name, REGENERATE
    # in a process of its own, the entry point's order: the file is what the script writes
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, __file__, "--check"], capture_output=True, text=True,
                          env=env, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_entry_point_imports_no_command_module_for_help() -> None:
    code = ("import sys; sys.argv = ['armctl', '--help']\n"
            "from armctl.cli.main import main\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in sys.modules if m.startswith('armctl.cli.commands')"
            " or m in ('numpy', 'serial', 'msgspec', 'socket')))")
    env = {**os.environ, "COLUMNS": "80", "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True, timeout=60).stdout
    assert "Commands:" in out
    assert out.rstrip().splitlines()[-1] == "[]"


def test_a_command_is_built_from_its_module_when_listed_only(
        capsys: pytest.CaptureFixture[str]) -> None:
    lazy = lazy_group(app, listing.COMMANDS)
    assert _help(lazy) == _help(typer.main.get_command(app))
    code = lazy.main(["fk", "0", "0"], prog_name="armctl", standalone_mode=False)
    assert code == 0 and "tip" in capsys.readouterr().out
    assert lazy.commands.built() == ["fk"]


def test_remote_loads_its_variants_when_the_commands_are_listed_only() -> None:
    # the entry point has imported no command module when --remote asks for a variant
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", "armctl", "--remote", "lab/arm", "calibrate"],
                          capture_output=True, text=True, env=env, timeout=60)
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith("armctl: error: calibrate does not run against a served arm")
    assert "--remote runs gripper, home, jog" in done.stderr and "Traceback" not in done.stderr


if __name__ == "__main__":  # regenerate armctl/cli/listing.py (--check: say if it is current)
    text = render(listed(app))
    if "--check" in sys.argv:
        sys.exit(0 if LISTING.read_text(encoding="utf-8") == text else REGENERATE)
    LISTING.write_text(text, encoding="utf-8")
    print(f"wrote {LISTING}")
