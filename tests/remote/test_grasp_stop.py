"""Stop ends a served ``gripper close`` (a grasp) before contact (issue 24, follow-up).

The server's grasp runs with the same step hook as its moves: a stop from any client, even one
without the lease, ends the close at the next control step, and the jaw holds where it was
read. The gripper here closes slowly (``[gripper] speed_deg_s = 10``: its 80 deg travel takes
8 s) on the simulated bus, so a stop lands mid-close, far from the closed end; what happened is
read off the goals on the simulated wire. The delay from the stop to the last goal is measured
by ``scripts/bench_grasp_stop.py``, not asserted here beyond "within a second"."""

from __future__ import annotations

import itertools
import math
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from armctl.errors import MoveInterrupted
from armctl.remote import connect
from tests.remote.conftest import SO101

SPEED_DEG_S = 10.0


def slow_gripper_config(tmp: Path) -> Path:
    cfg = tmp / "so101-slow-gripper.toml"
    cfg.write_text(SO101.read_text() + f"\n[gripper]\nspeed_deg_s = {SPEED_DEG_S}\n")
    return cfg


def gripper_writes(served: Any) -> list[tuple[float, int]]:
    """(time, goal ticks) of every goal written to the gripper servo, off the simulated wire."""
    sid = served.arm.config.gripper.servo_id
    return [(t, g[sid]) for t, g in served.arm.bus.sim.goal_writes() if sid in g]


def test_stop_from_a_second_client_holds_a_grasp_short_of_contact(serve_arm: Any,
                                                                   tmp_path: Path) -> None:
    served = serve_arm(slow_gripper_config(tmp_path))
    g = served.arm.config.gripper
    jm = served.arm.joints
    gi = served.arm.names.index(g.name)
    scale = float(jm.scale[gi])  # ticks per rad
    wire = served.arm.bus.sim
    with connect(served.name, endpoints=[served.endpoint]) as a, \
            connect(served.name, endpoints=[served.endpoint]) as b:
        a.gripper(1.0)  # open: the close has its whole travel ahead
        open_tick = served.goal_ticks()[gi]
        closed_tick = int(jm.to_ticks([g.closed_rad if i == gi else 0.0
                                       for i in range(len(jm.ids))])[gi])
        wire.record_trace = True
        wire.clear_trace()
        errors: list[BaseException] = []
        results: list[Any] = []

        def close() -> None:
            try:
                results.append(a.grasp())
            except BaseException as exc:
                errors.append(exc)

        t = threading.Thread(target=close)
        t.start()
        # 10 deg into the close (1 s at 10 deg/s), 70 deg short of closed
        deadline = time.monotonic() + 10
        while abs(served.goal_ticks()[gi] - open_tick) < math.radians(10) * scale:
            assert time.monotonic() < deadline, "the grasp did not start"
            time.sleep(0.005)
        t_stop = time.monotonic()
        b.stop()  # b holds no lease: stop is always accepted
        t.join(timeout=10)
        assert not t.is_alive()
        assert results == [] and len(errors) == 1, (results, errors)
        assert isinstance(errors[0], MoveInterrupted)
        assert "stop" in errors[0].message and "grasp interrupted" in errors[0].message
        time.sleep(0.5)  # the close would have gone 5 deg further by now
        writes = gripper_writes(served)
        before = [tick for w_t, tick in writes if w_t < t_stop]
        after = [(w_t, tick) for w_t, tick in writes if w_t >= t_stop]
    # the close was on its way: goals toward closed, one per control step
    assert len(before) > 10
    closing = 1 if closed_tick > open_tick else -1
    assert all(closing * (y - x) >= 0 for x, y in itertools.pairwise(before))
    # after the stop: the steps already under way, then the hold, and nothing after the hold
    # (a grasp step is one control period, 20 ms; a loaded machine is given a second)
    assert after, "no hold goal was written"
    assert after[-1][0] - t_stop < 1.0
    held = after[-1][1]
    furthest = max(t for _, t in writes) if closing > 0 else min(t for _, t in writes)
    # it holds where the jaw was read, never past the last goal written toward closed
    assert closing * (held - furthest) <= 0
    assert closing * (held - open_tick) > 0  # and it did not reopen (no lunge back)
    # short of contact: far from closed (70 deg of travel left at the stop, give or take)
    assert abs(closed_tick - held) > math.radians(50) * scale
    assert served.goal_ticks()[gi] == held  # the goal register holds it still
    # and the jaw is there: holding, not still closing
    assert served.present_angles()[gi] == pytest.approx(served.goal_angles()[gi],
                                                        abs=math.radians(1))
