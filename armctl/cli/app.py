"""The typer app, the global options, and the one place user errors become one-line messages.

Typer's rich help formatting is switched off (``rich_markup_mode=None``): it alone doubles start-up,
and ``armctl`` is run many times a minute (see ``scripts/bench_startup.py``).
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import json
import math
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from difflib import get_close_matches
from pathlib import Path
from typing import Any, TypeVar

import typer

from armctl import __version__, interrupts
from armctl.cli.lazy import LazyGroup
from armctl.errors import ArmError, UsageError
from armctl.interrupts import Interrupted, shielded

# lazy imports: only `armctl --version` reads the package metadata (+18 ms measured, on its line)

try:  # typer >= 0.20 carries its own copy of click
    from typer._click import exceptions as click_exc
    from typer._click.core import Context as ClickContext
    from typer._click.globals import get_current_context
except ImportError:  # pragma: no cover - older typer, on click itself
    from click import exceptions as click_exc  # type: ignore
    from click.core import Context as ClickContext  # type: ignore
    from click.globals import get_current_context  # type: ignore

#: the library's switches an error may name (``CalibrationError.override``), as the command
#: line spells them: the library says what is wrong in its own words, the CLI adds its option
SWITCHES = {"allow_uncalibrated": "--allow-uncalibrated"}
#: a library parameter whose option does not carry its name (``in_cli_words``)
SPELLED = {"lease_ttl": "--lease"}


def options_of(ctx: ClickContext | None) -> dict[str, str]:
    """Parameter name -> the option that sets it (``episode_s`` -> ``--episode-s``), for the
    command that ran and the groups above it (the global options): what ``in_cli_words``
    puts in place of a parameter an error names."""
    spelled: dict[str, str] = {}
    while ctx is not None:
        for p in ctx.command.params:
            longs = [o for o in getattr(p, "opts", ()) if o.startswith("--")]
            if p.name and longs and p.name not in spelled:
                spelled[p.name] = max(longs, key=len)
        ctx = ctx.parent
    return spelled


def _spell(text: str, name: str, option: str) -> str:
    # a whole word: not part of a longer name, a dotted key (bus.port), a dashed word or a path
    word = rf"(?<![\w./-]){re.escape(name)}(?![\w/-]|\.\w)"
    text = re.sub(word + "=True(?![\\w-])", lambda _m: option, text)
    text = re.sub(word + "=", lambda _m: option + " ", text)
    return re.sub(word, lambda _m: option, text)


def in_cli_words(exc: ArmError, ctx: ClickContext | None = None) -> str:
    """The one line of ``exc`` as the CLI says it: the library's message and hint with each
    parameter it names (``ArmError.params``) spelled as the command's option (``episode_s`` ->
    ``--episode-s``, ``force=30`` -> ``--force 30``), and the option that would let it through
    where the error names one. A parameter the command has no option for keeps its name."""
    text = str(exc)
    spelled = {**SPELLED, **options_of(ctx)} if exc.params else {}
    for name in exc.params:
        if name in spelled:
            text = _spell(text, name, spelled[name])
    option = SWITCHES.get(str(getattr(exc, "override", None)))
    if option is not None:
        text += f" (or {option}, if you know what you do)"
    return text


def report_error(message: str, code: int, as_json: bool) -> None:
    """The one place an error reaches the user: one line on stderr and, with ``--json``, the
    same as an object on stdout (``{"error": ..., "exit_code": ...}``) for the program
    reading it."""
    typer.echo(f"armctl: error: {message}", err=True)
    if as_json:
        sys.stdout.write(json.dumps({"error": message, "exit_code": code}) + "\n")
        sys.stdout.flush()


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _looks_like_option(token: str) -> bool:
    """``--name`` or ``-x``, but not a negative number (``-80``, ``-1e3``, ``-inf``)."""
    if token.startswith("--"):
        return len(token) > 2
    return len(token) == 2 and token[0] == "-" and not _is_number(token)


def _wants_json(args: list[str]) -> bool:
    return "--json" in args[: args.index("--")] if "--" in args else "--json" in args


def _option_names(cmd: Any, ctx: ClickContext) -> dict[str, bool]:
    """Every option name of ``cmd`` (``--port``, ``-p``), and whether it takes a value."""
    out: dict[str, bool] = {}
    for param in cmd.get_params(ctx):
        if param.param_type_name != "option":
            continue
        takes_value = not (getattr(param, "is_flag", False) or getattr(param, "count", False))
        for opt in (*param.opts, *param.secondary_opts):
            out[opt] = takes_value
    return out


#: the ``--remote`` variant of a command by name (``armctl.cli.commands_remote`` registers it
#: when it is imported, so this module imports no command module: they all import it)
_remote_variant: Callable[[str], Any] | None = None
#: the module that registers them, by name: importing it here would import every command
REMOTE_VARIANTS = "armctl.cli.commands_remote"


def register_remote_variants(variant: Callable[[str], Any]) -> None:
    """Route every command under ``--remote NAME`` through ``variant(name)`` (its remote form,
    a refusal, or None to run the command as it is)."""
    global _remote_variant
    _remote_variant = variant


class ArmctlGroup(LazyGroup):
    """The ``armctl`` command group, with three things click does not do by itself:

    * the global options (every option of the callback below: ``--dry-run``, ``--json``,
      ``--trace``, ``--config F``, ``--port P``, ...) work after the command too (``armctl
      move-to-xy 150 80 --dry-run``): they are moved in front of it before parsing, unless the
      command has an option of that name itself (the bus tools' ``--port``);
    * an option nobody knows is refused with a "did you mean", also for the commands whose
      arguments may be negative numbers (there click would take ``--dyr-run`` for an argument);
    * a usage error is one line, ``armctl: error: ...`` (exit 2), like every other error, and
      with ``--json`` a JSON object on stdout as well.
    """

    def get_command(self, ctx: ClickContext, cmd_name: str) -> Any:
        """With ``--remote NAME``, the command's variant for a served arm
        (``armctl.cli.commands_remote``, imported here when the commands are listed lazily:
        ``armctl.cli.lazy``)."""
        if ctx.params.get("remote"):
            if _remote_variant is None:
                importlib.import_module(REMOTE_VARIANTS)  # registers them
            assert _remote_variant is not None, f"{REMOTE_VARIANTS} registers the variants"
            cmd = _remote_variant(cmd_name)
            if cmd is not None:
                return cmd
        return super().get_command(ctx, cmd_name)

    def parse_args(self, ctx: ClickContext, args: list[str]) -> list[str]:
        return super().parse_args(ctx, self._hoist(ctx, list(args)))

    def _hoist(self, ctx: ClickContext, args: list[str]) -> list[str]:
        glob = _option_names(self, ctx)  # the global options: whatever the callback declares
        glob.pop("--help", None)
        glob.pop("-h", None)
        i = 0
        while i < len(args):  # find the command, past the global options before it
            tok = args[i]
            if tok == "--" or not tok.startswith("-") or _is_number(tok):
                break
            name, eq, _ = tok.partition("=")
            i += 1 if eq or not glob.get(name, False) else 2
        if i >= len(args) or args[i] not in self.commands:
            return args
        own = _option_names(self.commands[args[i]], ctx)
        head, tail, hoisted = args[: i + 1], [], []
        rest = args[i + 1:]
        k = 0
        while k < len(rest):
            tok = rest[k]
            if tok == "--":
                tail.extend(rest[k:])
                break
            name, eq, _ = tok.partition("=")
            if name in own:
                n = 1 if eq or not own[name] else 2
                tail.extend(rest[k:k + n])
                k += n
            elif name in glob:
                n = 1 if eq or not glob[name] else 2
                hoisted.extend(rest[k:k + n])
                k += n
            elif _looks_like_option(name):
                raise click_exc.NoSuchOption(
                    name, possibilities=get_close_matches(name, [*own, *glob]),
                    ctx=ctx)
            else:
                tail.append(tok)
                k += 1
        return [*head[:-1], *hoisted, head[-1], *tail]

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None,
             complete_var: str | None = None, standalone_mode: bool = True,
             windows_expand_args: bool = True, **extra: Any) -> Any:
        argv = list(sys.argv[1:] if args is None else args)
        try:
            rv = super().main(argv, prog_name, complete_var, standalone_mode=False,
                              windows_expand_args=windows_expand_args, **extra)
        except click_exc.NoArgsIsHelpError as exc:
            exc.show()
            code = exc.exit_code
        except click_exc.UsageError as exc:
            report_error(_usage_message(exc), exc.exit_code, _wants_json(argv))
            code = exc.exit_code
        except click_exc.ClickException as exc:
            report_error(exc.format_message(), exc.exit_code, _wants_json(argv))
            code = exc.exit_code
        except ArmError as exc:  # raised while parsing (an option's callback), not in a command
            report_error(in_cli_words(exc), exc.exit_code, _wants_json(argv))
            code = exc.exit_code
        except typer.Abort:  # Ctrl-C or end of input at a yes/no prompt: declined
            typer.echo("", err=True)  # the prompt's line is still open
            report_error("aborted at a prompt; nothing was written", 1, _wants_json(argv))
            code = 1
        else:
            code = rv if isinstance(rv, int) else 0
        if not standalone_mode:
            return code
        sys.exit(code)


def _usage_message(exc: Any) -> str:
    """Click's usage error as armctl's one line: what is wrong; where to read how it goes."""
    if isinstance(exc, click_exc.NoSuchOption):
        msg = f"no such option: {exc.option_name}"
        if exc.possibilities:
            msg += f"; did you mean {next(iter(exc.possibilities))}?"  # the closest first
        else:
            msg += "; see the options in --help"
        return msg
    param = getattr(exc, "param", None)
    if isinstance(exc, click_exc.BadParameter) and param is not None and any(
            o in exc.message for o in (*getattr(param, "opts", ()), param.name or "")):
        return exc.message  # a check that already names its option says it best
    msg = exc.format_message().strip().rstrip(".")
    msg = msg[:1].lower() + msg[1:]
    if ". Did you mean " in msg:  # typer's suggestion for a mistyped command
        what, _, maybe = msg.partition(". Did you mean ")
        return f"{what}; did you mean {maybe}"
    ctx = getattr(exc, "ctx", None)
    where = f"{ctx.command_path} -h" if ctx is not None else "armctl -h"
    return f"{msg}; see {where}"


app = typer.Typer(
    name="armctl",
    cls=ArmctlGroup,
    help="Control a small servo arm: move the tip to (x, y) in mm, jog joints in degrees, "
    "calibrate, scan and inspect Dynamixel/Feetech servos, or dry-run on a simulated bus. "
    "The global options below may come before or after the command.",
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
    add_completion=False,
    no_args_is_help=True,
    context_settings={"help_option_names": ["-h", "--help"]},
)


@dataclass
class State:
    """Global options, shared by every command through ``ctx.obj``."""

    config: Path | None = None
    port: str | None = None
    dry_run: bool = False
    json: bool = False
    trace: bool = False
    physics: bool = False
    allow_uncalibrated: bool = False
    remote: str | None = None  # --remote NAME: a served arm (armctl.cli.commands_remote)
    zenoh_config: Path | None = None


def _version(value: bool) -> None:
    """``armctl --version``: the installed package's version (its metadata, which pip wrote
    from pyproject.toml), else the source tree's ``armctl.__version__``."""
    if not value:
        return
    from importlib import metadata  # here: +18 ms measured, only --version reads it

    try:
        version = metadata.version("armctl")
    except metadata.PackageNotFoundError:  # pragma: no cover - run from a bare source tree
        version = __version__
    typer.echo(f"armctl {version}")
    raise typer.Exit(0)


