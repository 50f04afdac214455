"""Imports at module top, unless a measured start-up cost says otherwise (issue 20).

An import at the top of a module says what the module needs, once, where a reader looks; it fails
when the module is imported rather than in the middle of a move; and the import graph the layer
test checks is the one that runs. An import inside a function body (not under ``TYPE_CHECKING``)
is allowed only where it buys something, and the module says so:

- the module carries ONE module-level comment line starting ``# lazy imports:`` that says why,
  with the measured figure (e.g. "`armctl --help` must not import numpy: +38 ms,
  docs/benchmarks.md#start-up"), and a module with that comment has a lazy import (so the comment
  cannot outlive its reason);
- each lazily imported armctl module is costly for this module: its static top-level import
  closure (module-top imports, followed through armctl modules and their package ``__init__``s)
  brings in a distribution (numpy, mujoco, zenoh, the SDKs, typer, ...) that the importing
  module's own top-level closure does not already bring. Deferring what is loaded anyway is
  pointless;
- a lazy import of another distribution (``import mujoco``) is costly by definition (an optional
  extra stays importable without it), unless the module's closure loads it at top already;
- a standard-library module is imported lazily only if it is platform-only (``termios``, ``tty``,
  ``fcntl``, ``grp``, ``pwd``, ...), with the comment: the rest of the standard library is cheap
  or loaded anyway, and goes to the top;
- the one exception to the two rules above: an import whose own line says what it was measured
  to cost (``# here: +18 ms measured, only --version reads it``), in a module with the comment.
  A cost in armctl's own modules or the standard library is real (the URDF reader is 17 ms that a
  config without a URDF need not pay), but only a measurement, written where the import is, can
  say so; ``scripts/bench_lazy_imports.py`` measures them.

The closure is read from the AST, not by importing, so a missing optional extra changes nothing;
of an ``if sys.version_info ...`` test only the branch this interpreter runs counts (``tomli`` is
not loaded where ``tomllib`` is). What a lazy import of an armctl module saves in armctl's own
modules and the standard library does not count as a cost: only distributions do.
"""

from __future__ import annotations

import re
from pathlib import Path

from tests.architecture.imports import (
    ROOT,
    TopClosure,
    all_statements,
    is_armctl,
    is_stdlib,
    modules,
    statements_of,
)

MARK = "# lazy imports:"
# a measured figure: "+38 ms", "120 ms", "0.4 s"
FIGURE = re.compile(r"\d+(\.\d+)?\s*(ms|s)\b")
# an import line's own measured cost: "# ... +18 ms measured ..."
LINE_FIGURE = re.compile(r"#.*\+\d+(\.\d+)?\s*(ms|s) measured")
# standard-library modules that exist on some platforms only: importing them at top would make
# the module unimportable elsewhere
PLATFORM_ONLY = {"termios", "tty", "fcntl", "grp", "pwd", "resource", "msvcrt", "winreg",
                 "_winapi", "pty"}

# Modules still to be converted (each entry must still break the rule, so the set only shrinks).
# Empty: the rule holds in every armctl module.
PENDING: set[str] = set()


def _comment_lines(path_text: str) -> list[tuple[int, str]]:
    """Each ``# lazy imports:`` line, by line number, with the comment lines that continue it."""
    lines = path_text.splitlines()
    out = []
    for i, line in enumerate(lines):
        if line.startswith(MARK):
            block = [line]
            for more in lines[i + 1:]:
                if not more.startswith("# ") or more.startswith(MARK):
                    break
                block.append(more)
            out.append((i + 1, " ".join(block)))
    return out


