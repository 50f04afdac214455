"""Lazy command registration: ``armctl --help`` imports no command module and builds no command.

Typer turns every registered function into a click command up front (``typer.main.get_group``):
its parameters from the signature, ``typing.get_type_hints`` over each annotation; and every
command module is imported first, with all it imports at its top. For ``armctl --help`` that
was most of the time spent outside typer's own import (issue 22), and a run of one command
needs only that one. So the group here lists the commands from ``armctl.cli.listing`` (each
command's name, module and help text, checked against the registered commands by
``tests/cli/test_lazy_commands.py``) and builds a command the first time it is asked for (run,
``armctl CMD --help``, completion of its options): its module imported, then typer's own
``get_command_from_info`` on its ``CommandInfo``. The listing (``armctl --help``, completion of
a command's name) shows what typer would show from the built commands, byte for byte.
"""

from __future__ import annotations

import copy
import importlib
import inspect
from collections.abc import Iterator, MutableMapping
from dataclasses import dataclass
from gettext import gettext as _

import typer
from typer.core import TyperCommand, TyperGroup
from typer.main import get_command_from_info, get_command_name
from typer.models import CommandInfo

try:  # typer >= 0.20 carries its own copy of click
    from typer._click import Command, Context, HelpFormatter
    from typer._click.shell_completion import CompletionItem
except ImportError:  # pragma: no cover - older typer, on click itself
    from click import Command, Context, HelpFormatter  # type: ignore
    from click.shell_completion import CompletionItem  # type: ignore


def _name(info: CommandInfo) -> str:
    """The command's name as typer gives it (``get_command_from_info``)."""
    assert info.callback is not None, "a command has a callback"
    return info.name or get_command_name(info.callback.__name__)


def _first_paragraph(info: CommandInfo) -> str | None:
    """What a listing reads of the command's help (``make_default_short_help``: the first
    paragraph, its whitespace collapsed): the registered help, else the docstring, as typer
    gives it."""
    text = inspect.getdoc(info.callback) if info.help is None else inspect.cleandoc(info.help)
    if text is None:
        return None
    return " ".join(text.split("\n\n", 1)[0].split())


@dataclass(frozen=True)
class Listed:
    """A command as the listing knows it: its name, the module that registers it, and the
    texts ``--help`` shows of it (``armctl.cli.listing`` holds these for every command)."""

    name: str
    module: str
    help: str | None
    short_help: str | None = None
    hidden: bool = False
    deprecated: bool = False


def listed(app: typer.Typer) -> list[Listed]:
    """The commands registered on ``app``, in their order, as the listing knows them."""
    return [Listed(_name(i), getattr(i.callback, "__module__", ""), _first_paragraph(i),
                   i.short_help, bool(i.hidden), bool(i.deprecated))
            for i in app.registered_commands]


class LazyCommands(MutableMapping[str, Command]):
    """Command name -> click command, each built when first looked up: its module imported
    (which registers it on the app), then typer's ``get_command_from_info`` on its
    ``CommandInfo``.

    The names (iteration, ``in``, ``len``) come from the listing, in its order, and build
    nothing; ``listing`` is what the help and the completion show without building.
    """

    def __init__(self, app: typer.Typer, commands: list[Listed]):
        self._app = app
        self._listed = {c.name: c for c in commands}
        self._built: dict[str, Command] = {}
        self._order = list(self._listed)

    def _build(self, name: str) -> Command:
        entry = self._listed[name]
        importlib.import_module(entry.module)  # registers its commands (a no-op once imported)
        info = next((i for i in self._app.registered_commands if _name(i) == name), None)
        if info is None:
            raise KeyError(f"{entry.module} registers no command {name!r}")
        app = self._app
        return get_command_from_info(info, pretty_exceptions_short=app.pretty_exceptions_short,
                                     rich_markup_mode=app.rich_markup_mode)

    def __getitem__(self, name: str) -> Command:
        if name not in self._built:
            if name not in self._listed:
                raise KeyError(name)
            self._built[name] = self._build(name)
        return self._built[name]

    def __setitem__(self, name: str, cmd: Command) -> None:
        if name not in self._order:
            self._order.append(name)
        self._built[name] = cmd

    def __delitem__(self, name: str) -> None:
        if name not in self._order:
            raise KeyError(name)
        self._order.remove(name)
        self._listed.pop(name, None)
        self._built.pop(name, None)

    def __contains__(self, name: object) -> bool:
        return name in self._order

    def __iter__(self) -> Iterator[str]:
        return iter(list(self._order))

    def __len__(self) -> int:
        return len(self._order)

    def built(self) -> list[str]:
        """The names of the commands built so far (for the tests: ``--help`` builds none)."""
        return [n for n in self._order if n in self._built]

    def listing(self, name: str) -> Command | None:
        """What the listing needs of ``name`` (short help, hidden, deprecated): the built
        command if there is one, else a bare typer command carrying the listed texts (cheap:
        no parameters, no type hints, no module imported)."""
        if name in self._built:
            return self._built[name]
        entry = self._listed.get(name)
        if entry is None:
            return None
        return TyperCommand(name, help=entry.help, short_help=entry.short_help,
                            hidden=entry.hidden, deprecated=entry.deprecated,
                            add_help_option=False)


class LazyGroup(TyperGroup):
    """A typer group whose listing and name completion read ``LazyCommands.listing``, so they
    build no command; with a plain dict of built commands (``typer.main.get_command``, as
    ``typer.testing.CliRunner`` does) it behaves as typer's own group."""

    def _listed(self, name: str) -> Command | None:
        listing = getattr(self.commands, "listing", None)
        return listing(name) if listing is not None else self.commands.get(name)

    def list_commands(self, ctx: Context) -> list[str]:
        return list(self.commands)  # the names only: typer's ``items()`` would build them all

    def format_commands(self, ctx: Context, formatter: HelpFormatter) -> None:
        """``TyperGroup.format_commands``, the short help read from the listing."""
        rows = [(n, c) for n in self.list_commands(ctx)
                if (c := self._listed(n)) is not None and not c.hidden]
        if not rows:
            return
        limit = formatter.width - 6 - max(len(n) for n, _ in rows)
        with formatter.section(_("Commands")):
            formatter.write_dl([(n, c.get_short_help_str(limit)) for n, c in rows])

    def shell_complete(self, ctx: Context, incomplete: str) -> list[CompletionItem]:
        """``TyperGroup.shell_complete``: the commands' names (from the listing), then the
        group's options."""
        results = [CompletionItem(n, help=c.get_short_help_str())
                   for n in self.list_commands(ctx)
                   if n.startswith(incomplete) and (c := self._listed(n)) is not None
                   and not c.hidden]
        results.extend(Command.shell_complete(self, ctx, incomplete))
        return results


def lazy_group(app: typer.Typer, commands: list[Listed] | None = None) -> TyperGroup:
    """The click group of ``app`` with its commands registered lazily (``LazyCommands``):
    ``commands`` (default: those registered on ``app`` by now) listed, each built when first
    looked up. Typer builds the group itself (its callback's options, its settings) from a copy
    of ``app`` without commands; ``app`` is not changed. A group of ``app`` must be a
    ``LazyGroup``."""
    bare = copy.copy(app)
    bare.registered_commands = []
    assert not app.registered_groups, "sub-groups are not registered lazily"
    group = typer.main.get_group(bare)
    assert isinstance(group, LazyGroup), f"{type(group).__name__} is not a LazyGroup"
    group.commands = LazyCommands(app, listed(app) if commands is None else commands)
    return group
