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
  or loaded anyway, and goes to the top.

The closure is read from the AST, not by importing, so a missing optional extra changes nothing.
"""

from __future__ import annotations

import re

from tests.architecture.imports import (
    ROOT,
    TopClosure,
    all_statements,
    is_armctl,
    is_stdlib,
    modules,
)

MARK = "# lazy imports:"
# a measured figure: "+38 ms", "120 ms", "0.4 s"
FIGURE = re.compile(r"\d+(\.\d+)?\s*(ms|s)\b")
# standard-library modules that exist on some platforms only: importing them at top would make
# the module unimportable elsewhere
PLATFORM_ONLY = {"termios", "tty", "fcntl", "grp", "pwd", "resource", "msvcrt", "winreg",
                 "_winapi", "pty"}

# Modules converted by their owners (issue 20: the CLI's engineer for armctl/cli, the kinematics
# and plan owner for armctl/kinematics and armctl/plan). Each entry must still break the rule, so
# the set only shrinks; empty at merge.
PENDING: set[str] = set()


def _comment_lines(path_text: str) -> list[tuple[int, str]]:
    return [(i, line) for i, line in enumerate(path_text.splitlines(), 1)
            if line.startswith(MARK)]


def _problems() -> dict[str, list[str]]:
    """Module -> what is wrong with its lazy imports, one line each, saying what to do."""
    paths = modules()
    statements = all_statements()
    closure = TopClosure(statements)
    out: dict[str, list[str]] = {}
    for name, path in paths.items():
        where = str(path.relative_to(ROOT))
        text = path.read_text(encoding="utf-8")
        comments = _comment_lines(text)
        lazy = [st for st in statements[name] if st.lazy]
        own = closure.packages(name)
        own_third = closure.third_party(name)
        bad: list[str] = []
        costly = 0
        measured = 0  # costly lazy imports a start-up figure must justify (not platform-only)
        for st in lazy:
            spot = f"{where}:{st.line} {st.target}"
            if is_armctl(st.target):
                extra = closure.third_party(st.target) - own_third
                if not extra:
                    bad.append(f"{spot}: brings nothing {name} does not load at top already "
                               f"(no other distribution); move it to the module top")
                    continue
                costly += 1
                measured += 1
                why = f"it loads {', '.join(sorted(extra))}"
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
