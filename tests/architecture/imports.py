"""armctl's import graph, read from the source (every import: at module top, inside functions and
under ``TYPE_CHECKING``), for the layer and privacy rules in this folder and the architecture
page. Reading the AST, not importing, so an optional extra that is missing changes nothing."""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "armctl"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


@dataclass(frozen=True)
class Import:
    source: str  # the importing module
    target: str  # the imported armctl module (or package)
    line: int
    names: tuple[str, ...]  # the names taken from it (from-imports)


def from_module(node: ast.ImportFrom, name: str, is_pkg: bool) -> str:
    """The absolute module a ``from ... import`` in module ``name`` reads (relative ones
    resolved against its package)."""
    if not node.level:
        return node.module or ""
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, *([node.module] if node.module else [])])


def imports_of(name: str, path: Path, known: dict[str, Path]) -> list[Import]:
    out: list[Import] = []
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "armctl" or alias.name.startswith("armctl."):
                    out.append(Import(name, alias.name, node.lineno, ()))
        elif isinstance(node, ast.ImportFrom):
            mod = from_module(node, name, is_pkg)
            if not (mod == "armctl" or mod.startswith("armctl.")):
                continue
            plain = []
            for alias in node.names:
                sub = f"{mod}.{alias.name}"
                if sub in known:  # `from armctl.x import module`
                    out.append(Import(name, sub, node.lineno, ()))
                else:
                    plain.append(alias.name)
            if plain:
                out.append(Import(name, mod, node.lineno, tuple(plain)))
    return out


def all_imports() -> list[Import]:
    known = modules()
    return [imp for name, path in known.items() for imp in imports_of(name, path, known)]


def room(module: str) -> str:
    """The room a module belongs to: its top-level package under armctl, or the leaf module's
    own name for the modules at the root."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "armctl"


# --- where each import runs: at module top (when the module is imported) or lazily ---------------
# The rule "imports at module top unless a measured start-up cost says otherwise" needs every
# import statement, armctl's and other packages', with the place it runs.


@dataclass(frozen=True)
class Statement:
    source: str  # the importing module
    target: str  # the imported module, absolute (an armctl module or package, or another package's)
    line: int
    at_top: bool  # runs when the module is imported (module or class body, not TYPE_CHECKING)
    lazy: bool  # inside a function body, not under TYPE_CHECKING

    @property
    def package(self) -> str:
        """The top-level package: ``armctl``, a standard-library module or a distribution's."""
        return self.target.split(".")[0]


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    inside: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            inside.update(id(n) for n in ast.walk(node))
    return inside


def statements_of(name: str, path: Path, known: dict[str, Path]) -> list[Statement]:
    """Every import statement of one module, one entry per imported module."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    checking = _type_checking_nodes(tree)
    is_pkg = path.name == "__init__.py"
    out: list[Statement] = []

    def add(target: str, node: ast.stmt, in_function: bool) -> None:
        typing_only = id(node) in checking
        out.append(Statement(name, target, node.lineno, at_top=not in_function and not typing_only,
                             lazy=in_function and not typing_only))

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _on_this_python(child.test) is not None:
                # `if sys.version_info >= (3, 11): import tomllib else: import tomli`: the
                # branch this interpreter runs (a backport is not loaded where it is not needed)
                for branch in child.body if _on_this_python(child.test) else child.orelse:
                    visit(ast.Module(body=[branch], type_ignores=[]), in_function)
                continue
            if isinstance(child, ast.Import):
                for alias in child.names:
                    add(alias.name, child, in_function)
            elif isinstance(child, ast.ImportFrom):
                mod = from_module(child, name, is_pkg)
                subs = [f"{mod}.{a.name}" for a in child.names if f"{mod}.{a.name}" in known]
                for sub in subs:  # `from armctl.x import module`
                    add(sub, child, in_function)
                if len(subs) < len(child.names):
                    add(mod, child, in_function)
            visit(child, in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                           ast.Lambda)))

    visit(tree, False)
    return out


def _on_this_python(test: ast.expr) -> bool | None:
    """The value of a ``sys.version_info`` comparison on this interpreter, None for any other
    test."""
    import sys

    text = ast.unparse(test)
    if not re.fullmatch(r"sys\.version_info\s*[<>=!]+\s*\([\d, ]+\)", text):
        return None
    return bool(eval(text, {"__builtins__": {}, "sys": sys}))


def all_statements() -> dict[str, list[Statement]]:
    known = modules()
    return {name: statements_of(name, path, known) for name, path in known.items()}


def is_armctl(target: str) -> bool:
    return target == "armctl" or target.startswith("armctl.")


def is_stdlib(target: str) -> bool:
    import sys

    return target.split(".")[0] in sys.stdlib_module_names


def packages_of(module: str) -> list[str]:
    """What importing ``module`` runs: each enclosing package's ``__init__``, then the module."""
    parts = module.split(".")
    return [".".join(parts[: i + 1]) for i in range(len(parts))]


class TopClosure:
    """What importing an armctl module brings in, read statically: its module-top imports,
    followed through armctl modules (package ``__init__``s included), down to the other packages
    they import at top (standard library or a distribution)."""

    def __init__(self, statements: dict[str, list[Statement]]) -> None:
        self._statements = statements
        self._cache: dict[str, frozenset[str]] = {}

    def packages(self, module: str) -> frozenset[str]:
        """The top-level non-armctl packages ``import module`` loads (stdlib ones included)."""
        if module not in self._cache:
            seen: set[str] = set()
            found: set[str] = set()
            todo = [module]
            while todo:
                m = todo.pop()
                if m in seen:
                    continue
                seen.add(m)
                todo.extend(p for p in packages_of(m)[:-1] if p in self._statements)
                for st in self._statements.get(m, ()):
                    if not st.at_top:
                        continue
                    if is_armctl(st.target):
                        todo.extend(p for p in packages_of(st.target) if p in self._statements)
                    else:
                        found.add(st.package)
            self._cache[module] = frozenset(found)
        return self._cache[module]

    def third_party(self, module: str) -> frozenset[str]:
        """The distributions (neither the standard library nor armctl) ``import module`` loads."""
        return frozenset(p for p in self.packages(module) if not is_stdlib(p)
                         and p != "__future__")
