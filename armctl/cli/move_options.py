"""The moving commands' arguments and options, declared once for the local commands
(``armctl.cli.commands_arm``) and their ``--remote`` variants (``armctl.cli.commands_remote``):
``move-to-xy`` (X Y, ``--z``, ``--pitch``, ``--elbow``, ``--speed``, ``--duration``, ``--path``),
``move-joints`` (JOINT=DEG..., ``--duration``) and ``gripper`` (open / close / a percentage).

A served arm is moved with the same words as a local one, so the spellings, defaults, bounds and
help live here, and the parsing of JOINT=DEG and of a gripper opening too: a remote command
refuses what the local one refuses, before anything is sent.
"""

from __future__ import annotations

import math

import typer

from armctl import bounds
from armctl.cli.checks import bounded
from armctl.errors import UsageError

# ------------------------------------------------------------------------------- move-to-xy

X_ARG = typer.Argument(..., help="Target x, mm.")
Y_ARG = typer.Argument(..., help="Target y, mm.")
Z_OPTION = typer.Option(None, "--z", help="Target z (height), mm, for yaw arms.")
PITCH_OPTION = typer.Option(None, "--pitch", help="Tool pitch, deg (absolute).")
ELBOW_OPTION = typer.Option("nearest", "--elbow", help="up, down or nearest.")
SPEED_OPTION = typer.Option(None, "--speed", help="Top tip speed, mm/s.",
                            callback=bounded("--speed", bounds.TIP_SPEED_MM_S))
DURATION_OPTION = typer.Option(None, "--duration", help="Move duration, s.",
                               callback=bounded("--duration", bounds.DURATION_S))
PATH_OPTION = typer.Option("line", "--path", help="line (straight tip line) or joint.")

# ------------------------------------------------------------------------------ move-joints

ASSIGNMENTS_ARG = typer.Argument(..., metavar="JOINT=DEG...",
                                 help="Target angles in degrees, e.g. shoulder=30 elbow=-45; "
                                 "joints not named stay where they are.")


def parse_assignments(items: list[str]) -> dict[str, float]:
    """``["shoulder=30", "elbow=-45"]`` -> joint -> angle (rad). Refuses an item that is not
    JOINT=DEGREES and a joint given twice (which of the two was meant is not a guess to make)."""

    targets: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        try:
            if not sep or not name:
                raise ValueError
            angle = math.radians(float(value))
        except ValueError:
            raise UsageError(f"{item!r} is not JOINT=DEGREES",
                             hint="write e.g. shoulder=30 elbow=-45") from None
        if name in targets:
            raise UsageError(f"joint {name!r} is given twice", hint="give each joint once")
        targets[name] = angle
    return targets


# ---------------------------------------------------------------------------------- gripper

HOW_ARG = typer.Argument(..., help="open, close, or an opening in percent (0..100).")

_WORDS: dict[str, float] = {"open": 1.0, "close": 0.0, "closed": 0.0}


def parse_opening(how: str) -> tuple[float, bool]:
    """A ``gripper`` argument: (the opening, 0 closed .. 1 open; True for a grasp: ``close``)."""

    if how in _WORDS:
        return _WORDS[how], how in ("close", "closed")
    try:
        frac = float(how.rstrip("%")) / 100.0
    except ValueError:
        raise UsageError(f"gripper takes open, close or a percentage, not {how!r}",
                         hint="e.g. armctl gripper open, or armctl gripper 40") from None
    if not 0.0 <= frac <= 1.0:  # NaN too
        raise UsageError(f"a gripper opening is 0..100 %, not {how}",
                         hint="0 is closed, 100 is open")
    return frac, False


__all__ = [
    "ASSIGNMENTS_ARG",
    "DURATION_OPTION",
    "ELBOW_OPTION",
    "HOW_ARG",
    "PATH_OPTION",
    "PITCH_OPTION",
    "SPEED_OPTION",
    "X_ARG",
    "Y_ARG",
    "Z_OPTION",
    "parse_assignments",
    "parse_opening",
]
