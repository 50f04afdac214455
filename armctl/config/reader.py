"""Typed, strict access to one TOML table: the one reader every section's parser uses.

Each section of an arm description (``[bus]``, ``[motion]``, ``[physics]``, ``[watch]``, ...) is
parsed by the module that owns it; they all read through :class:`Reader`, so a wrong type, a
non-finite number, a value outside its ``bounds`` or an unknown key is refused the same way:
with the file, the key and what is wrong.
"""

from __future__ import annotations

import math
import reprlib
from collections.abc import Mapping
from typing import Any

from armctl import bounds
from armctl.errors import ConfigError


class Reader:
    """Typed access to one TOML table, remembering which keys were used."""

    def __init__(self, data: Mapping[str, Any], where: str, path: str | None) -> None:
        self.data = data
        self.where = where
        self.path = path
        self.used: set[str] = set()

    def _key(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def err(self, key: str, message: str, hint: str | None = None) -> ConfigError:
        return ConfigError(message, path=self.path, key=self._key(key), hint=hint)

    def get(self, key: str, types: type | tuple[type, ...], default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise self.err(key, "missing required key")
            return default
        value = self.data[key]
        allowed = types if isinstance(types, tuple) else (types,)
        if isinstance(value, bool) and bool not in allowed:
            raise self.err(key, f"expected {type_name(types)}, got a boolean")
        if not isinstance(value, types):
            raise self.err(key, f"expected {type_name(types)}, got {type(value).__name__} "
                           f"{short(value)}")
        if isinstance(value, float) and not math.isfinite(value):
            raise self.err(key, "must be a finite number")
        return value

    def number(self, key: str, default: Any = ...) -> Any:
        v = self.get(key, (int, float), default)
        return float(v) if isinstance(v, (int, float)) else v

    def bounded(self, key: str, bound: bounds.Bound, default: Any = ...) -> Any:
        """A number of one kind (``bounds``): present, finite and inside its sane range."""
        v = self.get(key, int if bound.integer else (int, float), default)
        if key not in self.data:
            return v
        problem = bound.problem(v)
        if problem:
            raise self.err(key, problem)
        return v if bound.integer else float(v)

    def table(self, key: str, default: Any = ...) -> Reader:
        value = self.get(key, dict, {} if default is not ... else ...)
        return Reader(value, self._key(key), self.path)

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise self.err(
                unknown[0],
                "unknown key",
                hint=f"known keys here: {', '.join(sorted(self.used))}",
            )


def short(value: object) -> str:
    """A value for a one-line message: long strings and deep or long structures abbreviated."""

    r = reprlib.Repr()
    r.maxstring = r.maxother = 60
    r.maxlevel = 2
    r.maxlist = r.maxdict = 4
    return r.repr(value)


def type_name(types: type | tuple[type, ...]) -> str:
    ts = types if isinstance(types, tuple) else (types,)
    names = {int: "integer", float: "number", str: "string", bool: "boolean", list: "array",
             dict: "table"}
    return " or ".join(names.get(t, t.__name__) for t in ts)
