"""One public face per room: no module touches another module's private (``_name``) members.

What one module needs of another becomes a public, documented method or a narrow ``Protocol``.
Found by reading the AST of every module in ``armctl/``:

- ``from armctl.x import _name`` and ``module._name`` on an imported armctl module;
- ``obj._name`` on anything but ``self`` / ``cls`` where this module does not define ``_name``
  itself (a class comparing two of its own instances may read the other's private state; a
  module reaching into an object another module owns may not).

Underscored names the standard library documents as public (``sys._getframe``, a named tuple's
``_replace``, ``os._exit``) are not private members in this sense.
"""

from __future__ import annotations

import ast

from tests.architecture.imports import modules

STDLIB_PUBLIC = {"_getframe", "_exit", "_replace", "_asdict", "_fields", "_make",
                 "_field_defaults", "_value_", "_name_", "_missing_", "_generate_next_value_"}
# Known accesses being removed in this wave (issue 20): (module, attribute). Only shrinks.
KNOWN: set[tuple[str, str]] = set()


def _defined_here(tree: ast.AST) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, (ast.Store, ast.Del)) \
                and isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
            names.add(node.attr)  # this module's classes own it
        elif isinstance(node, ast.arg):
            names.add(node.arg)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__") and name not in STDLIB_PUBLIC


def private_accesses() -> list[tuple[str, int, str]]:
    found = []
    for name, path in modules().items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        here = _defined_here(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("armctl"):
                for alias in node.names:
                    if _private(alias.name):
                        found.append((name, node.lineno, alias.name))
            elif isinstance(node, ast.Attribute) and _private(node.attr):
                owner = node.value
                if isinstance(owner, ast.Name) and owner.id in ("self", "cls"):
                    continue
                if isinstance(owner, ast.Call) and isinstance(owner.func, ast.Name) \
                        and owner.func.id == "super":
                    continue
                if node.attr in here and not (isinstance(owner, ast.Name)
                                              and owner.id not in here):
                    continue
                found.append((name, node.lineno, node.attr))
    return found


def test_no_module_touches_another_modules_private_members() -> None:
    found = private_accesses()
    new = [f"{m}:{line}: {attr}" for m, line, attr in found if (m, attr) not in KNOWN]
    assert not new, "private members reached across modules:\n" + "\n".join(sorted(new))
    gone = KNOWN - {(m, a) for m, _, a in found}
    assert not gone, f"fixed, drop from KNOWN: {sorted(gone)}"
