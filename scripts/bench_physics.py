"""The physical simulation's speed: MuJoCo steps of each shipped arm's generated model; the same
SO-101 moves (and dry-run predictions) on the kinematic simulator and on the physical one, wall
time per simulated second; and a simulated ten-minute grasp hold on the SO-101 (which the world
fast-forwards while at rest).

    python scripts/bench_physics.py [--steps 20000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from armctl.config.loader import ArmConfig

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    import mujoco

    from armctl.arm.core import Arm
    from armctl.config.loader import load
    from armctl.physics.mjcf import SceneOptions, build_mjcf
    from armctl.physics.world import attach

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    for name in ("so101", "koch", "planar-2link", "planar-3link"):
        cfg = load(ROOT / "config" / f"{name}.toml")
        model = mujoco.MjModel.from_xml_string(build_mjcf(cfg, SceneOptions(object_mm=30)))
        data = mujoco.MjData(model)
        t0 = time.perf_counter()
        mujoco.mj_step(model, data, nstep=args.steps)
        us = 1e6 * (time.perf_counter() - t0) / args.steps
        print(f"{name:<13} {model.nv} dof: {us:6.1f} us per {model.opt.timestep * 1e3:g} ms step"
              f" ({model.opt.timestep * 1e6 / us:5.0f}x real time)")
    cfg = load(ROOT / "config" / "so101.toml")
    moves(cfg, args.repeat)
    arm = Arm.from_config(cfg, dry_run=True)
    attach(cfg, arm.bus, options=SceneOptions(object_mm=30))
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.grasp(force=30)
        t0 = time.perf_counter()
        arm.clock.sleep(600)
        arm.bus.read_status(6)
        print(f"ten-minute simulated grasp hold: {time.perf_counter() - t0:.3f} s")


def moves(cfg: ArmConfig, repeat: int) -> None:
    """Three SO-101 joint moves there and back (about 8 simulated seconds), kinematic against
    physical, each the median of ``repeat`` runs; plus one dry-run load prediction."""
    import math
    import statistics

    from armctl.arm.core import Arm
    from armctl.physics.predict import predict_loads
    from armctl.physics.world import attach

    targets = [{"shoulder_lift": math.radians(30), "elbow_flex": math.radians(-30)},
               {"shoulder_pan": math.radians(40), "wrist_flex": math.radians(20)},
               {"shoulder_pan": 0.0, "shoulder_lift": 0.0, "elbow_flex": 0.0, "wrist_flex": 0.0}]
    result: dict[str, tuple[float, float]] = {}
    for kind in ("kinematic", "physical"):
        walls, sims = [], []
        for _ in range(repeat):
            arm = Arm.from_config(cfg, dry_run=True)
            if kind == "physical":
                attach(cfg, arm.bus)
            with arm:
                arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
                s0, t0 = arm.clock.now(), time.perf_counter()
                for target in targets:
                    arm.move_joints(target)
                walls.append(time.perf_counter() - t0)
                sims.append(arm.clock.now() - s0)
        result[kind] = (statistics.median(walls), statistics.median(sims))
        wall, sim = result[kind]
        print(f"{kind:<9} moves: {wall * 1e3:7.1f} ms wall for {sim:.2f} s simulated "
              f"({wall / sim * 1e3:5.1f} ms per simulated s)")
    ratio = result["physical"][0] / result["kinematic"][0]
    print(f"physical / kinematic: {ratio:.2f}x wall time for the same moves")
    with Arm.from_config(cfg, dry_run=True) as arm:
        plan = arm.plan_move_joints(targets[0])
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            predict_loads(cfg, plan)
            times.append(time.perf_counter() - t0)
        print(f"dry-run load prediction ({len(plan.path.times)} samples): "
              f"{statistics.median(times) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
