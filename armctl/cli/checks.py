"""Option callbacks that check a value where the command line is parsed.

Each option that takes a number names its kind in ``armctl.bounds`` (the same ranges the config
loader uses), and a value outside it is refused while click parses the command line, before any
command body runs, any config is read or any bus exists: one line, exit code 2 (usage). Output
files (``--plot``) are checked the same way, so a typo in a directory is not found only after
the move has been planned.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, TypeVar

import typer

from armctl.bounds import Bound
from armctl.bus.defaults import DYNAMIXEL_PROTOCOLS

N = TypeVar("N", int, float)


class OptionValueError(typer.BadParameter):
    """A number out of its range on the command line: ``armctl: error: ...``, exit code 2.

    A click usage error (typer's ``BadParameter``), so click's own handling (exit code 2,
    ``standalone_mode``) applies; only the printing is ours: one line, like every other armctl
    error, instead of click's usage block.
    """

    exit_code = 2

    def __init__(self, message: str, hint: str = "") -> None:
        super().__init__(message + (f"; {hint}" if hint else ""))

    def show(self, file: IO[Any] | None = None) -> None:
        typer.echo(f"armctl: error: {self.message}", err=True)


def bounded(option: str, bound: Bound, hint: str = "") -> Callable[[N | None], N | None]:
    """A typer ``callback=`` refusing values of ``option`` outside ``bound``."""

    def check(value: N | None) -> N | None:
        if value is None:
            return None
        problem = bound.problem(value)
        if problem:
            raise OptionValueError(f"{option} {problem}", hint)
        return value

    return check


def protocol(value: float | None) -> float | None:
    """``--protocol``: Dynamixel speaks 1.0 or 2.0, nothing else."""

    if value is None or value in DYNAMIXEL_PROTOCOLS:
        return value
    raise OptionValueError(f"--protocol must be 1.0 or 2.0, not {value:g}")


#: what matplotlib can write, by file suffix (no suffix: PNG)
PLOT_FORMATS = ("png", "pdf", "svg", "svgz", "jpg", "jpeg", "tif", "tiff", "webp", "eps", "ps")


def output_file(value: Path, what: str = "", example: str = "take1.csv") -> Path:
    """A file to be written: not a directory, in a directory that exists (refused while the
    command line is parsed, exit 2, before any arm is opened). ``what`` prefixes the message
    (``--plot: ``), ``example`` is the hint's file name."""
    parent = value.parent if str(value.parent) else Path(".")
    if not parent.is_dir():
        raise OptionValueError(f"{what}the directory {parent} does not exist",
                               hint="create it first, or give another path")
    if value.is_dir():
        raise OptionValueError(f"{what}{value} is a directory",
                               hint=f"give a file name, e.g. {example}")
    return value


def plot_file(value: Path | None) -> Path | None:
    """``--plot FILE``: a file (not a directory) in a directory that exists, of a format
    matplotlib writes."""
    if value is None:
        return None
    output_file(value, "--plot: ", "--plot plan.png")
    suffix = value.suffix.lower().lstrip(".")
    if suffix and suffix not in PLOT_FORMATS:
        raise OptionValueError(f"--plot: cannot draw a .{suffix} file",
                               hint=f"use one of .{', .'.join(PLOT_FORMATS[:4])}")
    return value


__all__ = ["PLOT_FORMATS", "OptionValueError", "bounded", "plot_file", "protocol"]
