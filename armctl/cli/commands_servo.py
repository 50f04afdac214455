"""``armctl set-id``, ``set-baud`` and ``setup-ids``: giving new servos their ids, one at a time.

Every new servo ships as id 1. These write the servo's EEPROM, so they ask first (``--yes`` to
skip) and verify every write by talking to the servo at its new id or speed.
"""

from __future__ import annotations

import sys

import typer

from armctl.arm import connect  # connect.make_bus: found when called (the tests' wire)
from armctl.arm.connect import trace_printer
from armctl.cli.app import app, known_joints, state, user_errors
from armctl.cli.bus_tool import (
    NO_BUS_OPTIONS,
    BusToolOptions,
    bus_tool_options,
    open_tool_bus,
)
from armctl.cli.common import announce, load_config
from armctl.doctor.servo_setup import (
    ConnectPrompt,
    assign_ids,
    factory_servo_plugger,
    order_joints,
    set_baudrate,
    set_id,
)
from armctl.errors import UsageError

_YES = typer.Option(False, "--yes", "-y", help="Do not ask before writing EEPROM.")


def _confirm(question: str, yes: bool) -> None:
    if yes:
        return
    if not typer.confirm(question, default=False, err=True):
        raise typer.Exit(1)


@app.command("set-id")
@user_errors
@bus_tool_options
def set_id_cmd(
    ctx: typer.Context,
    old: int = typer.Argument(..., help="The servo's present id (new servos: 1)."),
    new: int = typer.Argument(..., help="The id to give it (0..252)."),
    tool: BusToolOptions = NO_BUS_OPTIONS,
    yes: bool = _YES,
) -> None:
    """Give the servo at id OLD the id NEW (EEPROM; torque is switched off first)."""

    for what, sid in (("present", old), ("new", new)):
        if not 0 <= sid <= 252:
            raise UsageError(f"the {what} id {sid} is outside 0..252",
                             hint="servo ids are 0 to 252")
    st = state(ctx)
    bus, _ = open_tool_bus(st, tool)
    with bus:
        model = bus.model_of(old)
        _confirm(f"Write id {new} into the EEPROM of servo {old} ({model.name})? "
                 "Its torque will be switched off", yes)
        set_id(bus, old, new)
    typer.echo(f"servo {old} ({model.name}) is now id {new} (verified by ping)")


@app.command("set-baud")
@user_errors
@bus_tool_options
def set_baud_cmd(
    ctx: typer.Context,
    servo_id: int = typer.Argument(..., help="The servo's id."),
    bps: int = typer.Argument(..., help="The new speed, bit/s (e.g. 1000000)."),
    tool: BusToolOptions = NO_BUS_OPTIONS,
    yes: bool = _YES,
) -> None:
    """Set the servo's bus speed to BPS (EEPROM; verified at the new speed)."""

    st = state(ctx)
    bus, _ = open_tool_bus(st, tool)
    with bus:
        model = bus.model_of(servo_id)
        _confirm(f"Set servo {servo_id} ({model.name}) to {bps} bps (EEPROM)?", yes)
        set_baudrate(bus, servo_id, bps)
    typer.echo(f"servo {servo_id} now talks at {bps} bps (verified at that speed: the register "
               "read back, the servo answers)")


@app.command("setup-ids")
@user_errors
def setup_ids_cmd(
    ctx: typer.Context,
    joint: list[str] = typer.Option(None, "--joint", help="Only these joints (repeatable)."),
    order: str = typer.Option("gripper-first", "--order", help="gripper-first (LeRobot's "
                              "order, the default) or base-first (the config's)."),
    yes: bool = _YES,
) -> None:
    """Guided: connect each joint's servo alone, and it gets the config's id and baud rate."""

    st = state(ctx)
    cfg = load_config(st)
    known_joints(joint or [], [j.name for j in cfg.joints])
    order_joints([], order)  # a bad --order before any question
    announce(cfg, st)
    _confirm(f"Set the id and baud rate of each servo of {cfg.name} (EEPROM writes)?", yes)
    bus = connect.make_bus(cfg, port=st.port, simulate=st.dry_run,
                   trace=trace_printer(cfg) if st.trace else None)
    plug = factory_servo_plugger(cfg, bus) if st.dry_run else None

    def wait(prompt: ConnectPrompt) -> None:
        typer.echo(prompt, err=True)
        line = sys.stdin.readline()
        if line == "":
            raise typer.Exit(1)
        if plug is not None:
            plug(prompt)  # dry run: a factory-new emulated servo is "connected"

    with bus:
        assign_ids(cfg, bus, wait=wait, say=typer.echo, joints=joint or None, order=order)
    typer.echo("all servos set up; next: armctl calibrate")
