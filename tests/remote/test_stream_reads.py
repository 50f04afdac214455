"""A streamed target costs one read of the joints per control step (issue 24, follow-up).

The server's loop steps the very ``Follow`` of ``Arm.follow()``, which reads the servos back
after every goal (a servo that stopped answering stops the stream). The state the server
publishes is that read-back, not a second read in the same period: counted here on the
simulated wire, packet by packet, while a client streams targets."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from armctl.remote import connect


def _position_reads_and_goal_writes(served: Any) -> tuple[int, int]:
    wire = served.arm.bus.sim
    ids = tuple(served.arm.joints.ids)
    model = served.arm.bus.model_of(ids[0])
    present = model.register("present_position").address
    goal = model.register("goal_position").address
    reads = writes = 0
    for inst in wire.instructions():
        if inst.instruction == "sync_read" and inst.address == present and inst.ids == ids:
            reads += 1
        elif inst.instruction == "sync_write" and inst.address == goal and inst.ids == ids:
            writes += 1
    return reads, writes


def test_a_streamed_target_costs_one_read_per_step(serve_arm: Any) -> None:
    served = serve_arm()
    wire = served.arm.bus.sim
    with connect(served.name, endpoints=[served.endpoint]) as arm:
        lo = np.radians([arm.info["ranges_deg"][n][0] for n in arm.names]) + 0.01
        hi = np.radians([arm.info["ranges_deg"][n][1] for n in arm.names]) - 0.01
        q = np.clip(arm.read_vector(), lo, hi)
        with arm.follow() as f:
            wire.record_trace = True
            wire.clear_trace()
            steps0 = served.server._follow.steps_written
            q[0] = math.radians(25)
            f.set_vector(q)
            f.wait(timeout=10)
            time.sleep(0.2)  # a few steps standing still: those read too
            reads, writes = _position_reads_and_goal_writes(served)
            steps = served.server._follow.steps_written - steps0
        # the stream moved (goals on the wire), every step wrote one goal packet and read the
        # joints once (a step cut off by the window's edges may be counted on one side only)
        assert abs(served.goal_angles()[0] - math.radians(25)) < math.radians(0.5)
        assert steps > 20
        assert abs(writes - steps) <= 1
        assert abs(reads - steps) <= 1, (reads, steps)
        # and the state the client acted on is that read-back: fresh, and where the arm is
        st = arm.state()
        assert np.allclose([st["joints"][n] for n in arm.names],
                           served.arm.read_vector(), atol=math.radians(1))
