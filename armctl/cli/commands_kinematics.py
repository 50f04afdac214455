"""``armctl ik`` and ``armctl fk``: compute only; no port is opened and nothing moves."""

from __future__ import annotations

import math

import numpy as np
import typer

from armctl.choices import ELBOWS
from armctl.cli.app import NUMERIC_ARGS, app, choice, emit, state, user_errors
from armctl.cli.common import load_config, target_mm
from armctl.errors import UnreachableError, UsageError
from armctl.plan.model import (
    ArmModel,
    build_kinematics,
    joint_map,
    kinematic_joint_names,
    workspace_problem,
)

# lazy imports: `armctl fk` reads a config and computes, no more: the bus stack (+10 ms measured)
# and the planner (+4 ms) only for `armctl ik`


@app.command("ik", context_settings=NUMERIC_ARGS)
@user_errors
def ik_cmd(
    ctx: typer.Context,
    x: float = typer.Argument(..., help="Target x, mm."),
    y: float = typer.Argument(..., help="Target y, mm (for a yaw arm: sideways)."),
    z: float | None = typer.Option(None, "--z", help="Target height z, mm (yaw arms)."),
    pitch: float | None = typer.Option(None, "--pitch", help="Tool pitch, deg (absolute angle "
                                       "of the tool)."),
    elbow: str = typer.Option("nearest", "--elbow", help="up, down or nearest (to the "
                              "present pose, as move-to-xy chooses)."),
    from_rest: bool = typer.Option(False, "--from-rest", help="Nearest the rest pose (where "
                                   "a fresh arm starts) instead of the present pose."),
) -> None:
    """Joint angles (deg) and servo ticks that put the tip at X Y [--z Z] mm: the goal
    move-to-xy would take from the arm's present pose (read read-only with --port; else the
    pose a dry run assumes). Nothing moves."""


    st = state(ctx)
    elbow_choice = choice(elbow, ELBOWS, "--elbow")
    cfg = load_config(st)
    target = target_mm(cfg, x, y, z)
    p = np.array(target) / 1000.0

    if not np.all(np.isfinite(p)):
        raise UnreachableError("target is not a finite number")
    model = ArmModel.from_config(cfg)
    kin = model.kinematics
    names = model.chain_names
    if from_rest:
        start = np.array([model.rest_pose[n] for n in model.names])
        source = "the rest pose"
    else:
        # where move-to-xy starts: the arm's present pose (read-only), else the dry run's
        # assumption; its goal is the solution nearest it, in the same posture choice
        from armctl.arm.connect import dry_run_start  # here: +10 ms measured (fk needs none)

        sp = dry_run_start(cfg, st.port)
        # the angles of the ticks the arm reports (what move-to-xy reads), not the assumed ones
        start = model.joints.to_angles([sp.ticks[i] for i in model.ids])
        source = "the present pose" if sp.source == "port" else f"the {sp.source}"
    from armctl.plan.planner import Planner  # here: +4 ms measured (fk needs none)

    full = Planner(model).solve(p, start, pitch=None if pitch is None else math.radians(pitch),
                                elbow=elbow_choice)
    q = model.chain_angles(full)
    jm = model.joints
    ticks = jm.to_ticks(full)
    tip = kin.fk(q) * 1000.0
    problem = workspace_problem(cfg, kin, q)
    idx = [model.names.index(n) for n in names]
    data = {
        "target_mm": target,
        "from": source,
        "joints": {n: {"deg": math.degrees(full[i]), "ticks": int(ticks[i])}
                   for n, i in zip(names, idx, strict=True)},
        "tip_mm": [round(float(v), 4) for v in tip],
        "in_workspace": problem is None,
        "workspace_problem": problem,
    }
    text = "\n".join(
        [f"from {source}"]
        + [f"{n:<14} {math.degrees(full[i]):9.3f} deg  {int(ticks[i]):5d} ticks"
           for n, i in zip(names, idx, strict=True)]
        + [f"tip           ({', '.join(f'{v:.3f}' for v in tip)}) mm"]
        + ([f"OUTSIDE THE WORKSPACE: {problem}; a move there would be refused"]
           if problem else [])
    )
    emit(st, data, text)


@app.command("fk", context_settings=NUMERIC_ARGS)
@user_errors
def fk_cmd(
    ctx: typer.Context,
    angles: list[float] = typer.Argument(..., help="Joint angles, deg, root to tip (relative)."),
) -> None:
    """Where the tip is (mm) for the given joint ANGLES (deg). Nothing moves."""


    st = state(ctx)
    cfg = load_config(st)
    names = kinematic_joint_names(cfg)
    if len(angles) != len(names):
        raise UsageError(
            f"this arm has {len(names)} kinematic joints ({', '.join(names)}); "
            f"got {len(angles)} angles",
            hint="give one angle in degrees per joint, root to tip",
        )
    q = np.radians(np.array(angles, dtype=float))
    joint_map([cfg.joint(n) for n in names]).check(q)
    kin = build_kinematics(cfg)
    pts = np.atleast_2d(kin.fk(q, all_joints=True)) * 1000.0
    tip = pts[-1]
    problem = workspace_problem(cfg, kin, q)
    data = {"tip_mm": [round(float(v), 4) for v in tip],
            "points_mm": [[round(float(v), 4) for v in p] for p in pts],
            "in_workspace": problem is None,
            "workspace_problem": problem}
    text = f"tip ({', '.join(f'{v:.3f}' for v in tip)}) mm"
    if problem:
        text += f"\nOUTSIDE THE WORKSPACE: {problem}; a move there would be refused"
    emit(st, data, text)
