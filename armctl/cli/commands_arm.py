"""The moving commands: ``move-to-xy``, ``jog``, ``home``, ``gripper``.

Each one plans and checks the whole move before the port sees a goal, prints the plan, then
moves (progress on a terminal). With ``--dry-run`` the plan is made from where the real arm is
(read through a read-only bus when there is a port) and runs against the simulated bus.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import typer

from armctl.arm.grasp import check_force, release
from armctl.bounds import JOG_STEP_DEG
from armctl.choices import ELBOWS, PATHS
from armctl.cli.app import (
    NUMERIC_ARGS,
    State,
    app,
    choice,
    emit,
    positive,
    state,
    user_errors,
)
from armctl.cli.checks import plot_file
from armctl.cli.common import MoveProgress, make_arm, plan_report, target_mm
from armctl.cli.grasp_report import grasp_report, load_report
from armctl.cli.interactive import check_step, jog_interactive
from armctl.cli.jog_cartesian import jog_cartesian
from armctl.cli.move_options import (
    ASSIGNMENTS_ARG,
    DURATION_OPTION,
    ELBOW_OPTION,
    HOW_ARG,
    PATH_OPTION,
    PITCH_OPTION,
    SPEED_OPTION,
    X_ARG,
    Y_ARG,
    Z_OPTION,
    parse_assignments,
    parse_opening,
)
from armctl.cli.plot import plot_plan
from armctl.errors import ConfigError, UsageError
from armctl.plan.model import workspace_problem

if TYPE_CHECKING:
    from armctl.arm.core import Arm, MoveResult, Plan


def _run(st: State, arm: Arm, plan: Plan, plot: Path | None) -> None:
    """Show the plan, then move. The plan (posture, duration, final angles) is printed before
    the first goal is written, so an interrupted or failed move still shows what was planned
    (with ``--json`` it goes to stderr, keeping stdout one JSON object); on a terminal a progress
    bar runs on stderr while the arm moves."""

    data, text = plan_report(plan, arm)
    if arm.physics is not None:
        extra, lines = load_report(arm, plan)
        data["peak_load"] = extra
        text += "\n" + lines
    if plot is not None:
        plot_plan(arm, plan, plot)
        data["plot"] = str(plot)
        text += f"\n  plot written to {plot}"
    typer.echo(text, err=st.json)
    with MoveProgress.for_terminal(arm, plan):
        result: MoveResult = arm.execute(plan)
    final_tip = arm.tip(result.final)
    data["arrived"] = result.arrived
    data["final_deg"] = {n: round(math.degrees(v), 3)
                         for n, v in zip(arm.names, result.final, strict=True)}
    data["final_tip_mm"] = [round(v * 1000, 3) for v in final_tip]
    off = _off_the_plan(arm, plan, result) if result.arrived else None
    if off is not None:
        data["tip_off_mm"] = round(off[0], 3)
    emit(st, data, lambda: f"{'arrived' if result.arrived else 'stopped'}: tip at "
                   f"({', '.join(f'{v * 1000:.1f}' for v in final_tip)}) mm"
                   + (" (simulated)" if arm.simulated else "")
                   + (f"\n  note: {off[1]}" if off is not None else ""))


#: how far (mm) an arrived tip may be from the planned one before the result says so: the
#: joints' arrival tolerance (motion.arrival_tolerance_deg) allows a few tenths of a mm at the tip
TIP_OFF_MM = 2.0


def _off_the_plan(arm: Arm, plan: Plan, result: MoveResult) -> tuple[float, str] | None:
    """An arrival more than ``TIP_OFF_MM`` from the planned tip, and why: every joint counted
    as arrived, so it is the small shortfalls adding up along the links, which is what a load
    does (sag: a position-controlled servo holds a torque only with a position error)."""

    planned = np.asarray(arm.tip(plan.goal), dtype=float)
    final = np.asarray(arm.tip(result.final), dtype=float)
    dist = float(np.linalg.norm(final - planned)) * 1000
    if dist <= TIP_OFF_MM:
        return None
    dz = (final[-1] - planned[-1]) * 1000 if len(planned) == 3 else None
    short = max(zip(arm.names, np.degrees(np.asarray(result.final) - plan.goal), strict=True),
                key=lambda nv: abs(nv[1]))
    where = f" ({abs(dz):.1f} mm {'below' if dz < 0 else 'above'})" if dz is not None else ""
    return dist, (f"the tip arrived {dist:.1f} mm from the planned one{where}: each joint is "
                  f"within its arrival tolerance, but the shortfalls add up along the links "
                  f"(most: {short[0]} {short[1]:+.2f} deg); under load a servo sags short of "
                  "its goal (it holds a torque only with a position error)")


@app.command("move-to-xy", context_settings=NUMERIC_ARGS)
@user_errors
def move_to_xy(
    ctx: typer.Context,
    x: float = X_ARG,
    y: float = Y_ARG,
    z: float | None = Z_OPTION,
    pitch: float | None = PITCH_OPTION,
    elbow: str = ELBOW_OPTION,
    speed: float | None = SPEED_OPTION,
    duration: float | None = DURATION_OPTION,
    path: str = PATH_OPTION,
    plot: Path | None = typer.Option(None, "--plot", help="Draw the pose and path to this "
                                     "PNG file (needs matplotlib: pip install -e '.[plot]').",
                                     callback=plot_file),
) -> None:
    """Move the tip to X Y (mm) along a straight line, within every joint's limits."""
    st = state(ctx)

    elbow_choice = choice(elbow, ELBOWS, "--elbow")
    path_choice = choice(path, PATHS, "--path")
    positive(speed, "--speed", "mm/s")
    positive(duration, "--duration", "seconds")
    with make_arm(st) as arm:
        arm.require_calibrated()  # before planning; nothing written
        target = target_mm(arm.config, x, y, z)
        plan = arm.plan_move_to(
            [v / 1000.0 for v in target],
            pitch=None if pitch is None else math.radians(pitch),
            elbow=elbow_choice,
            path=path_choice,
            speed=None if speed is None else speed / 1000.0,
            duration=duration,
        )
        _run(st, arm, plan, plot)


