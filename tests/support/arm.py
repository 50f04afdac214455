"""Shared helpers for the arm tests (independent checks: config + FK + the wire's trace)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from armctl.arm.core import Arm
from armctl.config import loader as config
from armctl.plan.model import build_kinematics, joint_map, kinematic_joint_names

ROOT = Path(__file__).resolve().parents[2]
PLANAR_CONFIGS = [ROOT / "config" / "planar-2link.toml", ROOT / "config" / "planar-3link.toml"]


def goal_writes(arm: Arm) -> list[tuple[float, dict[int, int]]]:
    return list(arm.bus.sim.goal_writes())  # type: ignore[attr-defined]


def torque_writes(arm: Arm) -> list[Any]:
    wire: Any = arm.bus.sim  # type: ignore[attr-defined]
    addr = {m.registers["torque_enable"].address for m in arm.bus.models.values()}
    return [p for p in wire.instructions()
            if p.instruction in ("write", "sync_write", "reg_write") and p.address in addr]


def tip_from_wire(cfg_path: Path, goals: dict[int, int]) -> np.ndarray:
    """Independent check: config + FK only (no planner state)."""
    cfg = config.load(cfg_path)
    names = kinematic_joint_names(cfg)
    jm = joint_map([cfg.joint(n) for n in names])
    q = jm.to_angles([goals[jm.ids[i]] for i in range(len(names))])
    return np.asarray(build_kinematics(cfg).fk(q))


def assert_all_goals_in_range(arm: Arm) -> None:
    cfg = arm.config
    for _, goals in goal_writes(arm):
        for sid, ticks in goals.items():
            j = next(j for j in cfg.joints if j.servo_id == sid)
            jm = joint_map([j])
            angle = float(jm.to_angles([ticks])[0])
            assert j.min_rad - 1e-9 <= angle <= j.max_rad + 1e-9, (j.name, angle)


