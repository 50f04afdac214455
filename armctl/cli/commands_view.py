"""``armctl view``: serve the live page of the arm (needs the ``view`` extra: viser).

The page plans on every slider or target change and moves only on Move, through the arm's own
plan and execute (the CLI's checks); Stop holds. The command owns the port while it runs; if
another armctl command holds it, the view follows that command's telemetry read-only instead
(``armctl.view.follow``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import TYPE_CHECKING

import typer

from armctl import telemetry  # telemetry.zenoh_or_none: found when called (a test hides zenoh)
from armctl.arm.connect import is_simulated
from armctl.calibration.gate import needs_calibrating
from armctl.cli.app import app, state, user_errors
from armctl.cli.common import load_config, make_arm
from armctl.cli.serving import say_token, serve_page
from armctl.clock import RealClock
from armctl.errors import ConfigError, PortBusyError, UnsupportedError
from armctl.telemetry import ZENOH_HINT, TelemetryError
from armctl.view import require_viser, start, start_following
from armctl.view.channel import Follower

if TYPE_CHECKING:
    from armctl.arm.core import Arm
    from armctl.errors import PortBusyError
    from armctl.view.follow import FollowSession


@app.command("view")
@user_errors
def view(
    ctx: typer.Context,
    host: str = typer.Option("127.0.0.1", "--host", help="Address to listen on (\"\" or "
                             "0.0.0.0: every interface). Moving the arm always needs the "
                             "session's token: it is in the URL printed (or type it into the "
                             "page's Token field); only the view's own page may connect."),
    http_port: int = typer.Option(8080, "--http-port", help="TCP port of the page (the next "
                                  "free one is taken if it is busy; 0: any free port)."),
    no_browser: bool = typer.Option(False, "--no-browser", help="Only print the URL."),
    share: bool = typer.Option(False, "--share", help="Simulated arms: also serve the bus on a "
                               "pseudo-terminal, so other armctl commands (--port PATH) move "
                               "the arm the page follows."),
) -> None:
    """Serve a live 3-D view of the arm in the browser: see it, plan by dragging, Move, Stop."""

    st = state(ctx)
    if not 0 <= http_port <= 65535:
        raise ConfigError(f"--http-port must be 0..65535, not {http_port}")

    require_viser()  # before the port is opened: a missing extra changes nothing on the bus

    if share and not is_simulated(load_config(st), st.dry_run):
        raise UnsupportedError(
            "--share works on the simulated bus only: a real port has one owner",
            hint="add --dry-run to share a simulated arm; on a real arm start the other "
            "command first (the view then follows it, read-only), or drive it from the page")

    # real time even on the simulated bus: the page shows the move as it happens
    arm = make_arm(st, clock=RealClock())

    try:
        arm.open()
    except PortBusyError as busy:
        # another process holds the port: follow what it publishes, read-only
        _follow(arm, busy, host=host, http_port=http_port, no_browser=no_browser)
        return
    with _opened(arm):
        if arm.bus.sim is not None:
            # the emulator keeps every packet for tests to read; a view polling for hours must not
            arm.bus.sim.record_trace = False

        session, server = start(arm, host=host, port=http_port, share=share)
        try:
            typer.echo(f"armctl: view of {arm.config.name} at {server.url}")
            say_token(server)
            if server.shared is not None:
                path = server.shared.path
                if arm.config.bus.backend == "sim":
                    how = (f"point a copy of the config with backend = "
                           f"\"{arm.config.bus.family}\" at it: armctl --config COPY --port {path}")
                else:
                    gate = " --allow-uncalibrated" if needs_calibrating(arm.config) else ""
                    how = f"e.g. armctl --config {st.config} --port {path}{gate} home"
                typer.echo(f"armctl: shared bus at {path}; {how}")
            typer.echo("armctl: Ctrl-C to stop serving (the arm holds where it is)")
            serve_page(server.url, no_browser)
        finally:
            server.close()
            session.close()


@contextlib.contextmanager
def _opened(arm: Arm) -> Iterator[Arm]:
    """``with arm:`` for an arm already opened (Arm.__exit__: hold or limp as configured)."""
    try:
        yield arm
    except BaseException as exc:
        arm.__exit__(type(exc), exc, exc.__traceback__)
        raise
    arm.__exit__(None, None, None)


def _follow(arm: Arm, busy: PortBusyError, *, host: str, http_port: int,
            no_browser: bool) -> None:
    """Serve the page of an arm another armctl process holds, from its telemetry."""

    if telemetry.zenoh_or_none() is None:  # the link to the port's holder is Zenoh
        busy.hint = f"following it needs eclipse-zenoh: {ZENOH_HINT}; or stop it to use the view"
        raise busy from None
    follower = Follower(arm.bus.port)
    try:
        follower.read()
    except TelemetryError as exc:
        busy.hint = (f"it publishes no telemetry to follow ({exc.message}): stop it to use "
                     "the view, or run the view first and drive the arm from the page")
        raise busy from None
    session, server = start_following(arm, follower, host=host, port=http_port)
    try:
        typer.echo(f"armctl: view of {arm.config.name} at {server.url}")
        typer.echo(f"armctl: {arm.bus.port} is held by {session.owner}: {_following(session)}")
        say_token(server)
        typer.echo("armctl: Ctrl-C to stop serving (the other process keeps the arm)")
        serve_page(server.url, no_browser)
    finally:
        server.close()
        session.close()


def _following(session: FollowSession) -> str:
    return ("following it read-only (Move is off; Stop asks it to stop as on Ctrl-C)"
            if session.snapshot().stale is None else
            "following it read-only; its telemetry is stale for now")
