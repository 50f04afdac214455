"""Fixtures: the shipped arm configs, on the simulated bus."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.support.calibration import ROOT, so101_segments


@pytest.fixture
def so101_file(tmp_path: Path) -> Path:
    """The shipped SO-101 config, on the simulated bus (backend = sim, family = feetech)."""
    text = (ROOT / "config" / "so101.toml").read_text()
    text = text.replace('backend = "feetech"', 'backend = "sim"\nfamily = "feetech"')
    p = tmp_path / "so101.toml"
    p.write_text(text)
    return p


@pytest.fixture
def so101_segments_file(so101_file: Path) -> Path:
    """``so101_file`` with its geometry as segments (``tests.support.calibration``)."""
    so101_file.write_text(so101_segments(so101_file.read_text()))
    return so101_file


@pytest.fixture
def koch_file(tmp_path: Path) -> Path:
    text = (ROOT / "config" / "koch.toml").read_text()
    text = text.replace('backend = "dynamixel"', 'backend = "sim"\nfamily = "dynamixel"')
    p = tmp_path / "koch.toml"
    p.write_text(text)
    return p


