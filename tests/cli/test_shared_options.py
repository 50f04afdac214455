"""The options declared once (``armctl.cli.bus_tool``, ``armctl.cli.move_options``) are the same
options wherever they appear: the bus tools all take ``--backend``, ``--protocol``,
``--port``/``-p`` and ``--baudrate``/``-b`` with one spelling, default, help and check, and a
``--remote`` moving command takes the local one's options and refuses what it refuses."""

from __future__ import annotations

from typing import Any

import click
import pytest
import typer
from typer.testing import CliRunner

from armctl.cli.main import app

runner = CliRunner()

BUS_TOOLS = ("scan", "status", "torque", "set-id", "set-baud")
BUS_OPTIONS = {"backend": ["--backend"], "protocol": ["--protocol"], "port": ["--port", "-p"],
               "baudrate": ["--baudrate", "-b"]}


def _commands(group: Any) -> dict[str, click.Command]:
    return dict(typer.main.get_command(group).commands)  # type: ignore[attr-defined]


def _shape(p: click.Parameter) -> tuple[Any, ...]:
    """What a user sees of a parameter: its spellings, default, help, type and whether it is
    required (the callbacks are compared by behaviour, below)."""
    return (p.name, tuple(p.opts), p.default, getattr(p, "help", None), str(getattr(p, "type", "")),
            p.required)


def test_every_bus_tool_has_the_same_four_options_in_the_same_place() -> None:
    cmds = _commands(app)
    seen = []
    for name in BUS_TOOLS:
        params = [p for p in cmds[name].params if p.name in BUS_OPTIONS]
        assert [p.name for p in params] == list(BUS_OPTIONS), name
        for p in params:
            assert sorted(p.opts) == sorted(BUS_OPTIONS[str(p.name)]), (name, p.opts)
            assert p.default is None, (name, p.name)
        seen.append([_shape(p) for p in params])
    assert all(s == seen[0] for s in seen), "a bus tool's options differ from the others'"
    # and their help says what they do
    helps = {p.name: getattr(p, "help", None) for p in cmds["scan"].params}
    assert "dynamixel or feetech" in str(helps["backend"])
    assert "1.0 or 2.0" in str(helps["protocol"])


@pytest.mark.parametrize("tool", BUS_TOOLS)
def test_every_bus_tool_checks_baudrate_and_protocol_the_same_way(tool: str) -> None:
    extra = {"torque": ["off"], "set-id": ["1", "2"], "set-baud": ["1", "57600"]}.get(tool, [])
    res = runner.invoke(app, [tool, *extra, "--backend", "dynamixel", "-b", "12"])
    assert res.exit_code == 2, res.output
    assert "--baudrate must be between 1200 and 20000000 bit/s, not 12" in res.stderr
    res = runner.invoke(app, [tool, *extra, "--backend", "dynamixel", "--protocol", "3"])
    assert res.exit_code == 2, res.output
    assert "--protocol must be 1.0 or 2.0, not 3" in res.stderr


def test_a_bus_tool_without_a_port_says_so_once() -> None:
    """--backend with no --port: the bus layer's one "no serial port given" (exit 6)."""
    res = runner.invoke(app, ["scan", "--backend", "feetech"])
    assert res.exit_code == 6, res.output
    assert res.stderr.count("no serial port given") == 1


def test_the_decorator_refuses_a_command_without_its_parameter() -> None:
    from armctl.cli.bus_tool import bus_tool_options

    def cmd(ctx: Any, port: str | None = None) -> None: ...

    with pytest.raises(TypeError, match="tool: BusToolOptions"):
        bus_tool_options(cmd)


@pytest.mark.parametrize("command", ["move-to-xy", "move-joints", "gripper"])
def test_a_remote_moving_command_takes_the_local_ones_options(command: str) -> None:
    from armctl.cli.commands_remote import remote_app

    local = {p.name: _shape(p) for p in _commands(app)[command].params}
    remote = {p.name: _shape(p) for p in _commands(remote_app)[command].params}
    local.pop("plot", None)  # a plot is drawn where the plan is made: on the server's side
    shared = set(local) & set(remote)
    assert shared >= set(remote) - {"force"}, sorted(set(remote) - shared)
    for name in shared - {"force"}:  # --force's help says more locally (the config's default)
        assert local[name] == remote[name], name


@pytest.mark.parametrize("args, message", [
    (["move-joints", "elbow=10", "elbow=20"], "joint 'elbow' is given twice"),
    (["move-joints", "elbow"], "'elbow' is not JOINT=DEGREES"),
    (["gripper", "140"], "a gripper opening is 0..100 %, not 140"),
    (["gripper", "nan"], "a gripper opening is 0..100 %, not nan"),
    (["gripper", "ajar"], "gripper takes open, close or a percentage, not 'ajar'"),
    (["move-to-xy", "100", "0", "--speed", "0"], "--speed must be"),
])
def test_local_and_remote_refuse_the_same_input_before_anything_is_sent(
        args: list[str], message: str) -> None:
    """The remote variant parses as the local command does, before it connects (the name
    below is served by no one: a connection attempt would fail differently)."""
    local = runner.invoke(app, args)
    remote = runner.invoke(app, ["--remote", "nobody/none", *args])
    for res in (local, remote):
        assert res.exit_code == 2, res.output
        assert message in res.stderr, res.stderr
