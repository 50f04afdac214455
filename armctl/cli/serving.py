"""Serving a page (``armctl view``, ``armctl --remote 'lab/*' view``): say its token, hand the
browser its address through a private file, and serve until Ctrl-C; and the row of served arms
(``view_row``). Its own module so that the
commands serving a page share it without importing each other (each command module registers
its commands when imported, and that order is the order ``armctl --help`` lists them in)."""

from __future__ import annotations

import threading
import webbrowser
from typing import TYPE_CHECKING

import typer

from armctl.arm.connect import assumed_start
from armctl.arm.core import Arm
from armctl.cli.app import State
from armctl.cli.common import load_config
from armctl.clock import RealClock
from armctl.errors import ConfigError
from armctl.remote import require_remote
from armctl.remote.net import endpoints_from_env, open_session
from armctl.telemetry import TelemetryError
from armctl.view import require_viser
from armctl.view.opener import remove_opener, write_opener
from armctl.view.row import ServedRow
from armctl.view.row_page import RowServer

if TYPE_CHECKING:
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


def view_row(st: State, pattern: str, *, host: str, http_port: int, no_browser: bool) -> None:
    """``armctl --remote 'lab/*' view``: the served arms matching ``pattern``, side by side on
    one page, each drawn with ``--config`` (``armctl.view.row``)."""

    if not 0 <= http_port <= 65535:
        raise ConfigError(f"--http-port must be 0..65535, not {http_port}")
    require_viser()
    require_remote()
    cfg = load_config(st)
    eps = None if st.zenoh_config else endpoints_from_env()

    def make_arm() -> Arm:  # the drawing's arm: never opened, no port read
        return Arm.from_config(cfg, dry_run=True, start=assumed_start(cfg), clock=RealClock())

    zsession = open_session(connect=eps, config_file=st.zenoh_config)
    try:
        row = ServedRow(zsession, pattern, make_arm,
                        where=", ".join(eps or []) or "the endpoints of the Zenoh config")
        row.start()
        try:
            server = RowServer(row, host=host, port=http_port)
            try:
                typer.echo(f"armctl: view of {len(row.members)} served arms matching {pattern} "
                           f"at {server.url} (read-only; Stop acts on the chosen arm)")
                say_token(server)
                typer.echo("armctl: Ctrl-C to stop serving (the served arms are not touched)")
                serve_page(server.url, no_browser)
            finally:
                server.close()
        finally:
            row.close()
    finally:
        zsession.close()
