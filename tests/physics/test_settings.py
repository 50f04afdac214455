"""The config's [physics], [gripper] and [watch] tables: defaults, and bad values refused with
the key (never clamped)."""

from __future__ import annotations

from pathlib import Path

import pytest

from armctl.config.loader import loads
from armctl.errors import ConfigError
from tests.physics.conftest import SO101

BASE = Path(SO101).read_text()

pytestmark = pytest.mark.kinematic


def test_defaults_without_the_tables() -> None:
    cfg = loads(BASE)
    assert cfg.grasp.force_pct == 30 and cfg.watch.action == "stop"
    assert cfg.physics.payload_g == 0 and cfg.physics.object_mm == 0


def test_values_are_read() -> None:
    cfg = loads(BASE + "\n[gripper]\nforce_pct = 22.5\n\n[watch]\naction = 'limp'\n"
                "temperature_warn_c = 45\nrate_hz = 2\n\n[physics]\npayload_g = 150\n"
                "supply_resistance_ohm = 0.25\n")
    assert cfg.grasp.force_pct == 22.5
    assert (cfg.watch.action, cfg.watch.temperature_warn_c, cfg.watch.rate_hz) == ("limp", 45, 2)
    assert cfg.physics.payload_g == 150 and cfg.physics.supply_resistance_ohm == 0.25


@pytest.mark.parametrize(("extra", "key", "what"), [
    ("[gripper]\nforce_pct = 0", "gripper.force_pct", "must be positive"),
    ("[gripper]\nforce_pct = 120", "gripper.force_pct", "at most 100"),
    ("[gripper]\nforce = 30", "gripper.force", "unknown key"),
    ("[watch]\naction = 'explode'", "watch.action", "must be one of stop, lower, limp"),
    ("[watch]\ntemperature_warn_c = 70\ntemperature_act_c = 60", "watch.temperature_warn_c",
     "must not be above"),
    ("[watch]\nstall_cycles = 0", "watch.stall_cycles", "between 1 and 100"),
    ("[watch]\nrate_hz = -1", "watch.rate_hz", "must be positive"),
    ("[physics]\npayload_g = -5", "physics.payload_g", "must not be negative"),
    ("[physics]\nambient_c = 90", "physics.ambient_c", "between -20 and 60"),
    ("[physics]\nsupply_resistance_ohm = -0.1", "physics.supply_resistance_ohm",
     "must not be negative"),
])
def test_bad_values_are_refused_naming_the_key(extra: str, key: str, what: str) -> None:
    with pytest.raises(ConfigError) as info:
        loads(BASE + "\n" + extra + "\n")
    assert info.value.key == key
    assert what in info.value.message
