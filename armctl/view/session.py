"""The arm behind the live view: what it reads, what is planned, what runs, and Stop.

Everything here is browser-free (the page in ``armctl.view.server`` only draws this state and
calls these methods), so the rules are the CLI's own:

* planning goes through the ``Arm``'s ``plan_*`` methods, which read the servos and check every
  sample (ranges, workspace, speed and step limits) before anything is sent; nothing reaches the
  wire while a target is only planned;
* ``move`` runs the last plan with ``Arm.execute``, which refuses if the arm moved since it was
  planned, and streams it exactly as ``armctl move-to-xy`` would;
* ``stop`` holds the arm at once: the goal becomes where the servos are now, and a move in
  progress ends through the same path as Ctrl-C in the CLI (hold, then report how far it got).

One thread polls the servos for the drawing; a move runs in its own thread. The bus is
thread-safe (one lock per bus), so a poll and a control step never interleave within a packet.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from armctl.choices import PATHS, one_of
from armctl.errors import ArmError, MoveInterrupted

if TYPE_CHECKING:
    from armctl.arm.core import Arm, Plan

log = logging.getLogger(__name__)


class StopPressed(KeyboardInterrupt):
    """Raised inside a running move when Stop is pressed.

    A ``KeyboardInterrupt`` on purpose: ``Arm.execute`` answers it exactly as it answers Ctrl-C
    (write the hold goal where the servos are, then raise ``MoveInterrupted``), so Stop in the
    browser and Ctrl-C on a terminal end a move the same way.
    """


@dataclass(frozen=True)
class ServoReport:
    """One servo's health as the page shows it (``None`` where the model reports nothing)."""

    joint: str
    servo_id: int
    temperature: float | None = None
    load: float | None = None
    voltage: float | None = None
    torque: bool | None = None
    flags: tuple[str, ...] = ()
    error: str | None = None


@dataclass
class Snapshot:
    """What the page draws, taken under the session's lock."""

    q: np.ndarray | None
    read_error: str | None
    plan: Plan | None
    message: str
    moving: bool
    servos: list[ServoReport] = field(default_factory=list)
    other_host: str | None = None  # another program moving the arm (shared bus)
    following: str | None = None  # read-only: "following <command> pid N, read-only"
    stale: str | None = None  # following: why the pose shown is not the arm's pose now
    followed_path: np.ndarray | None = None  # following: the owner's planned path (angles)


