"""A picture of a planned move (pose at start and goal, the tip's path), so a user can look
before powering the arm. matplotlib is an optional extra: ``pip install -e '.[plot]'`` in a
source checkout (the README's install), ``pip install 'armctl[plot]'`` from an index."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from armctl.errors import ArmError, UsageError

# lazy imports: `armctl --help` must not import matplotlib (+565 ms measured, docs/benchmarks.md)

if TYPE_CHECKING:
    from armctl.arm.core import Arm, Plan


def plot_plan(arm: Arm, plan: Plan, out: Path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ArmError(
            "--plot needs matplotlib",
            hint="install it: pip install -e '.[plot]' in a source checkout of armctl, "
            "or pip install 'armctl[plot]'",
        ) from None
    fig, ax = plt.subplots(figsize=(6, 5))
    kin = arm.kinematics
    three_d = arm.config.kind == "yaw"

    def to_plane(pts: np.ndarray) -> np.ndarray:
        if not three_d:
            return pts
        r = np.hypot(pts[:, 0], pts[:, 1]) * np.sign(pts[:, 0] + 1e-12)
        return np.column_stack([r, pts[:, 2]])

    for q, style, label in ((plan.start, ":", "start"), (plan.goal, "-", "goal")):
        pts = np.atleast_2d(kin.fk(arm.chain_angles(q), all_joints=True)) * 1000
        pp = to_plane(pts)
        ax.plot(pp[:, 0], pp[:, 1], style, marker="o", lw=3, label=f"{label} pose")
    tips = plan.path.tips
    if tips is not None and len(tips):
        tp = to_plane(np.asarray(tips) * 1000)
        ax.plot(tp[:, 0], tp[:, 1], "r-", lw=1, label="tip path")
    if plan.target is not None:
        t = to_plane(np.asarray(plan.target)[None, :] * 1000)
        ax.plot(t[:, 0], t[:, 1], "kx", ms=10, label="target")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("r (mm)" if three_d else "x (mm)")
    ax.set_ylabel("z (mm)" if three_d else "y (mm)")
    ax.set_title(f"{arm.config.name}: {plan.kind} path, {plan.path.duration:.2f} s")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    try:
        fig.savefig(out, dpi=100)
    except (OSError, ValueError) as exc:  # no such directory, no permission, unknown format

        raise UsageError(f"--plot: cannot write {out}: {getattr(exc, 'strerror', None) or exc}",
                         hint="give a path in a directory you can write") from None
    finally:
        plt.close(fig)
