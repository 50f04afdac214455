"""armctl's import graph, read from the source (every import: at module top, inside functions and
under ``TYPE_CHECKING``), for the layer and privacy rules in this folder and the architecture
page. Reading the AST, not importing, so an optional extra that is missing changes nothing."""

from __future__ import annotations

import ast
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
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join([*base, *([node.module] if node.module else [])])
            else:
                mod = node.module or ""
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
