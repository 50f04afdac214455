"""A scripted hand for the emulated servos: it turns their horns as a person would, so
calibration and teleop can be tried (and tested) end to end with no arm on the desk.

Two ways of moving, both in encoder ticks (the bus knows nothing of angles or geometry):

* ``calibration_path``: the joints one after the other, each from where it is to the low end of
  its span, then to the high end, then back, at a hand's pace, as the calibration's range step
  asks ("move every joint slowly through its whole range"), and ``nudge`` for the direction
  step ("move it a little in its positive direction");
* ``leader_pose``: a slow, smooth motion of every joint at once inside its span, as a person
  moves a leader arm during teleop.

The hand only turns a servo whose torque is off, or one named ``weak`` (a leader's spring-back
gripper: powered, but held so gently that fingers squeeze it): a real hand cannot turn a servo
that holds its position, and a test that forgot to switch torque off must see the joint not move.
``HandThread`` runs a hand on the wire's (real) clock beside ``armctl sim-bus``, so another
process sees the arm move through the pty.

This is the one scripted hand: ``armctl.teleop.hand.ScriptedHand`` (the teleop and record dry
runs' leader) builds its spans from the arm's joints and moves them with ``leader_pose``.
"""

from __future__ import annotations

import itertools
import math
import threading
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass

from armctl.bus.sim.wire import SimWire

#: a hand's pace along a calibration sweep, ticks per second (about 45 degrees per second on a
#: 4096-tick servo: slow enough for the calibration's table to see every tick range)
SWEEP_TICKS_S = 512.0


@dataclass(frozen=True)
class Span:
    """One joint for the hand: its servo, the ends it may be taken to and its home (ticks).
    ``sense``: which way ``leader_pose``'s motion first turns the horn (+1 towards ``hi``, -1
    towards ``lo``): a joint whose ticks count against its angle then moves as its twin does."""

    servo_id: int
    lo: int
    hi: int
    home: int
    sense: int = 1

    def __post_init__(self) -> None:
        if not self.lo <= self.home <= self.hi:
            raise ValueError(f"servo {self.servo_id}: home {self.home} outside "
                             f"{self.lo}..{self.hi}")
        if self.sense not in (1, -1):
            raise ValueError(f"servo {self.servo_id}: sense {self.sense} is not +1 or -1")


class Hand:
    """Turns the servos of ``wire`` (torque off, or ``weak``). ``spans``: the joints it may
    move."""

    def __init__(self, wire: SimWire, spans: Sequence[Span], weak: Collection[int] = ()) -> None:
        self.wire = wire
        self.spans = list(spans)
        self.weak = frozenset(weak)
        self.skipped: set[int] = set()  # servos it found holding torque (not moved)

    def place(self, targets: dict[int, float]) -> None:
        """Put each servo's horn at ``targets[id]`` ticks, where its torque is off (or it is
        ``weak``)."""
        with self.wire.lock:
            for sid, ticks in targets.items():
                servo = self.wire.servo(sid)
                if servo.torque_on and sid not in self.weak:
                    self.skipped.add(sid)
                    continue
                servo.set("present_position", round(ticks))

    def home(self) -> None:
        self.place({s.servo_id: s.home for s in self.spans})

    def nudge(self, servo_id: int, ticks: int) -> None:
        """Turn one joint by ``ticks`` from where it is (the direction step)."""
        servo = self.wire.servo(servo_id)
        self.place({servo_id: servo.get("present_position") + ticks})

    # -------------------------------------------------------------- the calibration's sweep
    def calibration_path(self, speed: float = SWEEP_TICKS_S
                         ) -> list[tuple[float, dict[int, float]]]:
        return calibration_path(self.spans, speed)

    def sweep(self, sample: Callable[[], object], step_ticks: float = 40.0) -> None:
        """Walk ``calibration_path`` in steps of at most ``step_ticks`` (``sweep_steps``),
        calling ``sample()`` after each step: the calibration's live table reads the servos
        there, as it does while a person moves them."""
        for pose in sweep_steps(self.spans, step_ticks):
            self.place(pose)
            sample()

    # -------------------------------------------------------------- a leader in teleop
    def leader_pose(self, t: float, amplitude: float = 0.35, period_s: float = 6.0
                    ) -> dict[int, float]:
        return leader_pose(self.spans, t, amplitude, period_s)


def calibration_path(spans: Sequence[Span], speed: float = SWEEP_TICKS_S
                     ) -> list[tuple[float, dict[int, float]]]:
    """Waypoints (seconds from the start at ``speed`` ticks/s, {servo: ticks}) of the range
    step: each joint in turn from home to its low end, to its high end, and home again, the
    others held at home."""
    out: list[tuple[float, dict[int, float]]] = []
    t = 0.0
    pose = {s.servo_id: float(s.home) for s in spans}
    out.append((t, dict(pose)))
    for s in spans:
        for target in (s.lo, s.hi, s.home):
            t += abs(target - pose[s.servo_id]) / speed
            pose[s.servo_id] = float(target)
            out.append((t, dict(pose)))
    return out


def sweep_steps(spans: Sequence[Span], step_ticks: float = 40.0) -> Iterator[dict[int, float]]:
    """``calibration_path`` in poses at most ``step_ticks`` apart on any joint: well under half
    a turn, so a reader that unwraps the encoder between two samples never loses count."""
    path = calibration_path(spans)
    for (_, a), (_, b) in itertools.pairwise(path):
        n = max(1, math.ceil(max(abs(b[k] - a[k]) for k in a) / step_ticks))
        for i in range(1, n + 1):
            yield {k: a[k] + (b[k] - a[k]) * i / n for k in a}


def leader_pose(spans: Sequence[Span], t: float, amplitude: float = 0.35,
                period_s: float = 6.0) -> dict[int, float]:
    """Where the hand holds each joint ``t`` seconds in: a sine around the middle of its span
    (``amplitude`` of the half-span, the joints out of phase, each first turning its ``sense``
    way), eased in from home over the first 3 s; always inside every span (a blend of two
    points inside it)."""
    w = math.tau * t / period_s
    ease = 0.5 - 0.5 * math.cos(math.pi * min(1.0, max(t, 0.0) / 3.0))
    out = {}
    n = max(len(spans) - 1, 1)
    for k, s in enumerate(spans):
        mid, half = (s.lo + s.hi) / 2, (s.hi - s.lo) / 2
        motion = mid + s.sense * amplitude * half * math.sin(w + math.pi * k / n) \
            * math.sin(w / 3 + 1)
        out[s.servo_id] = s.home + ease * (motion - s.home)
    return out


class HandThread:
    """A hand moving the leader motion on the wire's clock in the background (``sim-bus
    --hand``), ``hz`` times a second, until ``stop()``."""

    def __init__(self, hand: Hand, hz: float = 50.0,
                 pause: threading.Event | None = None) -> None:
        self.hand = hand
        self.period = 1.0 / hz
        self.pause = pause or threading.Event()  # set: hold still (the hand is told elsewhere)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim-hand", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)

    def _run(self) -> None:
        clock = self.hand.wire.clock
        t0 = clock.now()
        while not self._stop.wait(self.period):
            if not self.pause.is_set():
                self.hand.place(self.hand.leader_pose(clock.now() - t0))


__all__ = ["SWEEP_TICKS_S", "Hand", "HandThread", "Span", "calibration_path", "leader_pose",
           "sweep_steps"]
