"""Serving a page (``armctl view``, ``armctl --remote 'lab/*' view``): say its token, hand the
browser its address through a private file, and serve until Ctrl-C. Its own module so that the
commands serving a page share it without importing each other (each command module registers
its commands when imported, and that order is the order ``armctl --help`` lists them in)."""

from __future__ import annotations

import threading
import webbrowser
from typing import TYPE_CHECKING

import typer

from armctl.telemetry import TelemetryError
from armctl.view.opener import remove_opener, write_opener

if TYPE_CHECKING:
    from armctl.view.row_page import RowServer
    from armctl.view.server import ViewServer


def say_token(server: ViewServer | RowServer) -> None:
    where = "on loopback" if server.loopback else "ON THE NETWORK"
    typer.echo(f"armctl: serving {where}; token {server.token}: the URL above carries it; a page "
               "opened without it is read only until the token is typed into its Token field")


def serve_page(url: str, no_browser: bool) -> None:
    """Open the page (unless ``no_browser``) and serve until Ctrl-C.

    The browser gets a 0600 ``file://`` page that sends it on to ``url``, never ``url`` itself:
    a command line is readable by every local user (``armctl.view.opener``)."""

    opener = None
    try:
        if not no_browser:
            try:
                opener = write_opener(url)
            except (OSError, TelemetryError) as exc:
                typer.echo(f"armctl: not opening a browser (no private file to hand it the token "
                           f"in: {exc}); open the URL above yourself", err=True)
            else:
                webbrowser.open(opener.as_uri())
        threading.Event().wait()
    finally:
        remove_opener(opener)
