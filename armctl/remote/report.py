"""What a served arm tells its clients about itself and about a plan, as JSON-ready data.

Kept apart from the server's loop: these are pure descriptions (no bus, no state), and what the
client prints of a plan is built from ``plan_data`` as ``armctl.cli.common.plan_report`` builds it
locally (the same fields: path, steps, duration, each joint's start and goal, the tip).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from armctl.remote import protocol as p

if TYPE_CHECKING:
    from armctl.arm.core import Arm, Plan


def info(arm: Arm, name: str, *, hold_after: float, lease_ttl: float,
         period: float) -> dict[str, Any]:
    """The served arm's description (``NAME/info``): names, ranges, rates, bounds."""
    cfg = arm.config
    grip = cfg.gripper
    return {
        "protocol": p.PROTOCOL, "name": name, "arm": cfg.name, "kind": cfg.kind,
        # where the geometry comes from: the arm's URDF (its file name), else the config's segments
        "geometry": cfg.geometry.urdf.name if cfg.geometry is not None else "segments",
        "names": list(arm.names), "dims": arm.dims, "simulated": arm.simulated,
        "needs_calibration": cfg.needs_calibration,
        "ranges_deg": {n: [math.degrees(lo), math.degrees(hi)] for n, lo, hi in
                       zip(arm.names, arm.joints.lower, arm.joints.upper, strict=True)},
        "control_hz": 1.0 / period, "hold_after_s": hold_after, "lease_ttl_s": lease_ttl,
        "gripper": None if grip is None else grip.name,
    }


def plan_data(arm: Arm, plan: Plan) -> dict[str, Any]:
    """A plan as the CLI reports it (before the move) and the client prints it."""
    data: dict[str, Any] = {
        "arm": arm.config.name, "simulated": arm.simulated, "path": plan.kind,
        "duration_s": round(float(plan.path.duration), 4), "steps": plan.path.steps - 1,
        "joints": {n: {"start_deg": round(math.degrees(a0), 3),
                       "goal_deg": round(math.degrees(a), 3), "goal_ticks": int(t),
                       "servo_id": sid}
                   for n, a0, a, t, sid in zip(plan.names, plan.start, plan.goal,
                                               plan.ticks[-1], plan.ids, strict=True)},
        "tip_mm": [round(float(v) * 1000, 3) for v in arm.tip(plan.goal)],
        "notes": list(plan.notes),
    }
    if plan.target is not None:
        data["target_mm"] = [round(float(v) * 1000, 3) for v in plan.target]
    return data