class ViewSession:
    """The arm, shared between the page's clients (one arm, one plan, one move at a time)."""

    #: True for a view that follows another process (``armctl.view.follow``): no Move here
    read_only = False

    def __init__(
        self,
        arm: Arm,
        *,
        poll_hz: float = 10.0,
        status_period: float = 2.0,
        history_s: float = 30.0,
    ) -> None:
        self.arm = arm
        self.poll_period = 1.0 / poll_hz
        self.status_period = status_period
        self._lock = threading.RLock()
        self._q: np.ndarray | None = None
        self._read_error: str | None = None
        self._plan: Plan | None = None
        self._message = "nothing planned: move a slider or drag the tip target"
        self._servos: list[ServoReport] = []
        self.history: deque[tuple[float, np.ndarray]] = deque(
            maxlen=max(2, int(history_s * poll_hz))
        )
        self._t0 = time.monotonic()
        self._stop_pressed = threading.Event()
        self._closing = threading.Event()
        self._move_thread: threading.Thread | None = None
        self._poll_thread: threading.Thread | None = None
        self._last_status = -math.inf
        self.listeners: list[Callable[[], None]] = []
        # another host on the bus (``armctl view --share``): why a move must wait, or None
        self.busy: Callable[[], str | None] | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Read the arm once (so the first page shows it), then poll in the background."""
        self.poll_once(status=True)
        self._poll_thread = threading.Thread(target=self._poll_loop, name="armctl-view-poll",
                                             daemon=True)
        self._poll_thread.start()

    def close(self) -> None:
        """Stop polling; a move still running is stopped (held) first."""
        if self.moving:
            self.stop()
        self._closing.set()
        for t in (self._move_thread, self._poll_thread):
            if t is not None and t is not threading.current_thread():
                t.join(timeout=5.0)

    # ------------------------------------------------------------------ state
    @property
    def moving(self) -> bool:
        t = self._move_thread
        return t is not None and t.is_alive()

    def snapshot(self) -> Snapshot:
        with self._lock:
            return Snapshot(
                q=None if self._q is None else self._q.copy(),
                read_error=self._read_error,
                plan=self._plan,
                message=self._message,
                moving=self.moving,
                servos=list(self._servos),
                other_host=self.busy() if self.busy is not None else None,
            )

    def _set_message(self, text: str) -> None:
        with self._lock:
            self._message = text
        self._notify()

    def _notify(self) -> None:
        for cb in list(self.listeners):
            try:
                cb()
            except Exception:  # a drawing bug must not stop the arm's bookkeeping
                log.exception("view listener failed")

    # ------------------------------------------------------------------ reading
    def poll_once(self, *, status: bool = False) -> None:
        """Read the present positions (and, every ``status_period``, each servo's health)."""
        try:
            q = self.arm.read_vector()
        except ArmError as exc:
            with self._lock:
                self._read_error = str(exc)
        else:
            with self._lock:
                self._q = q
                self._read_error = None
                self.history.append((time.monotonic() - self._t0, q))
        now = time.monotonic()
        # health reads take several packets per servo: not during a move (they would delay
        # the control loop's packets), and not more often than every status_period
        if status or (not self.moving and now - self._last_status >= self.status_period):
            self._last_status = now
            reports = self.read_servos()
            with self._lock:
                self._servos = reports
        self._notify()

    def read_servos(self) -> list[ServoReport]:
        out: list[ServoReport] = []
        for j in self.arm.config.joints:
            try:
                st = self.arm.bus.read_status(j.servo_id)
            except ArmError as exc:
                out.append(ServoReport(j.name, j.servo_id, error=str(exc)))
                continue
            out.append(ServoReport(j.name, j.servo_id, temperature=st.temperature, load=st.load,
                                   voltage=st.voltage, torque=st.torque_enabled,
                                   flags=tuple(st.error_flags)))
        return out

    def _poll_loop(self) -> None:
        while not self._closing.wait(self.poll_period):
            try:
                self.poll_once()
            except Exception:  # keep drawing; the error is logged, the arm is not touched
                log.exception("view poll failed")

    # ------------------------------------------------------------------ planning
    def plan_joints(self, targets: Mapping[str, float]) -> Plan | None:
        """Plan a joint-space move to ``targets`` (rad); a refusal is kept as the message."""
        return self._plan_with(lambda: self.arm.plan_move_joints(dict(targets)))

    def plan_tip(self, target: Sequence[float], *, path: str = "line") -> Plan | None:
        """Plan a tip move to ``target`` (m), straight line or joint space."""

        shape = one_of(path, PATHS) or "line"
        return self._plan_with(lambda: self.arm.plan_move_to(list(target), path=shape))

    def _plan_with(self, make: Callable[[], Plan]) -> Plan | None:
        if self.moving:
            self._set_message("refused: a move is running (press Stop first)")
            return None
        try:
            plan = make()
        except ArmError as exc:
            with self._lock:
                self._plan = None
                self._message = f"refused: {exc}"
            self._notify()
            return None
        with self._lock:
            self._plan = plan
            self._message = describe(plan, self.arm) + "; press Move to run it"
        self._notify()
        return plan

    def clear_plan(self) -> None:
        with self._lock:
            self._plan = None
            self._message = "nothing planned"
        self._notify()

    # ------------------------------------------------------------------ moving
    def move(self) -> bool:
        """Run the last plan (in the background). False, with the reason shown, if refused."""
        other = self.busy() if self.busy is not None else None
        with self._lock:
            plan = self._plan
            if other is not None:
                self._message = f"refused: {other}"
                plan = None
            elif self.moving:
                self._message = "refused: a move is already running"
                plan = None
            elif plan is None:
                self._message = "refused: nothing is planned (move a slider or the tip target)"
            else:
                self._stop_pressed.clear()
                self._message = "moving: " + describe(plan, self.arm)
                self._move_thread = threading.Thread(target=self._run, args=(plan,),
                                                     name="armctl-view-move", daemon=True)
                self._move_thread.start()
        self._notify()
        return plan is not None

    def _on_step(self, k: int, angles: np.ndarray) -> None:
        if self._stop_pressed.is_set():
            raise StopPressed

    def _run(self, plan: Plan) -> None:
        self.arm.on_step = self._on_step
        try:
            result = self.arm.execute(plan)
        except MoveInterrupted as exc:
            text = f"stopped: {exc}"
        except ArmError as exc:
            # after Stop the servos hold short of the goal, so the arrival wait gives up: that is
            # the stop working, not a refusal
            text = (f"stopped (Stop pressed): {exc}" if self._stop_pressed.is_set()
                    else f"refused: {exc}")
        except Exception as exc:  # a bug: say so on the page rather than die silently
            log.exception("move failed")
            text = f"failed: {exc}"
        else:
            tip = ", ".join(f"{v * 1000:.1f}" for v in self.arm.tip(result.final))
            text = f"{'arrived' if result.arrived else 'stopped'}: tip at ({tip}) mm"
        finally:
            self.arm.on_step = None
        with self._lock:
            self._plan = None
            self._message = text
        self.poll_once(status=True)

    def stop(self) -> str:
        """Hold the arm where it is now; a running move ends as after Ctrl-C."""
        self._stop_pressed.set()
        text = "stopped: holding where the arm is"
        try:
            # the raw present ticks, not angles checked against the ranges: holding where the
            # horn is is right even for a servo resting outside its range
            hold = self.arm.bus.read_positions(list(self.arm.joints.ids))
            # goal = present, then torque on: the vendor's order, so the horn does not jump
            self.arm.bus.engage(hold)
        except ArmError as exc:
            text = f"stop: could not write the hold goal: {exc}"
        with self._lock:
            if not self._message.startswith("stopped"):
                self._message = text
            self._plan = None
        self._notify()
        return text


def describe(plan: Plan, arm: Arm) -> str:
    """One line for a plan: its shape, length, duration and where the tip ends up."""
    tip = ", ".join(f"{v * 1000:.1f}" for v in arm.tip(plan.goal))
    return (f"{plan.kind} path, {plan.path.steps - 1} steps, {plan.path.duration:.2f} s, "
            f"tip -> ({tip}) mm")
