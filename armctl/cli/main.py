"""Entry point: install the signal handlers, then run the app with its commands listed, each
imported and built when it runs (``armctl.cli.lazy``).

The handlers go first (``main``): importing the command modules (typer, click, rich and every
``commands_*`` module) takes 0.1-0.4 s, and a SIGTERM in that window used to find Python's
default action and kill the process by the signal (exit 143) instead of stopping it as Ctrl-C
does (exit 130, the README's table). So this module imports only ``armctl.interrupts`` (the
standard library's signal and threading) at its top; ``app`` (for the tests and scripts that
run the Typer app in-process) is built when first asked for.
What is left before the handlers is the interpreter's own start-up (``site``), which no code
of armctl's runs in.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from armctl import interrupts

# lazy imports: signal handlers first, then typer and the commands (+110 ms: docs/benchmarks.md)

if TYPE_CHECKING:
    import typer


def _app() -> typer.Typer:
    """The Typer app with every command group registered (each module registers its own)."""
    from armctl.cli import (  # noqa: F401
        commands_arm,
        commands_bus,
        commands_calibrate,
        commands_dataset,
        commands_doctor,
        commands_init,
        commands_kinematics,
        commands_remote,
        commands_replay,
        commands_servo,
        commands_teleop,
        commands_view,
    )
    from armctl.cli.app import app

    return app


def __getattr__(name: str) -> Any:
    """``from armctl.cli.main import app``: the app, its commands registered."""
    if name == "app":
        return _app()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def main() -> None:
    # first of all: SIGTERM and SIGHUP stop armctl like Ctrl-C (hold, exit policy, torque as
    # found), and a second signal cannot cut that clean-up short (armctl.interrupts); from
    # here a signal during the imports below is a Ctrl-C too
    interrupts.install()
    try:  # the imports too: a signal while typer loads is a Ctrl-C (exit 130)
        from armctl.cli.app import app
        from armctl.cli.lazy import lazy_group
        from armctl.cli.listing import COMMANDS

        # the commands as listed: only the one that runs is imported and built (armctl.cli.lazy)
        lazy_group(app, COMMANDS)()
    except KeyboardInterrupt as exc:  # one that landed outside every command's own handling
        interrupts.early_stop(exc)
        raise SystemExit(130) from None
    finally:
        interrupts.exiting()


if __name__ == "__main__":
    main()
