"""Random sessions with a hand in them, on a yaw arm (SO-101) and a planar arm: torque off, the
limp arm turned by hand, torque back on (``torque on`` does what the CLI does), moves, jogs and the
gripper. Audited from the simulated wire's trace:

* every goal is inside its joint's range;
* whenever torque comes on, the servo's goal register (the last goal written to it) is within the
  per-step cap of where it last reported being: torque on never drives a horn somewhere;
* while torque stays on, consecutive goals to a servo are within the cap.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from armctl.arm.core import Arm
from armctl.errors import ArmError
from tests.support.wirecheck import WRITES, Rx, Tx, joint_limits, models_of, walk

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = [ROOT / "config" / "so101.toml", ROOT / "config" / "planar-3link.toml"]

hand = st.tuples(st.just("hand"), st.integers(1, 6), st.integers(-400, 400))
command = st.one_of(
    hand, hand,
    st.tuples(st.just("torque_off")),
    st.tuples(st.just("torque_on")),
    st.tuples(st.just("move_to"), st.floats(-0.05, 0.3), st.floats(-0.2, 0.2),
              st.floats(0.0, 0.3)),
    st.tuples(st.just("jog"), st.integers(0, 5), st.floats(-0.4, 0.4)),
    st.tuples(st.just("gripper"), st.floats(-0.2, 1.2)),
    st.tuples(st.just("home")),
)


def run(arm: Arm, cmd: tuple[Any, ...]) -> None:
    kind = cmd[0]
    ids = list(arm.joints.ids)
    wire: Any = arm.bus.sim  # type: ignore[attr-defined]
    if kind == "hand":
        sid = ids[(cmd[1] - 1) % len(ids)]
        if not wire.servos[sid].get("torque_enable"):
            wire.servos[sid].turn_by_hand(cmd[2])
    elif kind == "torque_off":
        arm.bus.set_torque(ids, False)
    elif kind == "torque_on":
        arm.bus.engage(arm.joints.hold_ticks(arm.read_vector()))
    elif kind == "move_to":
        target = [cmd[1], cmd[2], cmd[3]] if arm.config.kind == "yaw" else [cmd[1], cmd[2]]
        arm.move_to(target)
    elif kind == "jog":
        arm.jog(arm.names[cmd[1] % len(arm.names)], cmd[2])
    elif kind == "gripper":
        arm.gripper(cmd[1])
    else:
        arm.home()


def audit(wire: Any, arm: Arm) -> list[str]:
    limits = joint_limits(arm.config)
    models = models_of(wire)
    cap = arm.config.motion.max_step
    present: dict[int, int] = {}
    goal: dict[int, int] = {}
    torque: dict[int, bool] = {}
    pending: tuple[int, int] | None = None
    bad: list[str] = []
    for e in walk(wire):
        if isinstance(e, Rx):
            model = models.get(e.servo_id)
            if model is None or pending is None or e.error & 0x7F:
                continue
            reg = model.registers["present_position"]
            off = reg.address - pending[0]
            if off >= 0 and off + reg.size <= min(pending[1], len(e.params)):
                present[e.servo_id] = reg.decode(e.params[off:off + reg.size], model.big_endian)
            continue
        assert isinstance(e, Tx)
        inst = e.inst
        if inst.instruction in ("read", "sync_read") and inst.address is not None:
            pending = (inst.address, inst.size or 0)
            continue
        if inst.instruction not in WRITES:
            continue
        for sid, regs in inst.registers.items():
            lim = limits[sid]
            cap_ticks = cap * lim.ticks_per_rad + 1.0
            if "goal_position" in regs:
                g = regs["goal_position"]
                if not lim.lo_ticks <= g <= lim.hi_ticks:
                    bad.append(f"trace[{e.index}]: {lim.name} goal {g} outside range")
                if torque.get(sid) and sid in goal and abs(g - goal[sid]) > cap_ticks:
                    bad.append(f"trace[{e.index}]: {lim.name} goal jumps {g - goal[sid]} ticks "
                               "with torque on")
                goal[sid] = g
                if models[sid].vendor == "feetech":
                    torque[sid] = True  # an STS goal switches torque on: same check as below
                    regs = {**regs, "torque_enable": 1}
            switching_on = bool(regs.get("torque_enable")) and not torque.get(sid, False)
            feetech_goal = bool(regs.get("torque_enable")) and "goal_position" in regs
            if switching_on or feetech_goal:
                here = present.get(sid)
                g = goal.get(sid)
                if here is None or g is None:
                    bad.append(f"trace[{e.index}]: {lim.name}: torque on with no goal or "
                               "no present position read before it")
                elif abs(g - here) > cap_ticks:
                    bad.append(f"trace[{e.index}]: {lim.name}: torque on with the goal {g} "
                               f"{g - here} ticks from the present {here}")
            if "torque_enable" in regs:
                torque[sid] = bool(regs["torque_enable"])
    return bad


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
@settings(max_examples=6, deadline=None, derandomize=True, database=None,
          phases=(Phase.explicit, Phase.generate),
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(commands=st.lists(command, min_size=20, max_size=60))
def test_hand_moves_and_torque_on_never_drive_a_horn(
    cfg_path: Path, commands: list[tuple[Any, ...]]
) -> None:
    with Arm.from_config(cfg_path, dry_run=True) as arm:
        wire: Any = arm.bus.sim  # type: ignore[attr-defined]
        arm.bus.set_torque(list(arm.joints.ids), False)  # as found on a fresh arm: limp
        for cmd in commands:
            # refusals are audited elsewhere; here: what did reach the wire
            with contextlib.suppress(ArmError):
                run(arm, cmd)
        bad = audit(wire, arm)
        assert not bad, "\n".join(bad[:10])


def test_the_audit_catches_torque_on_toward_an_old_goal() -> None:
    """The audit is not vacuous: the old `torque on` (torque only) is caught."""
    with Arm.from_config(CONFIGS[1], dry_run=True) as arm:
        wire: Any = arm.bus.sim  # type: ignore[attr-defined]
        arm.jog("shoulder", math.radians(10))
        arm.bus.set_torque([1], False)
        wire.servos[1].turn_by_hand(-500)
        arm.read_vector()
        arm.bus.set_torque([1], True)  # no hold goal first
        assert any("torque on with the goal" in b for b in audit(wire, arm))
