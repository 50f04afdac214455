"""``armctl ik`` and ``armctl fk``: compute only; no port is opened and nothing moves."""

from __future__ import annotations

import math

import typer

from armctl.cli.app import NUMERIC_ARGS, app, choice, emit, state, user_errors


@app.command("ik", context_settings=NUMERIC_ARGS)
@user_errors
def ik_cmd(
    ctx: typer.Context,
    x: float = typer.Argument(..., help="Target x, mm."),
    y: float = typer.Argument(..., help="Target y, mm (for a yaw arm: sideways)."),
    z: float | None = typer.Option(None, "--z", help="Target height z, mm (yaw arms)."),
    pitch: float | None = typer.Option(None, "--pitch", help="Tool pitch, deg (absolute angle "
                                       "of the last segment)."),
    elbow: str = typer.Option("nearest", "--elbow", help="up, down or nearest (to the rest "
                              "pose, where move-to-xy from a fresh arm would go)."),
) -> None:
    """Joint angles (deg) and servo ticks that put the tip at X Y [--z Z] mm. Nothing moves."""
    import numpy as np

    from armctl.choices import ELBOWS
    from armctl.cli.common import load_config, target_mm
    from armctl.plan.model import (
        build_kinematics,
        joint_map,
        kinematic_joint_names,
        workspace_problem,
    )
    from armctl.plan.planner import name_the_joint

    st = state(ctx)
    elbow_choice = choice(elbow, ELBOWS, "--elbow")
    cfg = load_config(st)
    kin = build_kinematics(cfg)
    target = target_mm(cfg, x, y, z)
    p = np.array(target) / 1000.0
    from armctl.errors import JointLimitError, UnreachableError

    if not np.all(np.isfinite(p)):
        raise UnreachableError("target is not a finite number")
    names = kinematic_joint_names(cfg)
    # "nearest" is nearest the rest pose, where a fresh arm starts: what move-to-xy would do
    rest = np.array([cfg.motion.rest_pose.get(n, 0.0) for n in names])
    try:
        q = kin.ik(p, rest, pitch=None if pitch is None else math.radians(pitch),
                   elbow=elbow_choice)
    except JointLimitError as exc:
        raise name_the_joint(exc, names) from None
    jm = joint_map([cfg.joint(n) for n in names])
    ticks = jm.to_ticks(q)
    tip = kin.fk(q) * 1000.0
    problem = workspace_problem(cfg, kin, q)
    data = {
        "target_mm": target,
        "joints": {n: {"deg": math.degrees(a), "ticks": int(t)}
                   for n, a, t in zip(names, q, ticks, strict=True)},
        "tip_mm": [round(float(v), 4) for v in tip],
        "in_workspace": problem is None,
        "workspace_problem": problem,
    }
    text = "\n".join(
        [f"{n:<14} {math.degrees(a):9.3f} deg  {int(t):5d} ticks"
         for n, a, t in zip(names, q, ticks, strict=True)]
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
    import numpy as np

    from armctl.cli.common import load_config
    from armctl.plan.model import (
        build_kinematics,
        joint_map,
        kinematic_joint_names,
        workspace_problem,
    )

    st = state(ctx)
    cfg = load_config(st)
    names = kinematic_joint_names(cfg)
    if len(angles) != len(names):
        from armctl.errors import UsageError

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
