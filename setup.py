"""armctl's build: the project is in ``pyproject.toml``; this file only compiles the single IK
solve's modules with mypyc, where a C compiler is at hand.

Why: the SO-101's closed-form solve is ~13 candidate postures of float arithmetic, 48 us a solve
interpreted; compiled by mypyc from the very same typed source it is ~22 us (issue 21's target
was 25 us; ``scripts/bench_ik.py``). mypyc compiles the source that is tested and type-checked,
so there is no second implementation to keep in step, and its floats are C doubles through the
same libm calls, so answers are bit for bit those of the interpreted code (the stored reference
cases in ``tests/kinematics/test_so101_reference.py`` hold both to it).

The compiled modules are optional: without a compiler (or with ``ARMCTL_NO_NATIVE=1`` set for
the build) armctl installs as pure Python and answers the same, only slower. The build also
writes ``armctl/kinematics/_native.json`` (a digest of each compiled module's source) beside the
extensions: ``armctl.kinematics.native`` uses a compiled module only if its source is the one
it was built from, so an edited module in a development tree runs as written, never stale.
Which modules, the digest and the switch have their one home in that module, loaded here on
its own.
"""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path
from types import ModuleType
from typing import Any

from setuptools import setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent


def _guard() -> ModuleType:
    """``armctl/kinematics/native.py``, loaded on its own (it imports only the standard library):
    the modules to compile and the digest to record have their one home there."""
    spec = importlib.util.spec_from_file_location(
        "armctl_build_native", ROOT / "armctl" / "kinematics" / "native.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


GUARD = _guard()
# the single solve's path (``ChainArm._closed``, ``free3.solve_free_scalar``, their helpers)
NATIVE = [str(GUARD.source(name).relative_to(ROOT)) for name in GUARD.MODULES]


class BuildExt(build_ext):
    """build_ext that records, beside the compiled modules, which sources they were built from;
    all or nothing: with any optional extension missing there is no record (pure Python)."""

    def run(self) -> None:
        super().run()
        outputs = [Path(self.get_ext_fullpath(ext.name)) for ext in self.extensions]
        if not outputs or not all(path.exists() for path in outputs):
            return  # an optional build failed (or none ran): no record, pure Python is used
        record = Path(self.get_ext_fullpath(GUARD.MODULES[0])).with_name(GUARD.RECORD.name)
        built = GUARD.digests()
        tmp = record.with_suffix(".tmp")
        tmp.write_text(json.dumps(built, indent=1, sort_keys=True) + "\n", encoding="utf-8")
        os.replace(tmp, record)


def ext_modules() -> list[Any]:
    if GUARD.disabled(os.environ.get(GUARD.ENV)):
        return []
    try:
        from mypyc.build import mypycify

        # the modules it follows (the rest of armctl) are read for their types, not checked:
        # the build's environment has numpy (pyproject's build requirements), not the extras
        exts = mypycify(["--follow-imports=silent", "--ignore-missing-imports", *NATIVE],
                        opt_level="3", group_name="armctl_native")
    except (Exception, SystemExit) as exc:  # mypy exits on a type error: pure Python then
        print(f"armctl: the kinematics are not compiled ({exc}); pure Python is used")
        return []
    for ext in exts:
        ext.optional = True  # a failed C build leaves pure Python, not a failed install
    return exts


setup(ext_modules=ext_modules(), cmdclass={"build_ext": BuildExt})