def _problems(paths: dict[str, Path] | None = None, root: Path = ROOT) -> dict[str, list[str]]:
    """Module -> what is wrong with its lazy imports, one line each, saying what to do (armctl's
    modules, or the given ones: the tests below check the rule on small made-up packages)."""
    if paths is None:
        paths = modules()
        statements = all_statements()
    else:
        statements = {n: statements_of(n, p, paths) for n, p in paths.items()}
    closure = TopClosure(statements)
    out: dict[str, list[str]] = {}
    for name, path in paths.items():
        where = str(path.relative_to(root))
        text = path.read_text(encoding="utf-8")
        comments = _comment_lines(text)
        lazy = [st for st in statements[name] if st.lazy]
        source = text.splitlines()
        own = closure.packages(name)
        own_third = closure.third_party(name)
        bad: list[str] = []
        costly = 0
        measured = 0  # costly lazy imports a start-up figure must justify (not platform-only)
        for st in lazy:
            spot = f"{where}:{st.line} {st.target}"
            if is_armctl(st.target):
                extra = closure.third_party(st.target) - own_third
                if not extra and LINE_FIGURE.search(source[st.line - 1]):
                    extra = {"a cost measured on its line"}
                if not extra:
                    bad.append(f"{spot}: brings nothing {name} does not load at top already "
                               f"(no other distribution); move it to the module top")
                    continue
                costly += 1
                measured += 1
                why = f"it loads {', '.join(sorted(extra))}"
            elif is_stdlib(st.target) and LINE_FIGURE.search(source[st.line - 1]):
                costly += 1
                measured += 1
                why = "its cost is measured on its line"
            elif is_stdlib(st.target):
                if st.package not in PLATFORM_ONLY:
                    bad.append(f"{spot}: the standard library is cheap or loaded anyway; move it "
                               f"to the module top")
                    continue
                if st.package in own:
                    bad.append(f"{spot}: {name} loads {st.package} at top already; move it to "
                               f"the module top")
                    continue
                costly += 1
                why = f"{st.package} is platform-only"
            else:
                if st.package in own:
                    bad.append(f"{spot}: {name} loads {st.package} at top already; move it to "
                               f"the module top")
                    continue
                costly += 1
                measured += 1
                why = f"it is the distribution {st.package}"
            if not comments:
                bad.append(f"{spot}: lazy ({why}); if start-up or an optional extra needs that, "
                           f"say so in one module-level line '{MARK} <why, measured figure>', "
                           f"else move it to the module top")
        if len(comments) > 1:
            lines = ", ".join(str(i) for i, _ in comments)
            bad.append(f"{where}:{lines}: more than one '{MARK}' line; keep one")
        if comments and not costly:
            bad.append(f"{where}:{comments[0][0]}: '{MARK}' but no lazy import that needs it; "
                       f"delete the comment")
        if comments and measured and not FIGURE.search(comments[0][1]):
            bad.append(f"{where}:{comments[0][0]}: '{MARK}' without a measured figure (e.g. "
                       f"'+38 ms'); measure the start-up cost and say it")
        if bad:
            out[name] = bad
    return out


def test_imports_are_at_module_top_unless_a_measured_cost_says_otherwise() -> None:
    problems = _problems()
    bad = [line for name, lines in sorted(problems.items()) if name not in PENDING
           for line in lines]
    assert not bad, ("imports at module top unless a measured start-up cost says otherwise "
                     "(tests/architecture/test_imports_at_top.py):\n" + "\n".join(bad))


def test_pending_modules_still_wait_for_their_owners() -> None:
    problems = _problems()
    known = modules()
    unknown = sorted(PENDING - set(known))
    assert not unknown, f"not armctl modules, drop from PENDING: {unknown}"
    done = sorted(PENDING - set(problems))
    assert not done, f"converted, drop from PENDING: {done}"
    others = sorted(m for m in PENDING
                    if not m.startswith(("armctl.cli", "armctl.kinematics", "armctl.plan")))
    assert not others, f"only the owners' trees wait; convert these now: {others}"


