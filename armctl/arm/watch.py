"""Watching the servos: temperature, load and voltage, read during every move and hold.

Why: a servo protects itself only at its firmware's limits (an STS3215 at 70 C, and at 7.4 V a
stalled one never gets there, so it just cooks), and a blocked move drives into the obstacle
until the move times out. armctl reads each servo's health at a low rate, interleaved in the
control loop (one servo's load, voltage and temperature in one short read, in turn, at most
``rate_hz`` reads a second: the loop's own position read is untouched), and compares it with the
thresholds of the servo's model (its control table's ``[watch]``), overridable in the config's
``[watch]``:

* past a warning threshold it says so, once, naming the servo;
* past an action threshold it acts before the firmware would (``action``): ``stop`` the move
  (the arm holds where it is, and the command fails naming the servo), ``lower`` the servo's
  force limit (halved, down to 10 %), or ``limp`` (that servo's torque off);
* a stall (a joint ``STALL_LAG`` behind its goal with its load at the action threshold, for
  ``stall_cycles`` control cycles in a row; checked from the loop's own position read, with one
  extra load read only for a lagging joint) stops the move at once, naming the joint; no
  further goal is written toward the obstacle.

The watch also owns the loop's other periodic read, the torque check (a servo whose torque went
off behind the controller's back: a brown-out, a reboot, the firmware's own protection; it would
ignore its goals and lunge toward the newest one when torque came back), so that a control cycle
carries at most one periodic read: every ``TORQUE_CHECK_EVERY`` control periods the torque of
every servo in one sync read, and the health reads in the periods between (one is put off by a
period when it falls on a torque check). The two are not one block read: on Dynamixel X the span
from torque_enable (64) to present_temperature (146) is 83 bytes, past the 64-byte block
``Bus.read_registers`` reads in one go, so it would become four reads.

Moves, their arrival wait and holds call ``cycle`` once a control period (``Arm.execute``,
``Arm.hold``, ``Follow.step``); teleop, whose loop runs much faster than the control rate, asks
``torque_due`` / ``stream_torque`` and ``next_health`` /
``stream_health`` by the clock instead and checks stalls on its read-backs
(``stall_step``).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from armctl.arm.grasp import full_scale, limit_register, set_force
from armctl.bus.models import model_by_name
from armctl.errors import MotionError, UnsupportedError

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.clock import Clock
    from armctl.config.loader import ArmConfig
    from armctl.config.physics import WatchSettings
    from armctl.plan.joints import JointMap


class Watched(Protocol):
    """What a watch needs of the arm it watches (an ``Arm``): its config, clock, bus and joint
    map, the gripper's held grasp goals, and the two public ways to stop: ``check_torque``
    (raise if a servo went limp) and ``hold_here``. A Protocol, so this module does not import
    the Arm that owns it."""

    config: ArmConfig
    clock: Clock
    bus: Bus
    joints: JointMap
    grasp_hold: dict[int, int] | None

    def check_torque(self, ids: list[int], sent: int, total: int) -> None: ...
    def hold_here(self) -> str: ...

STALL_LAG = math.radians(3.0)
#: the torque check's period, in control periods (issue 9: a limp servo stops a move within a
#: few periods; a goal write switches a Feetech servo's torque back on, hiding the loss, so the
#: check reads before the next goal)
TORQUE_CHECK_EVERY = 3
LOWER_EVERY_S = 30.0  # "lower" acts again only after this long, if still past the threshold
MIN_FORCE = 0.10
_HEALTH = ("present_load", "present_voltage", "present_temperature")


class WatchStop(MotionError):
    """The watch stopped a move or a hold (a stall, or an action threshold with ``stop``)."""


@dataclass(frozen=True)
class Thresholds:
    temperature_warn: float
    temperature_act: float
    load_warn: float
    load_act: float
    voltage_warn: float


@dataclass(frozen=True)
class Health:
    servo_id: int
    load: float | None  # percent of stall torque, signed
    voltage: float | None
    temperature: float | None
    flags: tuple[str, ...]


def thresholds_for(model: str, settings: WatchSettings) -> Thresholds:
    table = model_by_name(model).watch
    temp_max = model_by_name(model).temperature_max or 70.0

    def pick(key: str, default: float) -> float:
        override = getattr(settings, key)
        return float(override) if override is not None else float(table.get(key, default))

    return Thresholds(
        temperature_warn=pick("temperature_warn_c", temp_max - 15),
        temperature_act=pick("temperature_act_c", temp_max - 8),
        load_warn=pick("load_warn_pct", 80.0),
        load_act=pick("load_act_pct", 95.0),
        voltage_warn=pick("voltage_warn_v", 0.0),
    )


def read_health(bus: Bus, servo_id: int) -> Health:
    """Load, voltage and temperature of one servo in one read (they sit together, or nearly),
    each checked against what its register can mean, and the alarms in the reply's error byte."""
    values, error = bus.read_units(servo_id, _HEALTH, "health read")
    if not values:
        return Health(servo_id, None, None, None, ())
    flags = tuple(f for f in bus.error_flags(servo_id, error) if f != "hardware_alert")
    return Health(servo_id, values.get("present_load"), values.get("present_voltage"),
                  values.get("present_temperature"), flags)


