"""``armctl doctor``: check the port, the adapter and every servo; print each problem's fix.

Exit code 0 only when every check passes (1: warnings only, 2: something fails), so scripts can
run ``armctl doctor && armctl home``.
"""

from __future__ import annotations

import typer

from armctl import doctor as doc
from armctl.arm.connect import trace_printer
from armctl.bus import discovery
from armctl.cli.app import app, emit, positive, state, user_errors
from armctl.cli.common import load_config
from armctl.doctor.find_port import stdin_enter
from armctl.doctor.find_port import unplug as run_unplug

_MARK = {"ok": " ok ", "warn": "WARN", "fail": "FAIL", "skip": "skip"}


@app.command("doctor")
@user_errors
def doctor(
    ctx: typer.Context,
    fix_return_delay: bool = typer.Option(
        False, "--fix-return-delay",
        help="Offer to set every servo's return delay to 0 us (EEPROM; asks first, verified)."),
    yes: bool = typer.Option(False, "--yes", "-y", help="Do not ask before EEPROM writes."),
) -> None:
    """Check what usually goes wrong: port, permissions, other programs, latency, servos."""

    st = state(ctx)
    cfg = load_config(st)

    def confirm(prompt: str) -> bool:
        return yes or typer.confirm(prompt, default=False, err=True)

    report = doc.run(cfg, port=st.port, simulate=st.dry_run,
                     fix_return_delay=confirm if fix_return_delay else None,
                     trace=trace_printer(cfg) if st.trace else None)

    def text() -> str:
        lines = [f"armctl doctor: {report.arm}"
                 + (" (SIMULATED bus)" if report.simulated
                    else f" on {report.port}" if report.port else "")]
        for c in report.checks:
            lines.append(f"[{_MARK[c.status]}] {c.name}: {c.message}")
            if c.fix and not c.passed:
                lines.append(f"       fix: {c.fix}")
        failed = sum(c.status == "fail" for c in report.checks)
        warned = sum(c.status == "warn" for c in report.checks)
        if report.ok:
            lines.append("all checks passed")
        else:
            lines.append(f"{failed} failed, {warned} warning(s)")
        return "\n".join(lines)

    emit(st, report.as_dict(), text)
    if report.exit_code:
        raise typer.Exit(report.exit_code)


@app.command("find-port")
@user_errors
def find_port(
    ctx: typer.Context,
    unplug: bool = typer.Option(
        False, "--unplug", help="Tell which device is the arm's: unplug its USB cable when "
        "asked and press Enter; the device that disappears is the arm's (LeRobot's way)."),
    pattern: list[str] = typer.Option(
        [], "--pattern", help="Device names to look at (a glob, repeatable; default "
        "/dev/ttyACM*, /dev/ttyUSB*, /dev/ttyAMA*, ... and every USB serial device)."),
    timeout: float = typer.Option(
        120.0, "--timeout", help="With --unplug: seconds to wait for Enter."),
    settle: float = typer.Option(
        3.0, "--settle", help="With --unplug: seconds to wait, after Enter, for the device to "
        "disappear."),
) -> None:
    """List the serial devices (by-id names, USB vendor and product, adapter chip, who holds
    them); with --unplug, find the arm's by unplugging it."""

    st = state(ctx)
    positive(timeout, "--timeout", "seconds")
    positive(settle, "--settle", "seconds")
    patterns = tuple(pattern) or discovery.DEFAULT_PATTERNS

    def devices() -> list[discovery.SerialDevice]:
        return discovery.list_devices(patterns)

    if not unplug:
        found = devices()

        def listing() -> str:
            if not found:
                return ("no serial devices found; plug the arm's USB cable in (and power the "
                        "servos), then run armctl find-port again")
            lines = [d.describe() for d in found]
            lines.append("which is the arm? armctl find-port --unplug")
            return "\n".join(lines)

        emit(st, {"devices": [d.as_dict() for d in found]}, listing)
        return

    def say(text: str) -> None:
        typer.echo(text, err=True)  # the prompts on stderr: stdout has only the answer

    result = run_unplug(devices, say, stdin_enter(timeout), settle_s=settle)
    dev = result.device
    stable = dev.by_id[0] if dev.by_id else dev.device

    def answer() -> str:
        lines = [f"the arm's port is {dev.describe()}",
                 "plug the cable back in; the name may change after a re-plug or reboot"
                 + (", the by-id name does not" if dev.by_id else ""),
                 f"next: armctl init so101-follower --port {stable}   (or so101-leader, "
                 "koch-follower, ...)"]
        return "\n".join(lines)

    emit(st, {"device": dev.as_dict(), "port": stable}, answer)
