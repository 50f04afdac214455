"""The fast paths (issue 21's speed) compute what the paths they replace computed.

The numeric solver's tip and Jacobian in Python floats (``ScalarChain``) against the chain's
numpy ones and against pinocchio; its 3x3 Cholesky solve against numpy's; the closed form's
per-roll plan (only the last virtual link recomputed) bit for bit against ``virtual_chain``; the
seeds drawn once per chain are the seeds ``seeds_for`` draws. Speed itself is measured in
``scripts/bench_ik.py``, never asserted here.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.kinematics import chain_ik, urdf
from armctl.kinematics.numeric import seeds_for
from armctl.kinematics.serial import ChainArm, _planar_limits
from armctl.kinematics.yawpitch import band, virtual_chain
from tests.kinematics.urdf_support import PinFK, random_chain, urdf_text


@pytest.mark.parametrize("seed", range(10))
def test_the_scalar_tip_and_jacobian_are_the_chains(tmp_path: Path, seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    p = tmp_path / "chain.urdf"
    p.write_text(urdf_text(random_chain(rng, int(rng.integers(1, 8)))))
    chain = urdf.load(p).chain(None, "tip")
    sc = chain.scalar()
    assert chain.scalar() is sc  # built once
    for q in rng.uniform(-2.0, 2.0, (30, chain.n)):
        tip, jac = chain.jacobian1(q)
        tip_s, cols = sc.tip_jacobian(q.tolist())
        assert np.abs(np.array(tip_s) - tip).max() < 1e-14
        assert np.abs(np.array(cols).reshape(chain.n, 3).T - jac).max() < 1e-14


def test_the_scalar_tip_is_pinocchios(tmp_path: Path) -> None:
    pytest.importorskip("pinocchio")
    rng = np.random.default_rng(7)
    p = tmp_path / "chain.urdf"
    p.write_text(urdf_text(random_chain(rng, 6)))
    chain = urdf.load(p).chain(None, "tip")
    ref = PinFK(p)
    for q in rng.uniform(-0.09, 0.09, (30, chain.n)):  # inside every joint's limits
        tip, _ = chain.scalar().tip_jacobian(q.tolist())
        assert np.abs(np.array(tip) - ref.frames(chain.names, q, ("tip",))[0]).max() < 1e-12


@settings(max_examples=200, deadline=None)
@given(vals=st.lists(st.floats(-1.0, 1.0), min_size=9, max_size=9),
       lam=st.floats(1e-12, 1.0))
def test_the_3x3_cholesky_solve_is_numpys(vals: list[float], lam: float) -> None:
    j = np.array(vals).reshape(3, 3)
    a = j @ j.T + lam * np.eye(3)
    b = np.array([0.3, -0.2, 0.1])
    y = chain_ik._solve_spd3(a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2], *b)
    want = np.linalg.solve(a, b)
    # both backward stable: the residuals are rounding-sized relative to A and y
    assert np.abs(a @ np.array(y) - b).max() <= 1e-12 * (1.0 + np.abs(a).max() * np.abs(y).max())
    # and the answers agree as far as the system's conditioning lets any two solvers agree
    gap = float(np.abs(np.array(y) - want).max())
    assert gap <= 1e-14 * float(np.linalg.cond(a)) * float(np.abs(want).max())


def test_a_singular_system_falls_back_to_numpys_solver() -> None:
    # a zero pivot (no damping, a rank-deficient J J^T): numpy decides, as before
    with pytest.raises(np.linalg.LinAlgError):
        chain_ik._solve_spd3(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)


def test_the_cached_seeds_are_seeds_for_the_limits_and_read_only() -> None:
    lim = np.array([[-2.5, 2.5], [-1.0, 3.0], [-math.inf, math.inf]])
    s = chain_ik._seeds(lim.tobytes(), 3)
    assert np.array_equal(s, seeds_for(lim, chain_ik.N_SEEDS))
    assert not s.flags.writeable
    assert chain_ik._seeds(lim.tobytes(), 3) is s


def _so101() -> ChainArm:
    text = resources.files("armctl").joinpath("data/so101.urdf").read_text(encoding="utf-8")
    return ChainArm(urdf.parse(text).chain(None, "gripperframe"))


@settings(max_examples=200, deadline=None)
@given(roll=st.floats(-3.0, 3.0))
def test_the_per_roll_plan_is_the_virtual_chain_bit_for_bit(roll: float) -> None:
    arm = _so101()
    st_ = arm.structure
    assert st_ is not None
    arm.ik(arm.fk(np.zeros(arm.n)), np.zeros(arm.n))  # a first solve fills the fixed part
    pl = arm._plan(st_, roll)
    lengths, beta, offs, d = virtual_chain(st_, roll)
    plo, phi = _planar_limits(st_, offs, arm._lo, arm._hi)
    inner, outer = band(lengths)
    assert (pl.lengths, pl.beta, pl.offs, pl.d) == (lengths, beta, offs, d)
    assert (pl.plo, pl.phi, pl.inner, pl.outer) == (plo, phi, inner, outer)
    assert pl.delta == st_.tool_angle - beta[-1]
    assert pl.tol == 1e-12 * sum(lengths)


def test_a_present_posture_a_hair_outside_a_limit_still_solves_from_there() -> None:
    # the limits widened to the rest pose (``_with_start``): the planar limits are then worked
    # out for those, not taken from the plan
    arm = _so101()
    cur = np.clip(np.zeros(arm.n), arm.limits[:, 0], arm.limits[:, 1])
    cur[2] = arm.limits[2, 1] + 0.004  # past the elbow's limit by less than START_SLACK
    target = arm.fk(cur)
    q = arm.ik(target, cur)
    assert np.linalg.norm(arm.fk(q) - target) < 1e-9
    assert q[2] <= cur[2] + 1e-12
