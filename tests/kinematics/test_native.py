"""The single solve's compiled modules (``setup.py``, mypyc) and their guard
(``armctl.kinematics.native``, which also tells the build what to compile): a compiled module
runs only if its source is the one it was built from, else the source runs; the interpreted
modules give the stored reference answers bit for bit (the compiled ones are held to them by
``test_so101_reference`` in this process); and where the build is expected to have compiled
them (``ARMCTL_EXPECT_NATIVE=1``, set by ``.ci/run``) they are what runs."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import armctl.kinematics.serial  # noqa: F401  (a model loaded: the guard has decided)
from armctl.kinematics import native

ROOT = Path(__file__).resolve().parents[2]


def test_the_guard_can_be_loaded_by_the_build_on_its_own() -> None:
    """setup.py loads native.py from its path, before anything is installed: it may import only
    the standard library; every module it names has its source."""
    path = ROOT / "armctl" / "kinematics" / "native.py"
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
             for a in n.names}
    names |= {n.module.split(".")[0] for n in ast.walk(tree)
              if isinstance(n, ast.ImportFrom) and n.module and n.level == 0}
    assert names - {"__future__"} <= set(sys.stdlib_module_names), names
    assert "native.py" in (ROOT / "setup.py").read_text(encoding="utf-8")
    for name in native.MODULES:
        assert (ROOT / (name.replace(".", "/") + ".py")).is_file(), name


def _tree(tmp_path: Path) -> Path:
    """A folder with a source per module and the record of a build of exactly them."""
    for name in native.MODULES:
        native.source(name, tmp_path).write_text(f"# {name}\nX = 1\n", encoding="utf-8")
    built = native.digests(tmp_path)
    assert None not in built.values()
    (tmp_path / "_native.json").write_text(json.dumps(built), encoding="utf-8")
    return tmp_path


def test_compiled_only_while_every_source_is_the_one_built(tmp_path: Path) -> None:
    folder = _tree(tmp_path)
    record = folder / "_native.json"
    assert native.decide(record, folder, None) == (True, "compiled (mypyc)")
    assert native.decide(record, folder, "0")[0] and native.decide(record, folder, "")[0]
    # an edit to any one source after the build: that source runs, and all the others
    (folder / "serial.py").write_text("# armctl.kinematics.serial\nX = 2\n", encoding="utf-8")
    use, why = native.decide(record, folder, None)
    assert not use and "serial.py changed since it was compiled" in why
    assert "pip install -e ." in why


@pytest.mark.parametrize("case", ["env", "no record", "garbled", "other modules", "gone"])
def test_the_source_runs_when_the_build_cannot_be_trusted(tmp_path: Path, case: str) -> None:
    folder = _tree(tmp_path)
    record = folder / "_native.json"
    env = None
    if case == "env":
        env = "1"
    elif case == "no record":
        record.unlink()
    elif case == "garbled":
        record.write_text("{not json", encoding="utf-8")
    elif case == "other modules":
        record.write_text(json.dumps({"armctl.kinematics.serial": "0" * 64}), encoding="utf-8")
    else:
        (folder / "free3.py").unlink()
    use, why = native.decide(record, folder, env)
    assert not use, case
    assert why and "\n" not in why


_CHILD = """
import json, sys
import numpy as np
from armctl.kinematics import native
from tests.kinematics.so101_reference_cases import answers
from tests.kinematics.test_so101_reference import REF
want = np.load(REF)["q"]
got = answers()
solved = np.isfinite(want).all(axis=1)
print(json.dumps({
    "decision": native.decision(),
    "implementation": native.implementation(),
    "same_refusals": bool(np.array_equal(solved, np.isfinite(got).all(axis=1))),
    "bit_for_bit": bool(np.array_equal(got[solved], want[solved])),
}))
"""


def test_the_interpreted_modules_give_the_reference_answers_bit_for_bit() -> None:
    """ARMCTL_NO_NATIVE=1 at run time: the sources run, whatever was built, and answer the 2,400
    stored SO-101 cases exactly as stored (so compiled and interpreted are the same solver)."""
    env = {**os.environ, native.ENV: "1", "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", _CHILD], cwd=ROOT, env=env, check=True,
                         capture_output=True, text=True, timeout=300).stdout
    res = json.loads(out.strip().splitlines()[-1])
    assert res["decision"] == [False, f"{native.ENV} is set"]
    assert res["implementation"] == {name: "python" for name in native.MODULES}
    assert res["same_refusals"] and res["bit_for_bit"]


@pytest.mark.skipif(os.environ.get("ARMCTL_EXPECT_NATIVE") != "1",
                    reason="set ARMCTL_EXPECT_NATIVE=1 where the install compiled the kinematics "
                           "(.ci/run does; a local install needs gcc and the Python headers)")
def test_where_the_build_compiled_them_the_compiled_modules_run() -> None:
    assert native.decision() == (True, "compiled (mypyc)")
    assert native.implementation() == {name: "compiled" for name in native.MODULES}


def test_numpy_scalars_of_any_kind_are_taken_as_the_interpreted_code_takes_them() -> None:
    """Compiled functions check their arguments' types: the solve's public inputs take what
    ``float()`` takes (float32 and integer scalars, arrays of them), compiled or not."""
    from importlib import resources

    from armctl.kinematics import urdf
    from armctl.kinematics.serial import ChainArm

    text = resources.files("armctl").joinpath("data/so101.urdf").read_text(encoding="utf-8")
    arm = ChainArm(urdf.parse(text).chain(None, "gripperframe"))
    q = np.array([0.3, -0.4, 0.6, 0.2, 0.1])
    target = arm.fk(q)
    pitch = arm.tool_pitch(q)
    t32, q32, p32 = target.astype(np.float32), q.astype(np.float32), np.float32(pitch)
    want = arm.ik(t32.astype(np.float64), q32.astype(np.float64), pitch=float(p32))
    assert np.array_equal(arm.ik(t32, q32, pitch=p32), want)
    assert np.array_equal(arm.ik_track(t32, q32, pitch=p32), want)
    assert np.linalg.norm(arm.fk(want) - t32) < 1e-9
    zeros = [np.int64(0)] * arm.n
    assert np.array_equal(arm.ik(target, zeros, pitch=np.int64(0)),
                          arm.ik(target, [0.0] * arm.n, pitch=0.0))
