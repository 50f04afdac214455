"""Suite-wide settings.

Hypothesis runs derandomized by default, so CI (and every developer) sees the same examples: a
property test that fails does so on every run, and a green run stays green. To go looking for new
counterexamples, run with ``HYPOTHESIS_PROFILE=explore`` (random, more examples); whatever it finds
is then kept in ``.hypothesis/`` and should become a fix and, where useful, an ``@example``.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, settings

# --- compiled bytecode (issue 22) -----------------------------------------------------------------
# The shared machines set PYTHONDONTWRITEBYTECODE. Without bytecode kept, every xdist worker
# compiled every test module again (pytest's assertion rewriting: 9 of a worker's 12 s of
# start-up) and every ``python -m armctl`` a test starts compiled armctl again (0.4 s against
# 0.25 s for ``--help``). So the suite writes it, where Python does by default: ``__pycache__``
# beside the sources (git-ignored). Not under a PYTHONPYCACHEPREFIX of ours: with a prefix,
# Python ignores the virtualenvs' own compiled files, and the commands started with another
# interpreter (the LeRobot one: torch) compiled all of theirs again on a first run.
if sys.dont_write_bytecode:
    sys.dont_write_bytecode = False
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)  # the commands the tests start, too

settings.register_profile(
    "ci",
    derandomize=True,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "explore",
    deadline=None,
    max_examples=1000,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(autouse=True)
def _demo_arm_state(tmp_path_factory: pytest.TempPathFactory,
                    monkeypatch: pytest.MonkeyPatch) -> Path:
    """The demo arm remembers its pose in a state file (armctl.arm.demo_state): every test gets its
    own, empty state directory, so no test sees another's pose (or the user's)."""
    path = tmp_path_factory.mktemp("armctl-state")
    monkeypatch.setenv("ARMCTL_STATE_DIR", str(path))
    return path


@pytest.fixture
def captured_buses(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[Any]]:
    """Every bus the CLI builds, so a test can read the simulated wire's packet trace."""
    import armctl.arm.connect as connect

    real = connect.make_bus
    made: list[Any] = []

    def spy(*args: Any, **kwargs: Any) -> Any:
        bus = real(*args, **kwargs)
        made.append(bus)
        return bus

    monkeypatch.setattr(connect, "make_bus", spy)
    yield made


# --- distribution over xdist workers (issue 22: the suite under 5 minutes on 2 cores) -------------
#: The slowest files, slowest first (per-file test time of a full run, 2026-12-23: 68, 63, 39, 35,
#: 31, 28, 28, 24, 22 s ...). pyproject.toml runs ``--dist loadfile --no-loadscope-reorder``: each
#: file stays on one worker (the browser tests of a file build on each other) and files are handed
#: out in collection order, so putting the longest first lets the short ones fill in behind them
#: (longest-processing-time-first) instead of one long file starting last and running alone.
#: (tests/view/test_view_access.py left the list: 30 s -> 8 s once its websocket client answered
#: the view's localStorage read.)
SLOWEST_FIRST = (
    "tests/view/test_view_browser.py",
    "tests/record/test_record_dataset.py",
    "tests/safety/test_hand_and_torque.py",
    "tests/safety/test_stream_workspace.py",
    "tests/view/test_view_follow.py",
    "tests/remote/test_cli_remote.py",
    "tests/setup/test_servo_setup.py",
    "tests/safety/test_command_sequences.py",
    "tests/remote/test_commands.py",
    "tests/robustness/test_signals.py",
    "tests/faults/test_bus_faults.py",
    "tests/record/test_lerobot_loads.py",
    "tests/remote/test_faults.py",
    "tests/robustness/test_files_full_disk.py",
    "tests/setup/test_sim_hand_pty.py",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
    root = Path(str(config.rootpath))

    def key(item: pytest.Item) -> int:
        try:
            rel = Path(str(item.path)).relative_to(root).as_posix()
        except ValueError:
            return len(rank)
        return rank.get(rel, len(rank))

    items.sort(key=key)  # stable: within a file, and among the rest, collection order stays


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """``-n auto``: one worker more than half again the cores. Much of the suite waits (on child
    processes, pseudo-terminals, a browser, sockets) rather than computes: a full run used about
    64 % of 2 cores with 2 workers, so a third worker fills the waits."""
    return max(2, (os.cpu_count() or 1) * 3 // 2)
