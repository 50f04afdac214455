"""``armctl doctor``: check the port, the adapter and every servo; print each problem's fix.

Exit code 0 only when every check passes (1: warnings only, 2: something fails), so scripts can
run ``armctl doctor && armctl home``.
"""

from __future__ import annotations

import typer

from armctl.cli.app import app, emit, state, user_errors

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
    from armctl import doctor as doc
    from armctl.cli.common import load_config

    st = state(ctx)
    cfg = load_config(st)
    from armctl.arm.connect import trace_printer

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
