"""The given-pitch 3-link solve in floats (``three_link.solve_pitch_scalar``) is the batch one
(``three_link.solve_pitch``) on each row; and the SO-101's pitched solves, which use it, are the
ones the array path gave, checked by forward kinematics."""

from __future__ import annotations

import math
from importlib import resources

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.errors import KinematicsError
from armctl.kinematics import three_link, urdf
from armctl.kinematics.serial import ChainArm

ANG = 1e-12  # rad: libm's and numpy's trigonometry may differ in the last bits


def _so101() -> ChainArm:
    text = resources.files("armctl").joinpath("data/so101.urdf").read_text(encoding="utf-8")
    return ChainArm(urdf.parse(text).chain(None, "gripperframe"))


@settings(max_examples=60, deadline=None)
@given(
    lens=st.tuples(*[st.floats(0.03, 0.4)] * 3),
    limited=st.booleans(),
    elbow=st.sampled_from(["nearest", "up", "down"]),
    have_ref=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_the_scalar_pitched_solve_is_the_batch_one_row_by_row(
    lens: tuple[float, float, float], limited: bool, elbow: str, have_ref: bool, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    rows = 64
    lim = np.array([(-2.0, 2.2), (-1.7, 1.6), (-1.8, 1.9)]) if limited else np.array(
        [(-math.inf, math.inf)] * 3)
    q_true = rng.uniform(-2.5, 2.5, (rows, 3))
    phi = np.cumsum(q_true, axis=1)
    pts = np.stack(((np.array(lens) * np.cos(phi)).sum(axis=1),
                    (np.array(lens) * np.sin(phi)).sum(axis=1)), axis=1)
    pts[:4] = rng.uniform(-1.5, 1.5, (4, 2))  # some out of reach
    psi = phi[:, -1] + rng.normal(0.0, 0.05, rows) * (rng.random(rows) < 0.3)
    ref = rng.uniform(-2.0, 2.0, (rows, 3))
    qb, ok = three_link.solve_pitch(np.array(lens), lim, pts, psi,
                                    ref if have_ref else np.zeros((rows, 3)), have_ref, elbow)
    lo = tuple(float(v) for v in lim[:, 0])
    hi = tuple(float(v) for v in lim[:, 1])
    solved = 0
    for i in range(rows):
        q = three_link.solve_pitch_scalar(lens, lo, hi, float(pts[i, 0]), float(pts[i, 1]),
                                          float(psi[i]),
                                          tuple(ref[i]) if have_ref else None, elbow)
        assert (q is not None) == bool(ok[i]), (i, q, qb[i])
        if q is not None:
            solved += 1
            assert np.allclose(q, qb[i], rtol=0.0, atol=ANG), (i, q, qb[i])
            acc = np.cumsum(q)
            tip = (sum(lens[j] * math.cos(acc[j]) for j in range(3)),
                   sum(lens[j] * math.sin(acc[j]) for j in range(3)))
            assert math.dist(tip, pts[i]) <= 1e-9
            assert abs(math.remainder(acc[-1] - psi[i], math.tau)) <= 1e-9
    assert solved >= 1 or limited


def test_so101_pitched_solves_are_the_array_paths(monkeypatch: pytest.MonkeyPatch) -> None:
    """2,000 SO-101 targets with the tool pitch given, from unrelated and absent present
    postures and every elbow choice: the same answers (to 1e-12 rad) and the same refusals as
    with the fast path switched off, each answer on its target by forward kinematics."""
    arm = _so101()
    rng = np.random.default_rng(7)
    lim = arm.limits
    n = 2000
    q_true = rng.uniform(lim[:, 0], lim[:, 1], (n, arm.n))
    cur = rng.uniform(lim[:, 0], lim[:, 1], (n, arm.n))
    cur[:, -1] = q_true[:, -1]
    targets = arm.fk_batch(q_true)
    pitches = [arm.tool_pitch(q) + (rng.normal(0.0, 0.3) if i % 3 == 0 else 0.0)
               for i, q in enumerate(q_true)]

    def run() -> list[np.ndarray | str]:
        out: list[np.ndarray | str] = []
        for i in range(n):
            c = None if i % 5 == 0 else cur[i]
            elbow = ("nearest", "up", "down")[i % 3]
            try:
                out.append(arm.ik(targets[i], c, pitch=pitches[i], elbow=elbow))
            except KinematicsError as exc:
                out.append(type(exc).__name__)
        return out

    fast = run()
    monkeypatch.setattr(three_link, "solve_pitch_scalar", lambda *a, **k: None)
    slow = run()
    solved = 0
    for i, (a, b) in enumerate(zip(fast, slow, strict=True)):
        if isinstance(b, str):
            assert a == b, (i, a, b)
            continue
        assert not isinstance(a, str), (i, a)
        assert np.allclose(a, b, rtol=0.0, atol=ANG), (i, a, b)
        assert np.linalg.norm(arm.fk(a) - targets[i]) <= 1e-9
        assert abs(math.remainder(arm.tool_pitch(a) - pitches[i], math.tau)) <= 1e-9
        solved += 1
    assert solved > n // 3
