"""Physics tests run on the MuJoCo-backed simulator; without the extra they are skipped."""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from armctl.physics import INSTALL_HINT, available
from tests.support.trust import segment_so101


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "kinematic: runs on the kinematic simulator (no MuJoCo)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Without MuJoCo every test here but the ``kinematic`` ones is skipped, saying how to
    install it."""
    if available():
        return
    here = Path(__file__).resolve().parent
    skip = pytest.mark.skip(reason=INSTALL_HINT)
    for item in items:
        inside = here in Path(str(item.fspath)).resolve().parents
        if inside and item.get_closest_marker("kinematic") is None:
            item.add_marker(skip)

ROOT = Path(__file__).resolve().parents[2]
# the segment SO-101 these tests' poses and loads were worked out on (zero: stretched out); the
# URDF arm's MuJoCo model is checked against its kinematics in
# tests/kinematics/test_so101_description.py
SO101 = str(segment_so101())
_REST = re.compile(r"^rest_pose_deg = .*$", re.M)


def so101_text(rest: str = "{}") -> str:
    """The shipped SO-101 config, resting at ``rest`` (default: nothing, so the simulation
    starts stretched out at zero, where gravity loads it most) instead of folded on its stops."""
    text = Path(SO101).read_text()
    assert _REST.search(text), "so101.toml has no rest_pose_deg line any more"
    return _REST.sub(f"rest_pose_deg = {rest}", text)


def so101_config() -> Any:
    """``so101_text()`` loaded."""
    from armctl.config.loader import loads

    return loads(so101_text(), path=Path(SO101))


def so101_file(tmp_path: Path, extra: str = "", rest: str = "{}") -> str:
    path = tmp_path / "so101.toml"
    path.write_text(so101_text(rest) + "\n" + extra + "\n")
    return str(path)


@pytest.fixture
def so101() -> Iterator[tuple[Any, Any]]:
    """The SO-101 on the physical simulation, a 30 mm object between its jaws, holding its
    zero pose (torque on, so it does not fall)."""
    from armctl.arm.core import Arm
    from armctl.physics.mjcf import SceneOptions
    from armctl.physics.world import attach

    cfg = so101_config()
    arm = Arm.from_config(cfg, dry_run=True)
    world = attach(cfg, arm.bus, options=SceneOptions(object_mm=30))
    with arm:
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
        arm.clock.sleep(0.5)
        yield arm, world


def overload_protection_off(arm: Any, servo_id: int = 6) -> None:
    """Clear the overload bit of a Feetech servo's Unloading Condition (19): its firmware then
    no longer drops a hold at 80 % or more for 2 s to its 20 % protective torque. That drop
    makes an STS gripper let go of what it holds, so arms are set up without it, and a gripper
    held at full force then heats until its 70 C cut: the case the grasp and the watch exist for."""
    servo = arm.bus.sim.servo(servo_id)
    servo.set("unloading_condition", servo.get("unloading_condition") & ~32)


def deg(x: float) -> float:
    return math.radians(x)
