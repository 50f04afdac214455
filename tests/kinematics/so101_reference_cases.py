"""The SO-101 closed-form cases whose answers ``data/so101_ik_reference.npz`` holds, as the solver
of commit 0594830 (before issue 21's speed work on the single solve) gave them:

    PYTHONPATH=<that checkout> python -m tests.kinematics.so101_reference_cases <out.npz>

Seeded (numpy's PCG64 stream is stable across versions), so only the answers are stored.
"""

from __future__ import annotations

import contextlib
import sys
from importlib import resources
from typing import Any

import numpy as np

N = 2400


def cases() -> tuple[Any, np.ndarray, list[dict[str, Any]]]:
    from armctl.kinematics import urdf
    from armctl.kinematics.serial import ChainArm

    text = resources.files("armctl").joinpath("data/so101.urdf").read_text(encoding="utf-8")
    arm = ChainArm(urdf.parse(text).chain(None, "gripperframe"))
    rng = np.random.default_rng(20261223)
    lim = arm.limits
    q_true = rng.uniform(lim[:, 0], lim[:, 1], (N, arm.n))
    cur = rng.uniform(lim[:, 0], lim[:, 1], (N, arm.n))
    cur[:, -1] = q_true[:, -1]
    near = np.clip(q_true + rng.normal(0.0, 0.05, q_true.shape), lim[:, 0], lim[:, 1])
    pts = arm.chain.tip_transform(q_true)[:, :3, 3]  # the 4x4 products: the same bits then and now
    pts[:60] = rng.uniform((-0.45, -0.45, -0.15), (0.45, 0.45, 0.5), (60, 3))
    out: list[dict[str, Any]] = []
    for i in range(N):
        kind = i % 8
        kw: dict[str, Any] = {"current": cur[i]}
        if kind == 1:
            kw["current"] = None
        elif kind == 2:
            kw["current"] = near[i]
        elif kind == 3:
            kw["elbow"] = "up"
        elif kind == 4:
            kw["elbow"] = "down"
        elif kind == 5:
            kw["pitch"] = float(arm.tool_pitch(q_true[i]))
        out.append(kw)
    return arm, pts, out


def answers() -> np.ndarray:
    from armctl.errors import KinematicsError

    arm, pts, kws = cases()
    res = np.full((len(kws), arm.n), np.nan)
    for i, kw in enumerate(kws):
        kw = dict(kw)
        c = kw.pop("current")
        with contextlib.suppress(KinematicsError):  # a refusal stays NaN
            res[i] = arm.ik(pts[i], c, **kw)
    return res


if __name__ == "__main__":
    np.savez_compressed(sys.argv[1], q=answers())
