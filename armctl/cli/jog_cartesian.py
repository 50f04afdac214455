"""``armctl jog --cartesian``: keys move the tip by a step in x, y, z and tool pitch, through the
streaming API (``Arm.follow``): the same limits as every move, IK continuing from the last
solution in the same posture, and a step that would leave the workspace or a joint's range
refused with the reason on screen (the tip stays where it was).

The joints step toward each new tip target one by one (the stream's ramp), so the tip between
two targets inside the workspace can stray from the straight line; every goal on the way is
checked against the workspace too (``armctl.plan.guard``), and one that would leave it is not
written: the tip stops at the last goal inside, the reason is shown, and the next key steps from
where the tip stopped.

Works on a terminal (one key at a time) and on a pipe (the same keys from stdin), so it can be
scripted and tested.
"""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING, TextIO

import numpy as np
import typer

from armctl.cli.interactive import cbreak, key_presses
from armctl.errors import ArmError, WorkspaceError

if TYPE_CHECKING:
    from armctl.arm.core import Arm

HELP = ("keys: x/X y/Y z/Z move the tip -/+ one step (mm), p/P tool pitch -/+ (deg), "
        "]/[ bigger/smaller step, q quit")


def _pitch_joints(arm: Arm) -> list[int]:
    planar = list(arm.model.planar_idx)
    return planar if len(planar) >= 3 else []


def _status(arm: Arm, tip: np.ndarray, pitch: float | None, step: float) -> str:
    where = ", ".join(f"{v * 1000:.1f}" for v in tip)
    extra = "" if pitch is None else f"  pitch {math.degrees(pitch):.1f} deg"
    return f"tip ({where}) mm{extra} | step {step * 1000:.1f} mm"


def jog_cartesian(arm: Arm, step: float, stream: TextIO | None = None) -> None:
    """``step`` in metres; the pitch step is the same number in degrees."""

    inp = stream or sys.stdin
    axes = "xyz"[: arm.dims]
    pj = _pitch_joints(arm)
    typer.echo(HELP, err=True)
    with arm.follow(thread=False) as f:
        tip = arm.tip(f.q_cmd)
        pitch = arm.model.tool_pitch(f.q_cmd) if pj else None
        with cbreak(inp):
            typer.echo(_status(arm, tip, pitch, step))
            for key in key_presses(inp):
                new_tip, new_pitch = tip.copy(), pitch
                if key.lower() in axes:
                    new_tip[axes.index(key.lower())] += step if key.isupper() else -step
                elif key in "pP" and pitch is not None:
                    new_pitch = pitch + math.radians(step * 1000) * (1 if key == "P" else -1)
                elif key == "]":
                    step = min(step * 2, 0.05)
                    typer.echo(_status(arm, tip, pitch, step))
                    continue
                elif key == "[":
                    step = max(step / 2, 0.0005)
                    typer.echo(_status(arm, tip, pitch, step))
                    continue
                else:
                    typer.echo(HELP, err=True)
                    continue
                try:
                    f.set_tip(new_tip, pitch=new_pitch)
                    f.wait()
                except WorkspaceError as exc:
                    typer.echo(f"refused: {exc}", err=True)
                    if f.workspace_hold is not None:  # stopped on the way: step from there
                        tip = arm.tip(f.q_cmd)
                        pitch = float(np.sum(f.q_cmd[pj])) if pj else None
                        typer.echo(_status(arm, tip, pitch, step))
                    continue
                except ArmError as exc:  # refused: the tip stays, the session goes on
                    typer.echo(f"refused: {exc}", err=True)
                    continue
                tip, pitch = new_tip, new_pitch
                typer.echo(_status(arm, arm.tip(f.q_cmd), pitch, step))
