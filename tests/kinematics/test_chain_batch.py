"""``ChainArm.ik_batch`` solves the closed-form structure's rows together (``serial_batch``):
its answers are ``ik``'s row by row (the same posture, to rounding), its refusals the same rows',
every answer on its target by forward kinematics (ours, and pinocchio's for the SO-101)."""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.errors import KinematicsError
from armctl.kinematics import serial_batch, urdf
from armctl.kinematics.serial import START_SLACK, ChainArm

TOL = 1e-9  # m
ANG = 1e-9  # rad: numpy's trigonometry against libm's, through the pitch search


def _so101() -> ChainArm:
    text = resources.files("armctl").joinpath("data/so101.urdf").read_text(encoding="utf-8")
    arm = ChainArm(urdf.parse(text).chain(None, "gripperframe"))
    arm.batch_min_free = 8  # the vectorised path at every size here (its default is ~1,000)
    return arm


SO101 = _so101()


def _postures(rng: np.random.Generator, n: int) -> np.ndarray:
    """n random SO-101 postures inside its limits."""
    lim = SO101.limits
    return rng.uniform(lim[:, 0], lim[:, 1], (n, SO101.n))


def _rows(arm: ChainArm, pts: np.ndarray, cur: np.ndarray | None, **kw: object
          ) -> list[np.ndarray | None]:
    out: list[np.ndarray | None] = []
    for i in range(len(pts)):
        kwi = dict(kw)
        if isinstance(kw.get("pitch"), np.ndarray):
            kwi["pitch"] = float(kw["pitch"][i])  # type: ignore[index]
        try:
            out.append(arm.ik(pts[i], None if cur is None else cur[i], **kwi))  # type: ignore[arg-type]
        except KinematicsError:
            out.append(None)
    return out


def _agree(arm: ChainArm, pts: np.ndarray, cur: np.ndarray | None, **kw: object) -> int:
    qb, ok = arm.ik_batch(pts, cur, **kw)  # type: ignore[arg-type]
    solved = 0
    for i, qi in enumerate(_rows(arm, pts, cur, **kw)):
        if qi is None:
            assert not ok[i] and np.isnan(qb[i]).all(), (i, qb[i])
            continue
        assert ok[i], i
        assert np.allclose(qb[i], qi, rtol=0.0, atol=ANG), (i, qb[i], qi)
        assert np.linalg.norm(arm.fk(qb[i]) - pts[i]) <= TOL
        # inside the limits, or where a present angle rests a hair outside one (its rule)
        slack = 0.0 if cur is None or (np.all(cur[i] >= arm.limits[:, 0])
                                       and np.all(cur[i] <= arm.limits[:, 1])) else START_SLACK
        assert np.all(qb[i] >= arm.limits[:, 0] - slack)
        assert np.all(qb[i] <= arm.limits[:, 1] + slack)
        solved += 1
    return solved


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       start=st.sampled_from(["unrelated", "none", "shared", "nearby"]),
       elbow=st.sampled_from(["nearest", "up", "down"]))
def test_the_batch_is_ik_row_by_row(seed: int, start: str, elbow: str) -> None:
    arm = SO101
    rng = np.random.default_rng(seed)
    lim = arm.limits
    n = 120
    q_true = _postures(rng, n)
    pts = arm.fk_batch(q_true)
    pts[:4] = rng.uniform((-0.45, -0.45, -0.15), (0.45, 0.45, 0.5), (4, 3))  # anywhere
    pts[4] = (math.nan, 0.0, 0.1)
    pts[5] = (2.0, 0.0, 0.0)  # out of reach
    pts[6] = (0.0, 0.0, 0.3)  # near the yaw axis
    cur: np.ndarray | None = _postures(rng, n)
    if start == "none":
        cur = None
    elif start == "shared":
        cur = np.broadcast_to(rng.uniform(lim[:, 0], lim[:, 1]), (n, arm.n)).copy()
    elif start == "nearby":
        cur = np.clip(q_true + rng.normal(0.0, 0.05, q_true.shape), lim[:, 0], lim[:, 1])
    if cur is not None:
        cur[7] = lim[:, 1] + 0.003  # a hair outside the limits: the scalar solve's rule
    solved = _agree(arm, pts, cur, elbow=elbow)
    assert solved >= (n // 2 if elbow == "nearest" else n // 5)


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), none=st.booleans())
def test_the_batch_with_a_pitch_is_ik_row_by_row(seed: int, none: bool) -> None:
    arm = SO101
    rng = np.random.default_rng(seed)
    n = 200
    q_true = _postures(rng, n)
    pts = arm.fk_batch(q_true)
    pitch = np.array([arm.tool_pitch(q) for q in q_true])
    pitch[::4] += rng.normal(0.0, 0.4, len(pitch[::4]))  # some only outside the limits
    pitch[5] = math.inf
    cur = None if none else _postures(rng, n)
    qb, ok = arm.ik_batch(pts, cur, pitch=pitch)
    assert _agree(arm, pts, cur, pitch=pitch) >= n // 2
    for i in np.nonzero(ok)[0]:
        assert abs(math.remainder(arm.tool_pitch(qb[i]) - pitch[i], math.tau)) <= ANG


def test_a_large_batch_is_ik_row_by_row_and_pinocchios_fk_agrees(tmp_path: Path) -> None:
    """3,000 targets from unrelated present postures, and the answers' tips by pinocchio."""
    pin = pytest.importorskip("pinocchio")
    arm = SO101
    rng = np.random.default_rng(11)
    n = 3000
    q_true = _postures(rng, n)
    cur = _postures(rng, n)
    cur[:, -1] = q_true[:, -1]
    pts = arm.fk_batch(q_true)
    assert _agree(arm, pts, cur) == n  # every one reachable: all solved
    qb, _ = arm.ik_batch(pts, cur)
    path = tmp_path / "so101.urdf"
    path.write_text(resources.files("armctl").joinpath("data/so101.urdf").read_text("utf-8"))
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    fid = model.getFrameId("gripperframe")
    idx = [model.idx_qs[model.getJointId(nm)] for nm in arm.names]
    for i in range(0, n, 7):
        q = np.zeros(model.nq)
        q[idx] = qb[i]
        pin.framesForwardKinematics(model, data, q)
        assert np.linalg.norm(data.oMf[fid].translation - pts[i]) <= TOL


def test_rows_the_batch_cannot_settle_are_left_to_the_scalar_solve() -> None:
    """A present posture outside a limit and a target on the yaw axis come back as ``todo``
    (the scalar solve decides them); a target nearer the axis than the tip can come, refused."""
    arm = SO101
    st_ = arm.structure
    assert st_ is not None
    fx = serial_batch.fixed_part(st_, tuple(arm.limits[:, 0]), tuple(arm.limits[:, 1]))
    lo, hi = tuple(float(v) for v in arm.limits[:, 0]), tuple(float(v) for v in arm.limits[:, 1])
    pts = np.array([[0.2, 0.0, 0.1], [0.2, 0.0, 0.1], [st_.axis_xy[0], st_.axis_xy[1], 0.2]])
    cur = np.zeros((3, arm.n))
    cur[1, 1] = arm.limits[1, 1] + 0.003
    _, ok, todo = serial_batch.closed_batch(st_, fx, lo, hi, pts, cur, None, "nearest")
    assert ok[0] and not todo[0]
    assert todo[1] and not ok[1]
    near = abs(float(st_.tip_rows[2][0] + st_.tip_rows[2][1]))  # the tip's lateral offset
    if near > 1e-6:
        assert not ok[2]
