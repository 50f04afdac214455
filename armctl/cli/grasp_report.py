"""What the physical commands say: ``gripper close`` (caught or not, the opening at contact,
the force) and a ``--physics`` dry run's peak loads (warned on stderr before the move runs)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import typer

# lazy imports: `armctl --help` must not import numpy (+100 ms measured, docs/benchmarks.md)

if TYPE_CHECKING:
    from armctl.arm.core import Arm, Plan
    from armctl.arm.grasp import GraspResult


def load_report(arm: Arm, plan: Plan) -> tuple[dict[str, Any], str]:
    from armctl.physics.predict import describe, predict_loads

    peaks = predict_loads(arm.config, plan, supply_v=arm.physics.supply_v)
    lines, warnings = describe(peaks)
    for w in warnings:
        typer.echo(f"armctl: warning: {w}", err=True)
    data = {p.name: {"peak_pct": round(p.peak_pct, 1), "at_s": round(p.at_s, 3),
                     "torque_nm": round(p.torque_nm, 3), "beyond_stall": p.beyond,
                     "speed_deg_s": round(math.degrees(p.speed_rad_s), 1),
                     "speed_pct": round(p.speed_pct, 1)}
            for p in peaks}
    return data, "\n".join(lines)


def grasp_report(arm: Arm, r: GraspResult) -> tuple[dict[str, Any], str]:
    data: dict[str, Any] = {
        "arm": arm.config.name,
        "simulated": arm.simulated,
        "caught": r.caught,
        "opening_pct": round(100 * r.opening, 1),
        "angle_deg": round(math.degrees(r.angle), 2),
        "force_pct": r.force_pct,
        "load_pct": None if r.load_pct is None else round(r.load_pct, 1),
        "limit_register": r.limit,
    }
    sim = " (simulated)" if arm.simulated else ""
    load = "" if r.load_pct is None else f" (load {r.load_pct:.0f} %)"
    if r.caught:
        text = (f"caught: contact at {100 * r.opening:.0f} % open "
                f"({math.degrees(r.angle):.1f} deg); holding at {r.force_pct:g} % of stall "
                f"torque{load}{sim}")
    else:
        text = (f"nothing caught: closed to {100 * r.opening:.0f} % open at "
                f"{r.force_pct:g} % force{load}{sim}")
    return data, text
