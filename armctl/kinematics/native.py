"""Whether the single IK solve's modules run compiled (mypyc, built by ``setup.py``) or as the
Python source beside them, and the guard that keeps a compiled module from running stale.

Python imports an extension module in preference to the ``.py`` of the same name, so in a
development tree (``pip install -e .``) an edited ``serial.py`` would be shadowed by the
``serial.*.so`` compiled from the source before the edit: the arm would run code nobody can
read. The build records a digest of each compiled module's source (``_native.json``); a finder
placed first on ``sys.meta_path`` when ``armctl.kinematics`` is imported lets a compiled module
load only if every recorded source is unchanged, and otherwise loads the ``.py``. All or
nothing: the compiled modules call each other natively, so a mix would not be what was built.

``ARMCTL_NO_NATIVE=1`` (set at run time) loads the sources too, e.g. to compare the two.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

#: what setup.py compiles (it loads this file on its own: so it imports only the standard library)
MODULES = (
    "armctl.kinematics._common",
    "armctl.kinematics.free3_setup",
    "armctl.kinematics.free3",
    "armctl.kinematics.serial",
)
HERE = Path(__file__).resolve().parent
RECORD = HERE / "_native.json"
ENV = "ARMCTL_NO_NATIVE"

_decision: tuple[bool, str] | None = None

# lazy imports: hashlib (+6 ms, OpenSSL) and json (+3 ms) only once a model loads, never for the
# config parsing that imports armctl.kinematics for its protocol


def source(name: str, folder: Path = HERE) -> Path:
    """The ``.py`` of one of ``MODULES`` in ``folder`` (this package's by default)."""
    return folder / (name.rsplit(".", 1)[1] + ".py")


def digests(folder: Path = HERE) -> dict[str, str | None]:
    """What the build records and ``decide`` compares: each module's sha256 of its source's
    bytes, None where the source cannot be read."""
    import hashlib  # +6 ms measured (OpenSSL's _hashlib), paid only once a model is imported

    out: dict[str, str | None] = {}
    for name in MODULES:
        try:
            out[name] = hashlib.sha256(source(name, folder).read_bytes()).hexdigest()
        except OSError:
            out[name] = None
    return out


def disabled(env: str | None) -> bool:
    """Whether ``ARMCTL_NO_NATIVE``'s value asks for the sources (set, and not "0")."""
    return bool(env) and env != "0"


def decide(record: Path, folder: Path, env: str | None) -> tuple[bool, str]:
    """(use the compiled modules, why): compiled only if the record lists exactly ``MODULES``,
    each with its source's present digest, and ``env`` (``ARMCTL_NO_NATIVE``) is unset."""
    if disabled(env):
        return False, f"{ENV} is set"
    import json  # +3 ms measured, paid only once a model is imported (not by config parsing)

    try:
        built = json.loads(record.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return False, "not compiled (no C compiler at install, or ARMCTL_NO_NATIVE at build)"
    except (OSError, ValueError) as exc:
        return False, f"{record.name} is unreadable ({exc})"
    if not isinstance(built, dict) or sorted(built) != sorted(MODULES):
        return False, f"{record.name} lists other modules than armctl compiles"
    now = digests(folder)
    for name in MODULES:
        if now[name] is None or now[name] != built[name]:
            return False, (f"{source(name, folder).name} changed since it was compiled: running "
                           "it as Python (pip install -e . compiles it again)")
    return True, "compiled (mypyc)"


def decision() -> tuple[bool, str]:
    """``decide`` for this installation, made once per process."""
    global _decision
    if _decision is None:
        _decision = decide(RECORD, HERE, os.environ.get(ENV))
    return _decision


class _SourceFirst:
    """Loads ``MODULES`` from their ``.py`` unless ``decision()`` allows the compiled ones."""

    def find_spec(self, fullname: str, path: Sequence[str] | None,
                  target: ModuleType | None = None) -> importlib.machinery.ModuleSpec | None:
        if fullname not in MODULES or decision()[0]:
            return None  # the usual finders: the extension module where one was built
        return importlib.util.spec_from_file_location(fullname, source(fullname))


def install() -> None:
    """Put the guard first on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _SourceFirst) for f in sys.meta_path):
        sys.meta_path.insert(0, _SourceFirst())


def implementation() -> dict[str, str]:
    """For each of ``MODULES`` already imported: "compiled" or "python" (what actually runs)."""
    out = {}
    for name in MODULES:
        mod = sys.modules.get(name)
        if mod is not None:
            path = getattr(mod, "__file__", "") or ""
            compiled = path.endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES))
            out[name] = "compiled" if compiled else "python"
    return out


__all__ = ["ENV", "MODULES", "decide", "decision", "digests", "disabled", "implementation",
           "install", "source"]