@app.callback()
def _global(
    ctx: typer.Context,
    config: Path | None = typer.Option(
        None, "--config", "-c", help="Arm description (TOML). Default: the built-in demo arm, "
        "simulated.", envvar="ARMCTL_CONFIG"
    ),
    port: str | None = typer.Option(
        None, "--port", "-p", help="Serial device, e.g. /dev/ttyUSB0 (overrides the config's port)."
    ),
    dry_run: bool = typer.Option(
        False, "--dry-run", "-n", help="Run moving commands against the simulated bus instead of "
        "the configured hardware; print the plan."
    ),
    json_out: bool = typer.Option(False, "--json", help="Machine-readable output on stdout."),
    trace: bool = typer.Option(False, "--trace", help="Print every packet on stderr (hex)."),
    physics: bool = typer.Option(False, "--physics", help="With --dry-run (or a sim config): "
                                 "simulate the arm's physics (load, heat; needs armctl[physics])."),
    allow_uncalibrated: bool = typer.Option(
        False, "--allow-uncalibrated", help="Move an arm whose config says needs_calibration = "
        "true (its angles may not be what the config says: for people who know what they do)."
    ),
    remote: str | None = typer.Option(
        None, "--remote", help="Run the command against the arm served under this name "
        "(armctl serve; needs armctl[remote]; docs/remote.md)."),
    zenoh_config: Path | None = typer.Option(
        None, "--zenoh-config", help="Zenoh config file (JSON5) for serve, list and --remote: "
        "TLS, authentication, routers."),
    version: bool = typer.Option(False, "--version", help="Print armctl's version and exit.",
                                 is_eager=True, callback=_version),
) -> None:
    ctx.obj = State(config=config, port=port, dry_run=dry_run, json=json_out, trace=trace,
                    physics=physics, allow_uncalibrated=allow_uncalibrated, remote=remote,
                    zenoh_config=zenoh_config)
    if allow_uncalibrated:
        typer.echo("armctl: warning: --allow-uncalibrated: an arm marked as needing calibration "
                   "will move; its joint angles may not be what the config says", err=True)


