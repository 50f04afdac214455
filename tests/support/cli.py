"""Helpers shared by test folders: a simulated config, a captured calibration bus."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from armctl.arm.connect import make_bus
from armctl.cli import commands_calibrate
from armctl.config import loader as config


def capture_bus(monkeypatch: pytest.MonkeyPatch, prepare: Any = None) -> list[Any]:
    """Make `armctl calibrate` open a simulated bus (``prepare``d first) and keep it for the
    test to read its wire."""
    buses: list[Any] = []

    def fake(cfg: config.ArmConfig, st: Any) -> Any:
        bus = make_bus(cfg, simulate=True)
        if prepare is not None:
            prepare(bus)
        buses.append(bus)
        return bus

    monkeypatch.setattr(commands_calibrate, "open_bus", fake)
    return buses


ROOT = Path(__file__).resolve().parents[2]


def sim_config(tmp_path: Path, which: str = "planar-2link") -> Path:
    """A copy of a shipped planar config on the simulated bus (backend = sim)."""
    family = {"planar-2link": "dynamixel", "planar-3link": "feetech"}[which]
    text = (ROOT / "config" / f"{which}.toml").read_text(encoding="utf-8")
    text = text.replace(f'backend = "{family}"', f'backend = "sim"\nfamily = "{family}"', 1)
    path = tmp_path / f"{which}.toml"
    path.write_text(text, encoding="utf-8")
    return path
