"""The library says a parameter's name, the CLI its option (``ArmError.params``,
``armctl.cli.app.in_cli_words``): what users see at the command line still names the option.

The library's own words are pinned where it is called (``tests/physics/test_grasp.py``,
``tests/record/test_units.py``); here the CLI's, and the spelling rule itself.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from armctl.cli.app import in_cli_words, options_of
from armctl.cli.main import app
from armctl.errors import ConfigError, MotionError, ReadOnlyBusError, UsageError
from armctl.record.session import SessionSettings

ROOT = Path(__file__).resolve().parents[2]
SO101 = str(ROOT / "config" / "so101.toml")

try:  # typer >= 0.20 carries its own copy of click
    from typer._click import Command, Context, Option
except ImportError:  # pragma: no cover - older typer, on click itself
    from click import Command, Context, Option  # type: ignore


def _ctx() -> Any:
    """A command with ``--episode-s`` and a flag ``--dry-run``, under a group with ``--config``
    (a global option): the contexts ``in_cli_words`` reads its options from."""
    group = Context(Command("armctl", params=[Option(["--config", "-c"])]))
    cmd = Command("record", params=[Option(["--episode-s", "episode_s"], type=float),
                                    Option(["--dry-run"], is_flag=True),
                                    Option(["--name", "-n"])])
    return Context(cmd, parent=group)


def test_the_options_of_a_command_and_its_groups() -> None:
    assert options_of(_ctx()) == {"episode_s": "--episode-s", "dry_run": "--dry-run",
                                  "name": "--name", "config": "--config"}
    assert options_of(None) == {}


def test_a_parameter_is_spelled_as_the_commands_option() -> None:
    err = ConfigError("episode_s must be above 0, not 0", hint="e.g. episode_s=30",
                      param="episode_s")
    assert str(err) == "episode_s must be above 0, not 0; e.g. episode_s=30"  # the library's
    assert in_cli_words(err, _ctx()) == "--episode-s must be above 0, not 0; e.g. --episode-s 30"
    # no command (an error raised while parsing): the library's words, unchanged
    assert in_cli_words(err) == str(err)


def test_a_flag_a_word_inside_another_and_a_parameter_without_an_option() -> None:
    err = UsageError("the name is taken (bus.name, name_x, a-name, /srv/name/x, name.csv); add "
                     "dry_run=True, or pass name=NAME", param=("dry_run", "name", "lease_ttl"))
    text = in_cli_words(err, _ctx())
    # every whole word is spelled (so a message says the name only where the option belongs);
    # a dotted key, a longer identifier, a dashed word and a path are not the parameter
    assert text == ("the --name is taken (bus.name, name_x, a-name, /srv/name/x, name.csv); add "
                    "--dry-run, or pass --name NAME")
    # lease_ttl: the option does not carry its name (SPELLED); speed: this command has none
    err = UsageError("lease_ttl must exceed hold_after; speed too", param=("lease_ttl", "speed"))
    assert in_cli_words(err, _ctx()) == "--lease must exceed hold_after; speed too"


def test_an_error_without_parameters_is_left_alone() -> None:
    err = MotionError("the name episode_s is just a word here")
    assert err.params == ()
    assert in_cli_words(err, _ctx()) == str(err)


@pytest.mark.parametrize(("setting", "library", "cli"), [
    ({"episode_s": 0.0}, "episode_s must be above 0 and at most",
     ["--episode-s", "0"]),
    ({"episodes": 0}, "episodes must be from 1 to 100000, not 0", ["--episodes", "0"]),
    ({"reset_s": -1.0}, "reset_s must be from 0 to 3600 s, not -1", ["--reset-s", "-1"]),
    ({"task": " "}, "task must not be empty; describe what is done, in words",
     ["--task", " "]),
])
def test_session_settings_in_library_words_and_the_clis(tmp_path: Path, setting: dict[str, Any],
                                                        library: str, cli: list[str]) -> None:
    """``SessionSettings.check()`` names its fields; ``armctl record`` prints the same message
    with its options (exit 2, nothing written)."""
    with pytest.raises(ConfigError) as info:
        SessionSettings(**setting).check()
    assert str(info.value).startswith(library), str(info.value)
    assert info.value.params == tuple(setting)
    root = tmp_path / "ds"
    res = CliRunner().invoke(app, ["--config", SO101, "record", str(root), "--dry-run",
                                   "--robot-type", "so101_follower", *cli])
    assert res.exit_code == 2, res.output
    said = res.output.strip().splitlines()[-1]
    assert said.startswith("armctl: error: " + library.replace(
        next(iter(setting)), cli[0], 1)), said
    assert not root.exists()


def test_a_too_short_duration_names_the_option() -> None:
    """``plan.motion`` says "leave duration out"; ``move-joints`` says ``--duration`` (exit 5,
    the documented code of a move that cannot be timed)."""
    res = CliRunner().invoke(app, ["--config", SO101, "--dry-run", "move-joints",
                                   "shoulder_pan=10", "--duration", "0.01"])
    assert res.exit_code == 5, res.output
    last = res.output.strip().splitlines()[-1]
    assert last.startswith("armctl: error: a 0.01 s move would exceed the joints' speed or "
                           "acceleration limits; allow at least "), last
    assert last.endswith(" s, or leave --duration out"), last


def test_a_bad_camera_names_the_option(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["--config", SO101, "record", str(tmp_path / "ds"),
                                   "--dry-run", "--robot-type", "so101_follower",
                                   "--camera", "front=sim", "--camera", "front=sim"])
    assert res.exit_code == 2, res.output
    assert res.output.strip().splitlines()[-1] == (
        "armctl: error: --camera front is given twice; give each one a name of its own")


def test_a_default_hint_s_parameter_is_spelled_too() -> None:
    """``ReadOnlyBusError``'s hint says ``dry_run``: the class carries it (``params``), so the
    CLI says ``--dry-run``; a remote error's ``zenoh_config`` likewise."""
    from armctl.remote.protocol import RemoteError

    err = ReadOnlyBusError("write of goal_position refused")
    assert str(err) == ("write of goal_position refused; a dry run only reads the real port; "
                        "run without dry_run to change it")
    assert in_cli_words(err, _ctx()) == ("write of goal_position refused; a dry run only reads "
                                         "the real port; run without --dry-run to change it")
    assert ReadOnlyBusError("x", param=()).params == ()  # a given param= replaces the class's
    group = Context(Command("armctl", params=[Option(["--zenoh-config", "zenoh_config"])]))
    text = in_cli_words(RemoteError("no server answers as lab/arm1"), group)
    assert text.endswith("(ARMCTL_ZENOH_CONNECT, --zenoh-config; docs/remote.md)"), text
