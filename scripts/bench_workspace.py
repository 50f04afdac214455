"""What the workspace check costs a plan: planning SO-101 moves with the shipped [workspace]
(floor + base column: the tip, the elbow, the wrist and points every 10 mm along each link, on
every sample) against the same config without one.

    python scripts/bench_workspace.py [--repeat 30]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from armctl.arm.connect import make_bus
from armctl.arm.core import Arm
from armctl.config import loader as config
from armctl.plan.model import workspace_points

ROOT = Path(__file__).resolve().parents[1]


def plans(arm: Arm, repeat: int) -> tuple[float, float, int]:
    q0 = arm.read_vector()
    line_t = joint_t = 0.0
    steps = 0
    for _ in range(repeat):
        t = time.perf_counter()
        p = arm.plan_move_to([0.20, 0.05, 0.10], start=q0)
        line_t += time.perf_counter() - t
        steps = p.path.steps
        t = time.perf_counter()
        arm.plan_move_joints({"shoulder_pan": math.radians(40),
                              "shoulder_lift": math.radians(45)}, start=q0)
        joint_t += time.perf_counter() - t
    return line_t / repeat, joint_t / repeat, steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args()
    cfg = config.load(ROOT / "config" / "so101.toml")
    bare = dataclasses.replace(cfg, workspace=None)
    rows = []
    for name, c in (("with [workspace]", cfg), ("without", bare)):
        with Arm(c, make_bus(c, simulate=True)) as arm:
            line, joint, steps = plans(arm, args.repeat)
        rows.append((name, line, joint, steps))
    pts = workspace_points(cfg, Arm(cfg, make_bus(cfg, simulate=True)).kinematics,
                           np.zeros((1, 5)))
    print(f"SO-101, {pts.xyz.shape[1]} checked points per sample; mean of {args.repeat} plans")
    print(f"{'':18} {'line move':>12} {'joint move':>12}")
    for name, line, joint, steps in rows:
        print(f"{name:18} {line * 1e3:9.2f} ms {joint * 1e3:9.2f} ms   ({steps} samples, line)")


if __name__ == "__main__":
    main()
