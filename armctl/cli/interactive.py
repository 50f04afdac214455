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

from armctl.errors import ArmError, ConfigError, JointLimitError

# lazy imports: termios and tty exist on POSIX only (imported past the isatty check)

if TYPE_CHECKING:
    from armctl.arm.core import Arm

HELP = ("keys: 1-9 pick joint, +/- (or d/a) step, ]/[ bigger/smaller step, h home (asks y), "
        "q quit")


#: keys that end an interactive session (besides the end of input)
QUIT_KEYS = ("q", "\x1b", "\x04")


@contextlib.contextmanager
def cbreak(stream: TextIO) -> Iterator[None]:
    """Keys arrive one by one, without Enter (on a terminal; piped input as it comes)."""
    if not stream.isatty():
        yield
        return
    import termios  # POSIX only: here, past the isatty check
    import tty

    fd = stream.fileno()
    old = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        yield
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, old)


def key_presses(stream: TextIO) -> Iterator[str]:
    """The keys pressed, one at a time, until q, Esc, Ctrl-D or the end of input; Enter and
    space are skipped."""
    while True:
        key = stream.read(1)
        if key == "" or key in QUIT_KEYS:
            return
        if key in "\r\n ":
            continue
        yield key


def _status(arm: Arm, current: int, step: float) -> str:
    q = arm.read_vector()
    parts = []
    for i, (n, v) in enumerate(zip(arm.names, q, strict=True)):
        mark = "*" if i == current else " "
        parts.append(f"{i + 1}:{n}{mark}{math.degrees(v):7.1f}")
    return "  ".join(parts) + f"  deg | step {math.degrees(step):.1f}"


def check_step(arm: Arm, step: float) -> None:
    """One key press moves a joint by ``step``: never more than the config's cap."""
    cap = arm.config.motion.jog_step_max
    if not (math.isfinite(step) and 0 < step <= cap + 1e-12):
        raise ConfigError(
            f"--step must be a positive number of degrees up to {math.degrees(cap):g} "
            f"(this arm's motion.jog_step_max_deg), not {math.degrees(step):g}",
            hint="give a smaller --step, or raise jog_step_max_deg in the config",
        )


def _confirm_home(inp: TextIO) -> bool:
    """``h`` moves every joint at once, possibly far: it asks first (one more key)."""
    typer.echo("home: move every joint to the rest pose? press y to go, any other key cancels",
               err=True)
    while True:
        key = inp.read(1)
        if key not in ("\r", "\n", " "):
            break
    if key in ("y", "Y"):
        return True
    typer.echo("home cancelled", err=True)
    return False


# A jog steps from the previous goal (so steps add up exactly) when the servo settled within the
# arrival tolerance of it; the few ticks it settled short are allowed on top of the cap, no more.
SETTLE_TICKS = 3.0


def _jog_key(arm: Arm, name: str, delta: float) -> None:
    """One key press: a jog whose move, from where the joint is now, is within the cap (plus
    ``SETTLE_TICKS``); a bigger one is refused, not shortened."""

    plan = arm.plan_jog(name, delta)
    i = arm.names.index(name)
    moved = abs(float(plan.goal[i] - plan.start[i]))
    cap = arm.config.motion.jog_step_max
    if moved > cap + SETTLE_TICKS * float(arm.joints.tick_step()[i]):
        raise JointLimitError(
            f"joint {name!r}: this key press would move it {math.degrees(moved):.2f} deg, more "
            f"than jog_step_max_deg ({math.degrees(cap):g})",
            joint=name,
            hint="press again: the next step starts from where the joint is",
        )
    arm.execute(plan)


def jog_interactive(arm: Arm, joint: str, step: float, stream: TextIO | None = None) -> None:
    """Step joints by key. Each key press moves one joint by at most the config's
    ``jog_step_max_deg`` (``]`` stops there); ``h`` (home) asks before it moves."""
    inp = stream or sys.stdin
    current = arm.joints.index(joint)
    check_step(arm, step)
    cap = arm.config.motion.jog_step_max
    typer.echo(HELP, err=True)
    with cbreak(inp):
        typer.echo(_status(arm, current, step))
        for key in key_presses(inp):
            try:
                if key.isdigit() and 1 <= int(key) <= len(arm.names):
                    current = int(key) - 1
                elif key in "+=d":
                    _jog_key(arm, arm.names[current], step)
                elif key in "-_a":
                    _jog_key(arm, arm.names[current], -step)
                elif key == "]":
                    step = min(step * 2, cap)
                elif key == "[":
                    step = max(step / 2, math.radians(0.1))
                elif key == "h":
                    if _confirm_home(inp):
                        arm.home()
                else:
                    typer.echo(HELP, err=True)
                    continue
            except ArmError as exc:  # a refused step is reported, the session goes on
                typer.echo(f"refused: {exc}", err=True)
            typer.echo(_status(arm, current, step))
