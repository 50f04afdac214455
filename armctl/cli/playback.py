"""Playing a recording (a CSV take or a dataset episode) on the arm of the global options: the
one body ``replay`` and ``replay DATASET --episode K`` share, so neither command module imports
the other."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import typer

from armctl.cli.app import emit
from armctl.cli.common import MoveProgress, make_arm
from armctl.cli.plot import plot_plan
from armctl.record import replay as replaymod


def play(st: Any, rec: Any, label: str, speed: float, plot: Path | None) -> None:
    """Replay ``rec`` (an ``armctl.record.take.Recording``) on the arm of the global options."""

    with make_arm(st) as arm:
        arm.require_calibrated()
        rp = replaymod.plan_replay(arm, rec, speed)
        data: dict[str, Any] = {
            "arm": arm.config.name, "simulated": arm.simulated, "samples": len(rec.times),
            "approach_s": round(rp.approach.path.duration, 3),
            "replay_s": round(rp.replay.path.duration, 3),
            "recorded_s": round(rp.recorded_seconds, 3), "slowed": rp.slowed,
            "steps": rp.replay.path.steps - 1,
        }
        text = (f"replay of {label}: {len(rec.times)} samples; approach "
                f"{rp.approach.path.duration:.2f} s, then {rp.replay.path.duration:.2f} s "
                f"({rp.replay.path.steps - 1} steps; recorded pace {rp.recorded_seconds:.2f} s"
                + (", slowed where it was faster than the limits)" if rp.slowed else ")"))
        if plot is not None:
            plot_plan(arm, rp.replay, plot)
            data["plot"] = str(plot)
            text += f"\n  plot written to {plot}"
        # as every move: the plan is shown before the first goal (an interrupted or failed
        # replay still shows what was planned), a progress bar on a terminal while it plays
        typer.echo(text, err=st.json)
        for plan in (rp.approach, rp.replay):
            with MoveProgress.for_terminal(arm, plan):
                result = arm.execute(plan)
        data["arrived"] = result.arrived
        data["final_deg"] = {n: round(math.degrees(v), 3)
                             for n, v in zip(arm.names, result.final, strict=True)}
    emit(st, data, ("arrived" if result.arrived else "stopped") + (
        " (simulated)" if arm.simulated else ""))
