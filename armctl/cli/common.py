"""Helpers shared by the arm commands: building the arm from the global options, and saying
clearly when the arm is simulated."""

from __future__ import annotations

import math
import sys
import threading
from collections.abc import Sequence
from types import TracebackType
from typing import TYPE_CHECKING, Any

import typer

from armctl.calibration.gate import calibrate_command, needs_calibrating
from armctl.cli.app import State
from armctl.config.resolve import resolve_config
from armctl.errors import ConfigError, UsageError

# lazy imports: the arm and the plan load numpy (+100 ms measured), which the bus tools that
# share these helpers (scan, ping, status) do not need

if TYPE_CHECKING:
    import numpy as np

    from armctl.arm.core import Arm, Plan
    from armctl.clock import Clock
    from armctl.config.loader import ArmConfig


def load_config(st: State) -> ArmConfig:
    return resolve_config(st.config)


def announce(cfg: ArmConfig, st: State) -> None:
    """Every run on a simulated arm says so (on stderr, so --json stays clean)."""
    if cfg.builtin:
        typer.echo(
            "armctl: using the built-in demo arm on the SIMULATED bus (no hardware); "
            "pass --config FILE for a real arm",
            err=True,
        )
    elif st.dry_run or cfg.bus.backend == "sim":
        why = "--dry-run" if st.dry_run else "backend = sim"
        typer.echo(f"armctl: {cfg.name}: SIMULATED bus ({why}); nothing is written to hardware",
                   err=True)

    if needs_calibrating(cfg) and not (st.dry_run or cfg.bus.backend == "sim"):
        typer.echo(
            f"armctl: warning: {cfg.name} is marked as needing calibration "
            f"(run {calibrate_command(cfg, st.port)})",
            err=True,
        )


def make_arm(st: State, *, clock: Clock | None = None) -> Arm:
    """The arm of the global options. A dry run first reads the real arm's pose (read-only)
    when there is a port, and says where its simulation starts (``StartPose.describe``).
    ``clock``: the view runs a simulated arm in real time."""
    from armctl.arm.connect import (  # here: +10 ms measured (the bus stack: fk needs none)
        dry_run_start,
        trace_printer,
    )
    from armctl.arm.core import Arm  # here: +100 ms measured (numpy: bus tools need none)
    from armctl.physics.world import attach_configured

    cfg = load_config(st)
    if st.physics and not (st.dry_run or cfg.bus.backend == "sim"):
        raise ConfigError("--physics simulates the arm; it needs the simulated bus",
                          hint="add --dry-run (or use a config with backend = 'sim')")
    announce(cfg, st)
    trace = trace_printer(cfg) if st.trace else None
    start = None
    if st.dry_run:
        start = dry_run_start(cfg, st.port, trace=trace)
        typer.echo(f"armctl: {cfg.name}: dry run: {start.describe()}", err=True)
    arm = Arm.from_config(cfg, port=st.port, dry_run=st.dry_run, trace=trace, start=start,
                          clock=clock)
    arm.allow_uncalibrated = st.allow_uncalibrated  # the calibration gate (Arm.require_calibrated)
    if st.physics:
        arm.physics = attach_configured(cfg, arm.bus)
    return arm


def target_mm(cfg: ArmConfig, x: float, y: float, z: float | None) -> list[float]:
    """The Cartesian target in mm: (x, y) for a planar arm, (x, y, z) for a yaw arm, where z is
    required (z = 0 is the table: never a default)."""

    if cfg.kind == "yaw":
        if z is None:
            raise UsageError(
                f"{cfg.name} is a 3-D (yaw) arm: the target needs a height",
                hint="give --z HEIGHT in mm (above the base)",
            )
        return [x, y, z]
    if z is not None:
        raise UsageError(
            f"{cfg.name} is a planar arm: --z does not apply", hint="give x y only"
        )
    return [x, y]


def deg(values: Sequence[float]) -> list[float]:
    return [round(math.degrees(v), 3) for v in values]


def posture(cfg: ArmConfig, q: Sequence[float] | np.ndarray) -> dict[str, Any]:
    """The arm's posture for joint vector ``q``: the elbow's side (the second planar joint:
    negative is "up", as ``--elbow`` counts it) and, with three planar joints, the tool pitch."""

    from armctl.plan.model import (
        pose_numbers,  # here: +100 ms measured (numpy: bus tools need none)
    )

    e, pitch = pose_numbers(cfg, q)
    out: dict[str, Any] = {}
    if e is not None:
        out["elbow"] = "straight" if abs(e) < 1e-6 else "up" if e < 0 else "down"
    if pitch is not None:
        out["pitch_deg"] = round(math.degrees(pitch), 3)
    return out