def state(ctx: ClickContext) -> State:
    obj = ctx.find_root().obj
    return obj if isinstance(obj, State) else State()


F = TypeVar("F", bound=Callable[..., Any])


def _current(ctx: ClickContext | None) -> ClickContext | None:
    """The context of the command that ran (its options), if a command's argument did not
    hand it over."""
    return ctx if ctx is not None else get_current_context(silent=True)


def user_errors(fn: F) -> F:
    """Turn an ``ArmError`` into one line on stderr and its exit code; no traceback.

    Anything else is a bug in armctl and keeps its traceback.
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        ctx = next((a for a in (*args, *kwargs.values()) if isinstance(a, ClickContext)), None)
        as_json = ctx is not None and state(ctx).json
        try:
            return fn(*args, **kwargs)
        except ArmError as exc:
            interrupts.stopping()
            with shielded(), contextlib.suppress(OSError):  # OSError: the terminal is gone
                report_error(in_cli_words(exc, _current(ctx)), exc.exit_code, as_json)
            raise typer.Exit(exc.exit_code) from None
        except KeyboardInterrupt as exc:
            interrupts.stopping()
            why = f" ({exc.args[0]})" if isinstance(exc, Interrupted) and exc.args else ""
            with shielded(), contextlib.suppress(OSError):
                report_error(f"interrupted{why}", 130, as_json)
            raise typer.Exit(130) from None

    return wrapper  # type: ignore[return-value]


def emit(st: State, data: Any, text: str | Callable[[], str]) -> None:
    """Print ``data`` as JSON with ``--json``, else the human text."""
    if st.json:
        sys.stdout.write(json.dumps(data, indent=None, default=_json_default) + "\n")
    else:
        typer.echo(text() if callable(text) else text)


def _json_default(obj: Any) -> Any:
    tolist = getattr(obj, "tolist", None)
    if callable(tolist):
        return tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


_C = TypeVar("_C", bound=str)


def choice(value: str, options: Sequence[_C], what: str) -> _C:
    """``value`` if it is one of ``options`` (typed as that choice: ``armctl.choices``), else a
    usage error (exit 2) listing them."""
    for option in options:
        if value == option:
            return option

    raise UsageError(f"{what} takes {', '.join(options)}, not {value!r}",
                     hint=f"e.g. {what} {options[0]}")


def positive(value: float | None, what: str, unit: str) -> float | None:
    """A positive finite number given on the command line (or None), else a usage error."""

    if value is None or (math.isfinite(value) and value > 0):
        return value

    raise UsageError(f"{what} must be a positive number of {unit}, not {value}",
                     hint=f"give {what} in {unit}, or leave it out")


def known_joints(names: Sequence[str], joints: Sequence[str]) -> None:
    """Every name in ``names`` is one of the arm's ``joints``, else a usage error naming them."""

    for n in names:
        if n not in joints:
            raise UsageError(f"no joint named {n!r}", hint=f"joints are: {', '.join(joints)}")


# Commands whose arguments may be negative numbers (``move-to-xy 100 -80``): click would read
# "-80" as an option; unknown options are passed through as arguments instead.
NUMERIC_ARGS: dict[str, Any] = {"ignore_unknown_options": True}
