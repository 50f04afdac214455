"""The SO-101's single closed-form solves answer as before issue 21's speed work: 2,400 targets
(unrelated, nearby and absent present postures, elbow up and down, a given pitch, some targets
anywhere in a box) against the answers of the solver of commit 0594830, stored
(``so101_reference_cases``): the same postures (to rounding), the same refusals, every answer on
its target by forward kinematics."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.kinematics.so101_reference_cases import answers, cases

REF = Path(__file__).with_name("data") / "so101_ik_reference.npz"


def test_the_single_solve_answers_as_the_previous_solver() -> None:
    want = np.load(REF)["q"]
    got = answers()
    arm, pts, _ = cases()
    solved = np.isfinite(want).all(axis=1)
    assert np.array_equal(solved, np.isfinite(got).all(axis=1))
    assert solved.sum() > 0.8 * len(want)
    assert np.abs(got[solved] - want[solved]).max() <= 1e-12
    tips = arm.fk_batch(got[solved])
    assert np.linalg.norm(tips - pts[solved], axis=1).max() <= 1e-9
