"""Entry point: import the command modules (cheap: they import only typer) and run the app."""

from __future__ import annotations

from armctl.cli import (  # noqa: F401  (each module registers its commands)
    commands_arm,
    commands_bus,
    commands_calibrate,
    commands_doctor,
    commands_kinematics,
    commands_remote,
    commands_replay,
    commands_servo,
    commands_teleop,
    commands_view,
)
from armctl.cli.app import app


def main() -> None:
    from armctl import interrupts

    # SIGTERM and SIGHUP stop armctl like Ctrl-C (hold, exit policy, torque as found), and a
    # second signal cannot cut that clean-up short (armctl.interrupts)
    interrupts.install()
    try:
        app()
    except KeyboardInterrupt:  # one that landed outside every command's own handling
        raise SystemExit(130) from None
    finally:
        interrupts.exiting()


if __name__ == "__main__":
    main()
