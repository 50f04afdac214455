"""The torque a planned move needs, joint by joint, before it runs (``--dry-run --physics``).

MuJoCo's inverse dynamics (``mj_inverse``) on every sample of the plan: the positions the plan
streams, with velocities and accelerations taken from its timing, give the torque each joint's
servo must deliver (gravity on links, servos and payload, inertia, the rotors' reflected
inertia). A servo's torque falls with its speed (the torque-speed line, armctl.physics.constants):
moving at ``w`` it gives ``stall * (duty - w / no_load)``, so what a sample needs is the duty
``torque / stall + w / no_load``: a fast move needs more than its torque alone, a braking one
less. That duty, in percent, is the peak reported ("% of stall torque": at rest the two are the
same, and it is the load the simulated servo then reports). Past 100 % the servo cannot follow:
it lags and sags until the load it can hold balances (what the physical simulation then shows).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl.bus.models import model_by_name
from armctl.physics import require_mujoco
from armctl.physics.constants import constants_for
from armctl.physics.mjcf import SceneOptions, build_mjcf

if TYPE_CHECKING:
    from armctl.config.loader import ArmConfig
    from armctl.plan.planner import Plan


@dataclass(frozen=True)
class JointPeak:
    name: str
    peak_pct: float  # the duty needed (torque and speed), % of full output at the supply voltage
    at_s: float  # when, from the start of the move
    torque_nm: float  # signed, at the peak
    warn_pct: float  # the model's load warning threshold
    speed_rad_s: float = 0.0  # the joint's planned speed at the peak (signed)
    torque_pct: float = 0.0  # the torque alone at the peak, % of stall torque (signed)
    back_emf_pct: float = 0.0  # the duty the back-EMF takes at that speed, % (signed)

    @property
    def speed_pct(self) -> float:
        """What the speed adds to the need, % of full output (negative while braking)."""
        return abs(self.torque_pct + self.back_emf_pct) - abs(self.torque_pct)

    @property
    def beyond(self) -> bool:
        return self.peak_pct >= 100.0

    @property
    def near(self) -> bool:
        return self.peak_pct >= self.warn_pct


def predict_loads(cfg: ArmConfig, plan: Plan, supply_v: float | None = None) -> list[JointPeak]:
    """Peak load of every joint along ``plan`` (config order)."""

    mujoco: Any = require_mujoco()
    opts = SceneOptions(payload_kg=cfg.physics.payload_g / 1000.0)  # no object: free motion
    model = mujoco.MjModel.from_xml_string(build_mjcf(cfg, opts))
    data = mujoco.MjData(model)
    times = np.asarray(plan.path.times, dtype=float)
    q = np.asarray(plan.path.angles, dtype=float)
    if len(times) >= 3:
        qd = np.gradient(q, times, axis=0)
        qdd = np.gradient(qd, times, axis=0)
    else:
        qd = np.zeros_like(q)
        qdd = np.zeros_like(q)
    qadr, dadr = [], []
    for name in plan.names:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        qadr.append(int(model.jnt_qposadr[jid]))
        dadr.append(int(model.jnt_dofadr[jid]))
    tau = np.zeros_like(q)
    for k in range(len(times)):
        data.qpos[qadr] = q[k]
        data.qvel[dadr] = qd[k]
        data.qacc[dadr] = qdd[k]
        mujoco.mj_inverse(model, data)
        tau[k] = data.qfrc_inverse[dadr]
    out: list[JointPeak] = []
    for i, name in enumerate(plan.names):
        jc = cfg.joint(name)
        table = model_by_name(jc.model)
        volts = supply_v or cfg.physics.supply_v or _nominal(table)
        consts = constants_for(table, volts)
        stall = consts.stall_at(volts)
        # the duty each sample needs: its torque, plus what the back-EMF takes at its speed
        duty = (tau[:, i] + consts.back_emf_damping * qd[:, i]) / stall
        k = int(np.argmax(np.abs(duty)))
        out.append(JointPeak(
            name=name,
            peak_pct=100.0 * abs(float(duty[k])),
            at_s=float(times[k]),
            torque_nm=float(tau[k, i]),
            warn_pct=float(table.watch.get("load_warn_pct", 80.0)),
            speed_rad_s=float(qd[k, i]),
            torque_pct=100.0 * float(tau[k, i]) / stall,
            back_emf_pct=100.0 * consts.back_emf_damping * float(qd[k, i]) / stall,
        ))
    return out


def _nominal(table: Any) -> float:
    reg = table.registers.get("present_voltage")
    return float(reg.default * reg.scale) if reg is not None else 12.0


def describe(peaks: list[JointPeak]) -> tuple[list[str], list[str]]:
    """(report lines, warning lines) for the CLI."""
    lines = ["peak load (physics, % of stall torque, its speed included):"]
    warnings: list[str] = []
    for p in peaks:
        lines.append(f"  {p.name:<14} {p.peak_pct:6.1f} % at {p.at_s:.2f} s "
                     f"({p.torque_nm:+.2f} N m{_moving(p)})")
        if p.beyond:
            warnings.append(f"the {p.name} cannot carry this move: it would need "
                            f"{p.peak_pct:.0f}% of its stall torque at {p.at_s:.1f} s"
                            f"{_why(p)}")
        elif p.near:
            warnings.append(f"the {p.name} would need {p.peak_pct:.0f}% of its stall torque at "
                            f"{p.at_s:.1f} s{_why(p)} (above its {p.warn_pct:.0f}% warning level)")
    return lines, warnings


def _moving(p: JointPeak) -> str:
    if abs(p.speed_rad_s) < 1e-6:
        return ""
    return f" at {math.degrees(abs(p.speed_rad_s)):.0f} deg/s: {p.speed_pct:+.0f} %"


def _why(p: JointPeak) -> str:
    """What the speed adds, when it matters (a move slower there would need less)."""
    if p.speed_pct < 1.0:
        return ""
    return (f" ({abs(p.torque_pct):.0f}% to carry it, {p.speed_pct:.0f}% more for moving at "
            f"{math.degrees(abs(p.speed_rad_s)):.0f} deg/s)")