def _package(tmp: Path, files: dict[str, str]) -> dict[str, Path]:
    """A made-up ``armctl`` package under ``tmp``: module name -> its file."""
    paths = {}
    for name, text in files.items():
        parts = name.split(".")
        is_pkg = name == "armctl" or name.endswith(".pkg")
        path = tmp.joinpath(*parts, "__init__.py") if is_pkg else \
            tmp.joinpath(*parts[:-1], parts[-1] + ".py")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        paths[name] = path
    return paths


HEAVY = "import numpy\n"
CHEAP = "import json\n"


def test_the_rule_refuses_a_lazy_import_that_brings_nothing_new(tmp_path: Path) -> None:
    paths = _package(tmp_path, {
        "armctl": "", "armctl.heavy": HEAVY, "armctl.cheap": CHEAP,
        "armctl.user": "import numpy\n\ndef f():\n    import armctl.heavy\n"
                       "    from armctl import cheap\n    import numpy\n    import json\n",
    })
    found = _problems(paths, tmp_path)["armctl.user"]
    assert len(found) == 4, found
    assert found[0].startswith("armctl/user.py:4 armctl.heavy: brings nothing")
    assert found[1].startswith("armctl/user.py:5 armctl.cheap: brings nothing")
    assert found[2].startswith("armctl/user.py:6 numpy: armctl.user loads numpy at top")
    assert found[3].startswith("armctl/user.py:7 json: the standard library")
    assert all(line.endswith("move it to the module top") for line in found)


def test_the_rule_wants_one_comment_with_a_figure_for_a_costly_lazy_import(
        tmp_path: Path) -> None:
    lazy = "\ndef f():\n    import armctl.heavy\n    import mujoco\n"
    paths = _package(tmp_path, {
        "armctl": "", "armctl.heavy": "import armctl.pkg.inner\n",
        "armctl.pkg": HEAVY, "armctl.pkg.inner": "",  # numpy through a package __init__
        "armctl.bare": lazy,
        "armctl.vague": "# lazy imports: it is slow\n" + lazy,
        "armctl.twice": "# lazy imports: +38 ms\n# lazy imports: +1 ms\n" + lazy,
        "armctl.good": "# lazy imports: `armctl --help` must not import numpy\n# (+38 ms)\n"
                       + lazy,
        "armctl.stale": "# lazy imports: +38 ms\nimport json\n",
        "armctl.posix": "# lazy imports: termios is POSIX-only\n\ndef f():\n"
                        "    import termios\n",
    })
    found = _problems(paths, tmp_path)
    assert [line.split(":")[1] for line in found["armctl.bare"]] == ["3 armctl.heavy", "4 mujoco"]
    assert "it loads numpy" in found["armctl.bare"][0]
    assert "it is the distribution mujoco" in found["armctl.bare"][1]
    assert len(found["armctl.vague"]) == 1 and "without a measured figure" in found[
        "armctl.vague"][0]
    assert len(found["armctl.twice"]) == 1 and "more than one" in found["armctl.twice"][0]
    assert len(found["armctl.stale"]) == 1 and "delete the comment" in found["armctl.stale"][0]
    assert "armctl.good" not in found and "armctl.posix" not in found


def test_the_rule_ignores_type_checking_and_reads_the_version_branch_this_python_runs(
        tmp_path: Path) -> None:
    paths = _package(tmp_path, {
        "armctl": "",
        "armctl.toml": "import sys\nif sys.version_info >= (3, 0):\n    import tomllib\n"
                       "else:\n    import tomli as tomllib\n",
        "armctl.user": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                       "    import numpy\n\ndef f():\n    import armctl.toml\n"
                       "    if TYPE_CHECKING:\n        import mujoco\n",
    })
    found = _problems(paths, tmp_path)
    # tomli is the branch this interpreter does not run: armctl.toml brings no distribution
    assert found["armctl.user"] == [
        "armctl/user.py:6 armctl.toml: brings nothing armctl.user does not load at top already "
        "(no other distribution); move it to the module top"]
