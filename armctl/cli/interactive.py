"""Interactive jogging: keys pick a joint and step it, with the live angles on one line.

Works on a terminal (cbreak mode, one key at a time, restored on exit) and on a pipe (the same
keys read from stdin), so it can be scripted and tested.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING, TextIO

import typer

from armctl.errors import ArmError

if TYPE_CHECKING:
    from armctl.arm import Arm

HELP = "keys: 1-9 pick joint, +/- (or d/a) step, ]/[ bigger/smaller step, h home, q quit"


@contextlib.contextmanager
def _cbreak(stream: TextIO) -> Iterator[None]:
    if not stream.isatty():
        yield
        return
    import termios
    import tty

    fd = stream.fileno()
    old = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        yield
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, old)


def _status(arm: Arm, current: int, step: float) -> str:
    q = arm.read_vector()
    parts = []
    for i, (n, v) in enumerate(zip(arm.names, q, strict=True)):
        mark = "*" if i == current else " "
        parts.append(f"{i + 1}:{n}{mark}{math.degrees(v):7.1f}")
    return "  ".join(parts) + f"  deg | step {math.degrees(step):.1f}"


def jog_interactive(arm: Arm, joint: str, step: float, stream: TextIO | None = None) -> None:
    inp = stream or sys.stdin
    current = arm.joints.index(joint)
    typer.echo(HELP, err=True)
    with _cbreak(inp):
        typer.echo(_status(arm, current, step))
        while True:
            key = inp.read(1)
            if key in ("", "q", "\x1b", "\x04"):
                break
            if key in "\r\n ":
                continue
            try:
                if key.isdigit() and 1 <= int(key) <= len(arm.names):
                    current = int(key) - 1
                elif key in "+=d":
                    arm.jog(arm.names[current], step)
                elif key in "-_a":
                    arm.jog(arm.names[current], -step)
                elif key == "]":
                    step = min(step * 2, math.radians(45))
                elif key == "[":
                    step = max(step / 2, math.radians(0.1))
                elif key == "h":
                    arm.home()
                else:
                    typer.echo(HELP, err=True)
                    continue
            except ArmError as exc:  # a refused step is reported, the session goes on
                typer.echo(f"refused: {exc}", err=True)
            typer.echo(_status(arm, current, step))
