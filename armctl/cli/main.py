"""Entry point: import the command modules (cheap: they import only typer) and run the app."""

from __future__ import annotations

from armctl.cli import commands_arm, commands_kinematics  # noqa: F401  (registers commands)
from armctl.cli.app import app


def main() -> None:
    app()


if __name__ == "__main__":
    main()
