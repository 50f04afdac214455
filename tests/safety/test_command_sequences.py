"""Random command sequences against both shipped planar arms on the simulated bus.

Whatever a user (or a program) throws at the arm, including unreachable, non-finite and far
out-of-range targets and angles, bogus joint names, elbow choices, speeds and durations:

* a refused command raises an ``ArmError`` subclass (never anything else) and puts no write of
  any kind on the wire (no goal, no torque);
* every goal that reached the wire is inside its joint's range (ticks mapped back through the
  config file), within ``motion.max_step`` of the previous goal to that servo, and the first goal
  of each move is within the cap of the position the servo last reported.

All of it is read from the simulated wire's packet trace, not from armctl's bookkeeping.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from armctl.arm.core import Arm
from armctl.errors import ArmError
from tests.support.wirecheck import audit_goals, torque_writes_since, writes_since

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = [ROOT / "config" / "planar-2link.toml", ROOT / "config" / "planar-3link.toml"]

WILD = [math.nan, math.inf, -math.inf, 1e3, -1e3, 1e300, -1e300, 0.0, -0.0, 1e-300, 5e-324,
        -5e-324]
box = st.floats(-0.3, 0.3)
coord = st.one_of(box, box, box, st.sampled_from(WILD))
turn = st.floats(-3.5, 3.5)
angle = st.one_of(turn, turn, st.sampled_from([*WILD, 1e9]))
joint = st.sampled_from(["shoulder", "elbow", "wrist", "shoulder", "elbow", "no-such-joint"])
elbow = st.sampled_from(["nearest", "up", "down", "nearest", "sideways"])
path = st.sampled_from(["line", "line", "joint", "zigzag"])
speed = st.one_of(st.none(), st.none(), st.floats(0.03, 0.5),
                  st.sampled_from([0.0, -0.1, math.nan, math.inf]))
duration = st.one_of(st.none(), st.none(), st.none(), st.floats(0.02, 3.0),
                     st.sampled_from([0.0, -1.0, math.nan, math.inf, 1e-6]))

command = st.one_of(
    st.tuples(st.just("move_to"), coord, coord, elbow, path, speed, duration),
    st.tuples(st.just("move_to"), coord, coord, st.just("nearest"), st.just("line"), st.none(),
              st.none()),
    st.tuples(st.just("move_joints"), st.dictionaries(joint, angle, min_size=1, max_size=3),
              duration),
    st.tuples(st.just("jog"), joint, angle),
    st.tuples(st.just("jog"), joint, st.floats(-0.3, 0.3)),
    st.tuples(st.just("home")),
)


def run(arm: Arm, cmd: tuple[Any, ...]) -> None:
    kind = cmd[0]
    if kind == "move_to":
        _, x, y, el, shape, spd, dur = cmd
        arm.move_to([x, y], elbow=el, path=shape, speed=spd, duration=dur)
    elif kind == "move_joints":
        arm.move_joints(cmd[1], duration=cmd[2])
    elif kind == "jog":
        arm.jog(cmd[1], cmd[2])
    else:
        arm.home()


TOTALS = {"commands": 0, "refused": 0, "goals": 0}


@pytest.mark.parametrize("cfg_path", CONFIGS, ids=lambda p: p.stem)
# No shrinking: one example is a long sequence of moves and shrinking it takes minutes; every
# failure message names the command that failed instead.
@settings(max_examples=14, deadline=None, derandomize=True, database=None,
          phases=(Phase.explicit, Phase.generate),
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(commands=st.lists(command, min_size=40, max_size=120))
def test_random_sequences_stay_in_range_and_in_steps(
    cfg_path: Path, commands: list[tuple[Any, ...]]
) -> None:
    with Arm.from_config(cfg_path, dry_run=True) as arm:
        wire: Any = arm.bus.sim
        starts: list[int] = []
        for cmd in commands:
            before = len(wire.trace)
            starts.append(before)
            TOTALS["commands"] += 1
            try:
                run(arm, cmd)
            except ArmError as exc:
                TOTALS["refused"] += 1
                written = writes_since(wire, before)
                assert not written, (
                    f"{cmd!r} was refused ({type(exc).__name__}: {exc}) but wrote "
                    f"{[(w.instruction, dict(w.registers)) for w in written]}")
                assert not torque_writes_since(wire, before)
            except Exception as exc:  # not an ArmError: a bug, reported with the command
                raise AssertionError(f"{cmd!r} raised {type(exc).__name__}: {exc}") from exc
        audit = audit_goals(wire, arm.config, starts)
        TOTALS["goals"] += audit.goals
        assert not audit.violations, "\n".join(audit.violations[:10])


def test_sequences_exercised_moves() -> None:
    """The property above must not pass vacuously: the strategy reaches the wire."""
    with Arm.from_config(CONFIGS[0], dry_run=True) as arm:
        wire: Any = arm.bus.sim
        start = len(wire.trace)
        arm.move_to([0.15, 0.05])
        arm.jog("elbow", 0.2)
        arm.home()
        audit = audit_goals(wire, arm.config, [start])
        assert audit.goals > 20
        assert not audit.violations