@app.command("jog", context_settings=NUMERIC_ARGS)
@user_errors
def jog(
    ctx: typer.Context,
    joint: str | None = typer.Argument(None, help="Joint name (see the config)."),
    delta: float | None = typer.Argument(None, help="Degrees to turn it by; leave out for "
                                         "interactive mode."),
    step: float = typer.Option(5.0, "--step", help="Interactive step, deg (positive); with "
                               "--cartesian, mm (and deg of tool pitch)."),
    plot: Path | None = typer.Option(None, "--plot", help="Draw the move to this PNG file.",
                                     callback=plot_file),
    cartesian: bool = typer.Option(False, "--cartesian", help="Interactive: keys move the "
                                   "tip in x, y, z and tool pitch instead of one joint."),
) -> None:
    """Turn one JOINT by DELTA degrees; with no DELTA, step joints interactively by key;
    with --cartesian, step the tip by key."""
    st = state(ctx)

    top = JOG_STEP_DEG.hi  # one key press: the same cap as motion.jog_step_max_deg
    if delta is None and not (math.isfinite(step) and 0 < step <= top):
        unit = "mm (and degrees of tool pitch)" if cartesian else "degrees"
        raise UsageError(f"--step must be a positive number of {unit} up to {top:g}, not {step}")
    if cartesian:
        if joint is not None:
            raise UsageError("jog --cartesian takes no joint", hint="leave the joint out")

        with make_arm(st) as arm:
            arm.require_calibrated()  # the gate, before the stream writes anything
            jog_cartesian(arm, step / 1000.0)
        return
    if joint is None:
        raise UsageError("jog needs a JOINT (or --cartesian)",
                         hint="e.g. armctl jog elbow 10, or armctl jog --cartesian")
    with make_arm(st) as arm:
        arm.require_calibrated()  # before planning; nothing written
        arm.joints.index(joint)
        if delta is None:
            check_step(arm, math.radians(step))  # at most the config's jog_step_max_deg

            jog_interactive(arm, joint, math.radians(step))
            return
        plan = arm.plan_jog(joint, math.radians(delta))
        _run(st, arm, plan, plot)


