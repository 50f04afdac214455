"""The bus tools' options, declared once: ``--backend``, ``--protocol``, ``--port``/``-p`` and
``--baudrate``/``-b``, for ``scan``, ``status``, ``torque``, ``set-id`` and ``set-baud``.

A bus tool names one parameter ``tool: BusToolOptions = NO_BUS_OPTIONS`` and is decorated with
``@bus_tool_options``; the decorator puts the four options in that parameter's place (the same
spellings, defaults, help and checks for every tool, in the same place in ``--help``) and hands
the command one ``BusToolOptions``. ``open_tool_bus`` turns it into the tool's bus. A new bus
option is added here, and every tool has it.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import typer

from armctl import bounds
from armctl.arm import connect  # connect.make_bus: found when called (the tests' wire)
from armctl.arm.connect import trace_printer, trace_printer_for
from armctl.bus import FAMILIES
from armctl.bus.defaults import DEFAULT_BAUDRATE, DYNAMIXEL_PROTOCOL
from armctl.bus.readonly import ReadOnlyBus
from armctl.bus.settings import BusSettings, build_bus
from armctl.cli.app import State
from armctl.cli.checks import bounded, protocol
from armctl.cli.common import announce, load_config
from armctl.errors import UsageError

if TYPE_CHECKING:
    from armctl.bus.base import Bus

R = TypeVar("R")


@dataclass(frozen=True)
class BusToolOptions:
    """The bus options a tool was given (None: not given). With ``backend`` there is no config:
    the options alone describe the bus; without it the config (or the demo arm) does, and
    ``port`` / ``baudrate`` override it."""

    backend: str | None = None
    protocol: float | None = None
    port: str | None = None
    baudrate: int | None = None

    @property
    def without_config(self) -> bool:
        return self.backend is not None


#: a bus tool's ``tool`` parameter's default in its own signature (the decorator replaces it)
NO_BUS_OPTIONS = BusToolOptions()

# The options themselves, in BusToolOptions' field order (and --help's).
_OPTIONS: dict[str, tuple[Any, Any]] = {
    "backend": (str | None, typer.Option(
        None, "--backend", help="dynamixel or feetech: use the options below instead of a "
        "config (no config needed).")),
    "protocol": (float | None, typer.Option(
        None, "--protocol", help=f"Dynamixel protocol, 1.0 or 2.0 (default {DYNAMIXEL_PROTOCOL}).",
        callback=protocol)),
    "port": (str | None, typer.Option(
        None, "--port", "-p", help="Serial device (overrides the config's).")),
    "baudrate": (int | None, typer.Option(
        None, "--baudrate", "-b", help=f"Bus speed in bit/s (default: the config's, or "
        f"{DEFAULT_BAUDRATE}).", callback=bounded("--baudrate", bounds.BAUDRATE))),
}

_PARAM = "tool"


def bus_tool_options(fn: Callable[..., R]) -> Callable[..., R]:
    """Give command ``fn`` the bus tools' options in place of its ``tool`` parameter.

    Typer reads a command's options from its signature; this one's signature says the four
    options where ``tool`` stood, and the call gathers them back into a ``BusToolOptions``.
    """
    sig = inspect.signature(fn)
    params = list(sig.parameters.values())
    names = [p.name for p in params]
    if _PARAM not in names:
        raise TypeError(f"{fn.__name__}: a bus tool takes `{_PARAM}: BusToolOptions`")
    at = names.index(_PARAM)
    options = [inspect.Parameter(name, inspect.Parameter.POSITIONAL_OR_KEYWORD, default=option,
                                 annotation=kind) for name, (kind, option) in _OPTIONS.items()]
    clash = set(_OPTIONS) & set(names)
    if clash:
        raise TypeError(f"{fn.__name__}: {', '.join(sorted(clash))} would be given twice")

    @functools.wraps(fn)
    def command(*args: Any, **kwargs: Any) -> R:
        given = {name: kwargs.pop(name, None) for name in _OPTIONS}
        kwargs[_PARAM] = BusToolOptions(**given)
        return fn(*args, **kwargs)

    command.__signature__ = sig.replace(  # type: ignore[attr-defined]
        parameters=[*params[:at], *options, *params[at + 1:]])
    hints = {k: v for k, v in getattr(fn, "__annotations__", {}).items() if k != _PARAM}
    command.__annotations__ = {**hints, **{name: kind for name, (kind, _) in _OPTIONS.items()}}
    return command


def open_tool_bus(st: State, tool: BusToolOptions) -> tuple[Bus, dict[int, str]]:
    """The (unopened) bus of a bus tool and id -> joint name, announcing a simulated arm.

    Explicit ``--backend`` means "no config": the options describe the bus. Otherwise the config
    (or the demo arm) does, with ``--port`` / ``--baudrate`` overriding it.
    """

    port = tool.port or st.port
    if tool.backend is not None:
        return _bus_without_config(st, tool.backend, tool.protocol, port, tool.baudrate), {}
    cfg = load_config(st)
    announce(cfg, st)
    if tool.baudrate is not None:
        cfg = dataclasses.replace(cfg, bus=dataclasses.replace(cfg.bus, baudrate=tool.baudrate))
    bus = connect.make_bus(cfg, port=port, simulate=st.dry_run,
                   trace=trace_printer(cfg) if st.trace else None)
    return bus, {j.servo_id: j.name for j in cfg.joints}


def _bus_without_config(st: State, backend: str, protocol: float | None, port: str | None,
                        baudrate: int | None) -> Bus:
    """``--backend``: the bus the options describe, every default from ``BusSettings`` (and a
    missing port refused by ``build_bus``, in the words every bus uses). A dry run has nothing
    to simulate without a config, so it gets the real port, read-only (scan works; set-id and
    the like are refused before a byte is sent)."""

    if backend == "sim":
        raise UsageError(
            "--backend sim needs servos to emulate",
            hint="use --config FILE with a config, or run without --backend for the demo arm",
        )
    if backend not in FAMILIES:
        raise UsageError(f"--backend: {backend!r} is not one of {', '.join(FAMILIES)}",
                         hint=f"give --backend {' or --backend '.join(FAMILIES)}")
    settings = BusSettings(backend, backend, port, baudrate or DEFAULT_BAUDRATE, protocol)
    bus = build_bus(settings)
    if st.trace:
        bus.tap = trace_printer_for(backend, protocol)
    if st.dry_run:
        return ReadOnlyBus(bus)
    return bus


__all__ = ["NO_BUS_OPTIONS", "BusToolOptions", "bus_tool_options", "open_tool_bus"]
