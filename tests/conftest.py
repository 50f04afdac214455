"""Suite-wide settings.

Hypothesis runs derandomized by default, so CI (and every developer) sees the same examples: a
property test that fails does so on every run, and a green run stays green. To go looking for new
counterexamples, run with ``HYPOTHESIS_PROFILE=explore`` (random, more examples); whatever it finds
is then kept in ``.hypothesis/`` and should become a fix and, where useful, an ``@example``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, settings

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
