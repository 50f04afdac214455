"""Lazy command registration: the click command of an ``armctl`` command is built only when it runs.

Typer turns every registered function into a click command up front (``typer.main.get_group``):
its parameters from the signature, ``typing.get_type_hints`` over each annotation. For the 28
commands that was ~45 % of the time ``armctl --help`` spent outside the imports (issue 22), and
a run of one command needs only that one. So the group here keeps typer's ``CommandInfo`` of
each command and builds the click command from it the first time it is asked for (run,
``armctl CMD --help``, completion of its options). The listing (``armctl --help``, completion
of a command's name) says each command's short help from the registered text, as typer would
from the built command; ``tests/cli/test_lazy_commands.py`` holds the two byte for byte equal.
"""

from __future__ import annotations

import copy
import inspect
from collections.abc import Callable, Iterator, MutableMapping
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


def _help(info: CommandInfo) -> str | None:
    """The command's help text as typer gives it: the registered help, else the docstring."""
    if info.help is None:
        return inspect.getdoc(info.callback)
    return inspect.cleandoc(info.help)


class LazyCommands(MutableMapping[str, Command]):
    """Command name -> click command, each built from its ``CommandInfo`` when first looked up.

    The names (iteration, ``in``, ``len``) come from the registration, in its order, and build
    nothing; ``listing`` is what the help and the completion show without building.
    """

    def __init__(self, infos: list[CommandInfo], build: Callable[[CommandInfo], Command]):
        self._infos = {_name(i): i for i in infos}
        self._build = build
        self._built: dict[str, Command] = {}
        self._order = list(self._infos)

    def __getitem__(self, name: str) -> Command:
        if name not in self._built:
            if name not in self._infos:
                raise KeyError(name)
            self._built[name] = self._build(self._infos[name])
        return self._built[name]

    def __setitem__(self, name: str, cmd: Command) -> None:
        if name not in self._order:
            self._order.append(name)
        self._infos.pop(name, None)
        self._built[name] = cmd

    def __delitem__(self, name: str) -> None:
        if name not in self._order:
            raise KeyError(name)
        self._order.remove(name)
        self._infos.pop(name, None)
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
        command if there is one, else a bare typer command carrying the registered texts
        (cheap: no parameters, no type hints)."""
        if name in self._built:
            return self._built[name]
        info = self._infos.get(name)
        if info is None:
            return None
        return TyperCommand(name, help=_help(info), short_help=info.short_help, hidden=info.hidden,
                       deprecated=info.deprecated, add_help_option=False)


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


def lazy_group(app: typer.Typer) -> TyperGroup:
    """The click group of ``app`` with its commands registered lazily (``LazyCommands``): typer
    builds the group itself (its callback's options, its settings) from a copy of ``app``
    without commands, and each command is built by typer's own ``get_command_from_info`` when
    first looked up. ``app`` is not changed. A group of ``app`` must be a ``LazyGroup``."""
    bare = copy.copy(app)
    bare.registered_commands = []
    assert not app.registered_groups, "sub-groups are not registered lazily"
    group = typer.main.get_group(bare)
    assert isinstance(group, LazyGroup), f"{type(group).__name__} is not a LazyGroup"

    def build(info: CommandInfo) -> Command:
        return get_command_from_info(info, pretty_exceptions_short=app.pretty_exceptions_short,
                                     rich_markup_mode=app.rich_markup_mode)

    group.commands = LazyCommands(list(app.registered_commands), build)
    return group