class Watch:
    """One arm's watch; ``Arm.execute`` and ``Arm.hold`` call ``cycle`` every control period."""

    def __init__(self, arm: Watched, notify: Callable[[str], None] | None = None) -> None:
        self.arm = arm
        self.settings = arm.config.watch
        self.notify = notify or _stderr
        self.servos = [(j.name, j.servo_id, thresholds_for(j.model, self.settings))
                       for j in arm.config.joints]
        self.ids = [j.servo_id for j in arm.config.joints]
        self.period = 1.0 / self.settings.rate_hz
        self.torque_period = TORQUE_CHECK_EVERY / arm.config.motion.control_hz  # s (streams)
        self.enabled = True
        self.last: dict[int, Health] = {}
        self.events: list[str] = []  # everything said, in order
        self._next = -math.inf
        self._next_torque = -math.inf
        self._turn = 0
        self._warned: set[tuple[int, str]] = set()
        self._stall: dict[int, int] = {}
        self._lowered_at: dict[int, float] = {}
        self._prev_goals: Mapping[int, int] | None = None
        self._cycles = 0
        self.sent = 0  # goals written in this move (for the torque check's message)
        self.total: int | None = None  # the move's steps; None: a stream
        self.health_reads = 0
        self.load_reads = 0
        self.torque_reads = 0

    # ------------------------------------------------------------------ the loop's hooks
    def cycle(self, goals: Mapping[int, int] | None = None,
              present: Mapping[int, int] | None = None, *, arriving: bool = False) -> None:
        """One control period: the stall check (from the loop's own position read, in moves),
        then at most one periodic read: the torque check every ``TORQUE_CHECK_EVERY`` periods
        of a move (its steps, ``goals``, and its arrival wait, ``arriving``) or a stream, else
        a health read when one is due (holds and grasps have only those)."""
        if goals is not None:
            self.sent += 1
        if self.enabled and present is not None and self._prev_goals is not None:
            self._check_stall(self._prev_goals, present)
        self._prev_goals = goals
        if goals is not None or arriving:
            self._cycles += 1
            # the moments the check used to have before goals 3, 6, 9...: after goal 2's read
            if self._cycles % TORQUE_CHECK_EVERY == TORQUE_CHECK_EVERY - 1:
                self.check_torque()
                return
        if self.enabled:
            now = self.arm.clock.now()
            if now >= self._next:
                self._health_step(now, moving=goals is not None)

    def reset(self, total: int | None = 0) -> None:
        """A new move (``total``: its steps), hold or stream (None): forget the last one's
        goals, stall counts and torque-check count."""
        self._prev_goals = None
        self._stall.clear()
        self._cycles = 0
        self.sent = 0
        self.total = total

    # ------------------------------------------------------------------ streams (teleop)
    def torque_due(self, now: float) -> bool:
        """Whether a stream's torque check is due: teleop reads it *before* the cycle's goal
        (a goal would switch a Feetech servo's torque back on and hide the loss)."""
        return now >= self._next_torque

    def stream_torque(self, now: float) -> None:
        """A stream's torque check, every ``TORQUE_CHECK_EVERY`` control periods by the clock."""
        nxt = self._next_torque + self.torque_period
        self._next_torque = nxt if nxt > now else now + self.torque_period
        self.check_torque()

    @property
    def next_health(self) -> float:
        """When a stream's next health read is due (never, with the watch off)."""
        return self._next if self.enabled else math.inf

    def stream_health(self, now: float) -> None:
        """A stream's health read, the next servo in turn, when it is due."""
        if self.enabled and now >= self._next:
            self._health_step(now, moving=True)

    def stall_step(self, goals: Mapping[int, int], present: Mapping[int, int]) -> None:
        """A stream's read-back: ``present`` (ticks) against the goals of the previous
        read-back (as a move compares each read with the goal one period before), then
        ``goals`` (the latest written) become those."""
        if self.enabled and self._prev_goals is not None:
            self._check_stall(self._prev_goals, present)
        self._prev_goals = dict(goals)

    def check_torque(self) -> None:
        """Every servo's torque still on (one sync read), else stop: in a move with
        ``Arm.check_torque``'s message; in a stream with the same words, for the stream."""
        self.torque_reads += 1
        if self.total is not None:
            self.arm.check_torque(self.ids, self.sent, self.total)
            return
        limp = [sid for sid, on in self.arm.bus.torque_states(self.ids).items() if not on]
        if limp:
            names = ", ".join(f"{n!r} (servo {sid})" for n, sid, _ in self.servos
                              if sid in limp)
            raise MotionError(
                f"stream stopped: {names} went limp (its torque switched off: a brown-out, a "
                "reboot or the servo's own overload protection); no further goals were sent",
                hint="check the power supply and the load, then `armctl status`",
            )

    def _health_step(self, now: float, *, moving: bool) -> None:
        self._next = now + self.period
        name, sid, th = self.servos[self._turn % len(self.servos)]
        self._turn += 1
        self._check_health(name, sid, th, moving=moving)

    # ------------------------------------------------------------------ checks
    def _check_stall(self, goals: Mapping[int, int], present: Mapping[int, int]) -> None:
        jm = self.arm.joints
        held = self.arm.grasp_hold or {}
        ticks_per_rad = dict(zip(jm.ids, jm.scale.tolist(), strict=True))  # floats, one call
        for name, sid, th in self.servos:
            if sid in held or sid not in goals or sid not in present:
                continue
            lag = abs(goals[sid] - present[sid]) / ticks_per_rad[sid]
            if lag < STALL_LAG:
                self._stall.pop(sid, None)
                continue
            model = self.arm.bus.model_of(sid)
            if "present_load" not in model.registers:
                continue
            self.load_reads += 1
            load = abs(self.arm.bus.read_unit(sid, "present_load"))
            if load < th.load_act:
                self._stall.pop(sid, None)
                continue
            self._stall[sid] = self._stall.get(sid, 0) + 1
            if self._stall[sid] >= self.settings.stall_cycles:
                where = self.arm.hold_here()
                msg = (f"joint {name!r} (servo {sid}) stalled: load {load:.0f} % of stall "
                       f"torque with the position {math.degrees(lag):.1f} deg behind its goal "
                       f"for {self._stall[sid]} cycles; the move was stopped, the arm is "
                       f"holding at {where}")
                self.events.append(msg)
                raise WatchStop(msg, hint="check for an obstacle in the way, then move again")

    def _check_health(self, name: str, sid: int, th: Thresholds, *, moving: bool) -> None:
        h = read_health(self.arm.bus, sid)
        self.health_reads += 1
        self.last[sid] = h
        who = f"servo {sid} ({name})"
        if h.voltage is not None and th.voltage_warn and h.voltage < th.voltage_warn:
            self._warn(sid, "voltage", f"{who}: supply at {h.voltage:.1f} V, below "
                       f"{th.voltage_warn:.1f} V")
        if h.temperature is not None:
            if h.temperature >= th.temperature_act:
                self._act(name, sid, f"temperature {h.temperature:.0f} C reached its action "
                          f"threshold {th.temperature_act:.0f} C", moving)
            elif h.temperature >= th.temperature_warn:
                self._warn(sid, "temperature", f"{who}: temperature {h.temperature:.0f} C, "
                           f"above its warning level {th.temperature_warn:.0f} C")
            else:
                self._warned.discard((sid, "temperature"))
        if h.load is not None:
            if abs(h.load) >= th.load_warn:
                self._warn(sid, "load", f"{who}: load {abs(h.load):.0f} % of stall torque, "
                           f"above its warning level {th.load_warn:.0f} %")
            else:
                self._warned.discard((sid, "load"))

    def _warn(self, sid: int, kind: str, message: str) -> None:
        if (sid, kind) in self._warned:
            return
        self._warned.add((sid, kind))
        self._say(message)

    def _say(self, message: str) -> None:
        self.events.append(message)
        self.notify(message)

    def _act(self, name: str, sid: int, reason: str, moving: bool) -> None:
        action = self.settings.action
        who = f"servo {sid} ({name})"
        if action == "lower":
            now = self.arm.clock.now()
            if now - self._lowered_at.get(sid, -math.inf) < LOWER_EVERY_S:
                return
            self._lowered_at[sid] = now
            to = self._lower(sid)
            if to is not None:
                self._say(f"{who}: {reason}; its force limit lowered to {100 * to:.0f} %")
                return
            action = "stop"  # nothing to lower: stopping is what is left
        if action == "limp":
            self.arm.bus.set_torque([sid], False)
            msg = f"{who}: {reason}; its torque is off (limp)"
        else:
            where = self.arm.hold_here() if moving else "where it was"
            msg = (f"{who}: {reason}; the {'move' if moving else 'hold'} was stopped, the arm "
                   f"is holding at {where}")
        self.events.append(msg)
        raise WatchStop(msg, hint="let the servo cool or take load off it before going on")

    def _lower(self, sid: int) -> float | None:
        bus = self.arm.bus
        model = bus.model_of(sid)
        try:
            reg = limit_register(model, bus, sid)
        except UnsupportedError:
            return None
        top = full_scale(model, bus, sid, reg)
        now = bus.read(sid, reg) / top if top else 1.0
        to = max(MIN_FORCE, now / 2)
        if to >= now:
            return None
        set_force(bus, model, sid, reg, to)
        return to


def _stderr(message: str) -> None:
    print(f"armctl: warning: {message}", file=sys.stderr)