@app.command("home")
@user_errors
def home(
    ctx: typer.Context,
    plot: Path | None = typer.Option(None, "--plot", help="Draw the move to this PNG file.",
                                     callback=plot_file),
) -> None:
    """Move every joint to the rest pose (motion.rest_pose_deg, else 0 deg) in joint space."""
    st = state(ctx)

    with make_arm(st) as arm:
        arm.require_calibrated()  # before planning; nothing written
        _run(st, arm, arm.plan_home(), plot)


@app.command("gripper", context_settings=NUMERIC_ARGS)
@user_errors
def gripper(
    ctx: typer.Context,
    how: str = HOW_ARG,
    force: float | None = typer.Option(None, "--force", help="close: the holding force, percent "
                                       "of the servo's stall torque (default: the config's "
                                       "[gripper] force_pct)."),
) -> None:
    """Open the gripper, set its opening in percent, or close it on an object: `close` stops at
    contact and holds with a bounded force (--force), never at stall."""
    st = state(ctx)

    frac, grasping = parse_opening(how)
    if force is not None and not grasping:
        raise UsageError("--force applies to `gripper close` only",
                         hint="opening always releases the force limit")
    if force is not None:
        try:
            check_force(force)
        except ConfigError as exc:
            raise UsageError(exc.message, hint=exc.hint, param=exc.params) from None
    with make_arm(st) as arm:
        if arm.config.gripper is None:
            raise UsageError(f"arm {arm.config.name!r} has no gripper joint",
                             hint="its joints: " + ", ".join(arm.names))
        arm.require_calibrated()  # before planning or grasping; nothing written
        if grasping:
            data, text = grasp_report(arm, arm.grasp(force))
            emit(st, data, text)
            return
        plan = arm.plan_gripper(frac)

        release(arm)  # a grasp's force limit (still set from an earlier run) is lifted first
        _run(st, arm, plan, None)


@app.command("pose")
@user_errors
def pose(ctx: typer.Context) -> None:
    """Where the arm is: each joint's angle (deg) read from the servos, and the tip (mm)."""
    st = state(ctx)

    with make_arm(st) as arm:
        q = arm.read_vector()
        tip = arm.tip(q)
    # where the arm rests now, against the [workspace]: a pose outside it (put there by hand,
    # or before the floor was configured) can only be moved back in
    problem = workspace_problem(arm.config, arm.kinematics, arm.chain_angles(q))
    joints = {n: round(math.degrees(v), 3) for n, v in zip(arm.names, q, strict=True)}
    data = {"arm": arm.config.name, "simulated": arm.simulated, "joints_deg": joints,
            "tip_mm": [round(v * 1000, 3) for v in tip],
            "in_workspace": problem is None, "workspace_problem": problem}
    lines = [f"  {n:<14} {v:8.2f} deg" for n, v in joints.items()]
    lines.append(f"tip at ({', '.join(f'{v * 1000:.1f}' for v in tip)}) mm")
    if problem:
        lines.append(f"OUTSIDE THE WORKSPACE: {problem}; a move may take it out, never deeper")
    emit(st, data, "\n".join(lines))


@app.command("move-joints", context_settings=NUMERIC_ARGS)
@user_errors
def move_joints(
    ctx: typer.Context,
    assignments: list[str] = ASSIGNMENTS_ARG,
    duration: float | None = DURATION_OPTION,
    plot: Path | None = typer.Option(None, "--plot", help="Draw the move to this PNG file.",
                                     callback=plot_file),
) -> None:
    """Move joints to absolute angles (deg) together, in joint space, within their limits."""
    st = state(ctx)
    positive(duration, "--duration", "seconds")
    targets = parse_assignments(assignments)

    with make_arm(st) as arm:
        arm.require_calibrated()  # before planning; nothing written
        for name in targets:
            arm.joints.index(name)
        _run(st, arm, arm.plan_move_joints(targets, duration=duration), plot)
