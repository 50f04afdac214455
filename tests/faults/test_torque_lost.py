"""Issue 9: a servo whose torque goes off mid-move (brown-out, reboot, the firmware's own
protection) stops the move within a few control periods, naming the joint; and a supply voltage
outside the servos' rated range refuses motion before anything moves."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armctl.arm.core import TORQUE_CHECK_EVERY, Arm
from armctl.errors import HardwareError, MotionError

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = [ROOT / "config" / "planar-2link.toml", ROOT / "config" / "planar-3link.toml"]


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
def test_a_servo_going_limp_mid_move_stops_it_naming_the_joint(cfg_path: Path) -> None:
    with Arm.from_config(cfg_path, dry_run=True) as arm:
        wire: Any = arm.bus.sim
        elbow_id = arm.config.joint(arm.names[1]).servo_id
        lost_at: list[int] = []

        def on_step(k: int, q: Any) -> None:
            if k == 5:  # a brown-out: RAM back to defaults, torque off
                wire.servo(elbow_id).power_cycle()
                lost_at.append(len(wire.goal_writes()))

        arm.on_step = on_step
        with pytest.raises(MotionError, match=rf"{arm.names[1]!r} \(servo {elbow_id}\) went limp"):
            arm.move_to(np.array([0.12, 0.10]))
        after = len(wire.goal_writes()) - lost_at[0]
        assert after <= TORQUE_CHECK_EVERY  # not the 78 goals streamed to a limp servo before
        assert wire.servo(elbow_id).get("torque_enable") == 0  # nothing switched it back on


@pytest.mark.parametrize("volts", [5.0, 16.0])
def test_a_supply_outside_the_rated_range_refuses_motion(volts: float) -> None:
    with Arm.from_config(CONFIGS[0], dry_run=True) as arm:
        wire: Any = arm.bus.sim
        sid = arm.config.joints[0].servo_id
        wire.servo(sid).set("present_voltage", int(volts * 10))
        wire.clear_trace()
        with pytest.raises(HardwareError, match=rf"servo {sid} .* {volts:.1f} V"):
            arm.move_to(np.array([0.15, 0.08]))
        assert wire.goal_writes() == []
        assert all(s.get("torque_enable") == 0 for s in wire.servos.values())
