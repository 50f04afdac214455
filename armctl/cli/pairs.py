"""Opening a leader and a follower for teleop, recording and datasets: their configs (the demo
pair without any), their buses in the right order (the leader's closed again if the follower's
fails), errors named by role, and the live status line. Shared by ``commands_teleop`` and
``commands_dataset``, so neither command module imports the other."""


from __future__ import annotations

import contextlib
import shutil
import sys
from importlib import resources  # here: +3 ms measured, for the demo arm only
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from armctl.arm.connect import dry_run_start, trace_printer
from armctl.arm.core import Arm
from armctl.bus.discovery import no_port_error
from armctl.cli.app import State
from armctl.cli.common import announce
from armctl.clock import RealClock
from armctl.config import loader as config
from armctl.config.resolve import resolve_config
from armctl.errors import BusError, ConfigError, rephrased

# lazy imports: `armctl --help` must not import numpy (+100 ms measured, docs/benchmarks.md)

if TYPE_CHECKING:
    from armctl.arm.core import Arm
    from armctl.config.loader import ArmConfig
    from armctl.errors import BusError
    from armctl.teleop.loop import Status


def _demo() -> ArmConfig:
    text = resources.files("armctl").joinpath("data/demo-so101.toml").read_text(encoding="utf-8")
    return config.loads(text)


def _configs(st: State, leader: Path | None, follower: Path | None,
             dry: bool) -> tuple[ArmConfig, ArmConfig]:
    if st.port:
        raise ConfigError("--port is ambiguous with two arms",
                          hint="use --leader-port and --follower-port")
    if leader is None and follower is None and dry:
        typer.echo("armctl: teleop dry run with the built-in simulated SO-101 as leader and "
                   "follower; pass --leader/--follower for your arms", err=True)
        return _demo(), _demo()
    if leader is None or follower is None:
        raise ConfigError("teleop needs both --leader LEADER.toml and --follower FOLLOWER.toml",
                          hint="or add --dry-run to see it on the simulated bus")
    out = []
    for option, path in (("--leader", leader), ("--follower", follower)):
        try:
            out.append(resolve_config(path))
        except ConfigError as exc:  # the option that named the file, not --config
            exc.hint = exc.hint.replace("--config", option)
            raise
    return out[0], out[1]


def open_pair(st: State, leader: Path | None, follower: Path | None, leader_port: str | None,
               follower_port: str | None, dry: bool) -> tuple[Arm, Arm]:
    from armctl.teleop.loop import check_calibrated, settings_for

    lcfg, fcfg = _configs(st, leader, follower, dry)
    check_calibrated(lcfg, "leader")  # before any port is opened
    check_calibrated(fcfg, "follower")
    settings_for(lcfg, fcfg)  # the [teleop] table (margin, scales, map) too: a config error
    sub = State(config=None, dry_run=dry, json=st.json, trace=st.trace)
    announce(lcfg, sub)
    announce(fcfg, sub)
    roles = (("leader", lcfg, leader_port), ("follower", fcfg, follower_port))
    for role, cfg, port in roles:  # both, before either port is opened
        if not (dry or cfg.bus.backend == "sim" or port or cfg.bus.port):
            raise no_port_error(
                f"no serial port configured for the {role} arm {cfg.name!r}",
                option=f"--{role}-port",
                extra="set bus.port in its config, or add --dry-run to simulate")
    clock = RealClock()  # one time base for both arms, the real one (also in a dry run)
    # the ports are opened by ``_enter`` (the leader's closed again if the follower's fails)
    la, fa = (_open_one(st, role, cfg, port, dry, clock) for role, cfg, port in roles)
    return la, fa


def _open_one(st: State, role: str, cfg: ArmConfig, port: str | None, dry: bool,
              clock: Any) -> Arm:

    trace = trace_printer(cfg) if st.trace else None
    start = None
    if dry and cfg.bus.backend != "sim":
        # with a port, the real arm's pose is read (read-only) and the simulation starts there

        try:
            start = dry_run_start(cfg, port, trace=trace)
        except BusError as exc:
            raise _for_role(exc, role) from None
        said = start.describe().replace("--port", f"--{role}-port")
        typer.echo(f"armctl: {role} {cfg.name}: dry run: {said}", err=True)
    return Arm.from_config(cfg, port=port, dry_run=dry, clock=clock, trace=trace, start=start)


def _for_role(exc: BusError, role: str) -> BusError:
    """A port error of one of the two arms: which arm, and the option that names its port."""

    err = rephrased(exc, f"the {role} arm: {exc.message}")
    err.hint = exc.hint.replace("--port", f"--{role}-port")
    return err


def enter_arm(stack: contextlib.ExitStack[Any], role: str, arm: Arm) -> None:
    """Open one arm of the pair (closed again by ``stack``), its port errors said for it."""

    try:
        stack.enter_context(arm)
    except BusError as exc:
        raise _for_role(exc, role) from None


class StatusLine:
    """One line, rewritten in place on a terminal (stderr); nothing on a pipe."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self.shown = False

    def __call__(self, s: Status) -> None:
        if not self.tty:
            return
        if s.leader_silent_ms is not None:
            extra = f" | HOLDING: leader silent {s.leader_silent_ms:.0f} ms"
        elif s.workspace is not None:
            extra = f" | HELD at the workspace edge: {s.workspace}"
        elif s.held:
            extra = " | " + "; ".join(h.short() for h in s.held)
        else:
            extra = ""

        width = shutil.get_terminal_size((100, 20)).columns
        # what is held comes before the latency: on a narrow terminal the latency is cut first
        line = (f"teleop {s.rate_hz:5.0f} Hz{extra} | leader->follower p50 "
                f"{s.latency_p50_ms:.2f} ms p99 {s.latency_p99_ms:.2f} ms")
        sys.stderr.write("\r" + line[: width - 1].ljust(width - 1))
        sys.stderr.flush()
        self.shown = True

    def end(self) -> None:
        if self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()