def posture_text(p: dict[str, Any]) -> str:
    parts = [f"elbow {p['elbow']}"] if "elbow" in p else []
    if "pitch_deg" in p:
        parts.append(f"tool pitch {p['pitch_deg']:.1f} deg")
    return ", ".join(parts) or "-"


def plan_report(plan: Plan, arm: Arm) -> tuple[dict[str, Any], str]:
    """The plan as JSON data and as text: posture, duration, goal angles and ticks per joint,
    tip; for a dry run, where it starts and why. Printed before the move starts."""
    goal = plan.goal
    start_posture, goal_posture = posture(arm.config, plan.start), posture(arm.config, goal)
    data: dict[str, Any] = {
        "arm": arm.config.name,
        "simulated": arm.simulated,
        "path": plan.kind,
        "duration_s": round(plan.path.duration, 4),
        "steps": plan.path.steps - 1,
        "posture": {"start": start_posture, "goal": goal_posture},
        "joints": {
            n: {"start_deg": round(math.degrees(a0), 3), "goal_deg": round(math.degrees(a), 3),
                "goal_ticks": int(t), "servo_id": sid}
            for n, a0, a, t, sid in zip(plan.names, plan.start, goal, plan.ticks[-1], plan.ids,
                                        strict=True)
        },
        "tip_mm": [round(v * 1000, 3) for v in arm.tip(goal)],
        "notes": list(plan.notes),
    }
    if plan.target is not None:
        data["target_mm"] = [round(v * 1000, 3) for v in plan.target]
    if arm.start_pose is not None:
        data["dry_run_start"] = arm.start_pose.as_dict()
    lines = [
        f"plan: {plan.kind} path, {plan.path.steps - 1} steps, {plan.path.duration:.2f} s; "
        f"tip -> ({', '.join(f'{v:.1f}' for v in data['tip_mm'])}) mm"
    ]
    if goal_posture:
        change = ("" if start_posture == goal_posture
                  else f" (from {posture_text(start_posture)})")
        lines.append(f"  posture: {posture_text(goal_posture)}{change}")
    for n, j in data["joints"].items():
        lines.append(
            f"  {n:<14} {j['start_deg']:8.2f} -> {j['goal_deg']:8.2f} deg   "
            f"goal {j['goal_ticks']:5d} ticks (id {j['servo_id']})"
        )
    lines.extend(f"  note: {n}" for n in plan.notes)
    return data, "\n".join(lines)


class MoveProgress:
    """A progress bar on stderr while a plan streams (steps sent, time into the move).

    ``for_terminal`` gives one only when stderr is a terminal: a log or a pipe gets the plan and
    the result, not a redrawn bar. The control loop only stores the step it reached (the arm's
    ``on_step``); a separate thread draws about ten times a second. Terminal output can block
    (a slow link, a paused terminal): it must never hold up the stream of goals, whose timing
    is the arm's speed limit.
    """

    PERIOD_S = 0.1

    def __init__(self, arm: Arm, plan: Plan) -> None:
        self.arm = arm
        self.times = plan.path.times
        self.total = max(plan.path.steps - 1, 1)
        span = float(self.times[-1]) if len(self.times) else 0.0
        self._bar: Any = typer.progressbar(
            length=self.total, label="moving", file=sys.stderr, show_eta=False, show_pos=True,
            item_show_func=lambda k: None if k is None else f"{self.times[k]:.2f}/{span:.2f} s",
        )
        self._reached = 0
        self._drawn = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._draw_until_stopped, name="move-progress",
                                        daemon=True)

    @classmethod
    def for_terminal(cls, arm: Arm, plan: Plan) -> MoveProgress | _NoProgress:
        isatty = getattr(sys.stderr, "isatty", None)
        if plan.path.steps < 2 or not (callable(isatty) and isatty()):
            return _NoProgress()
        return cls(arm, plan)

    def _step(self, k: int, q: Any) -> None:
        self._reached = k  # the control loop's only cost: one store

    def _draw(self) -> None:
        k = self._reached
        if k > self._drawn:
            self._bar.current_item = k
            self._bar.update(k - self._drawn)
            self._drawn = k

    def _draw_until_stopped(self) -> None:
        while not self._stop.wait(self.PERIOD_S):
            self._draw()

    def __enter__(self) -> MoveProgress:
        self._bar.__enter__()
        self.arm.on_step = self._step
        self._thread.start()
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.arm.on_step = None
        self._stop.set()
        self._thread.join(timeout=1.0)
        if not self._thread.is_alive():
            self._draw()  # where it got to: the end, or the step it was interrupted at
            self._bar.__exit__(et, ev, tb)  # ends the bar's line, so an error starts on its own


class _NoProgress:
    def __enter__(self) -> _NoProgress:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: TracebackType | None) -> None:
        return None
