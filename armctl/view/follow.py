"""The view as a read-only companion: follow another armctl process that holds the port.

A real serial port has one owner. When ``armctl view`` finds its port held by another armctl
command (``teleop``, ``move-to-xy``, ``replay``, ``status --watch``...), it does not take the
port, nor send a byte on it: it reads the owner's telemetry (``armctl.telemetry``: the ticks the
owner read and wrote, with their times) and draws that, converted to angles with the view's own
config. Move is refused (that process decides what the arm does); Stop asks the owner to stop
as on Ctrl-C, which holds the arm where it is. A reading older than ``STALE_S``, or from an
owner that is gone, is shown as stale, never as the arm's pose now.

What comes over the channel is checked before it is drawn as live: each position must be a value
the register can hold and, as an angle, inside its joint's recorded range (give or take
``RANGE_SLACK_DEG``: a horn rests a little past a stop, never far); a reading that is not is shown
stale with the reason, and a path with such a sample is not drawn. The page says the pose is the
channel's ("from its telemetry channel"), not read by the view.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from armctl.errors import ArmError
from armctl.telemetry import PLAN_POINTS, STALE_S, TelemetryError
from armctl.view.channel import Follower, Reading, is_stamp, owner_alive
from armctl.view.session import ServoReport, Snapshot, ViewSession

if TYPE_CHECKING:
    from armctl.arm.core import Arm, Plan

log = logging.getLogger(__name__)

RANGE_SLACK_DEG = 5.0  # how far past a recorded end stop a reported position may be
_HEALTH_BOUNDS = {"present_load": (-1000, 1000), "present_temperature": (0, 150)}


class FollowSession(ViewSession):
    """The arm as another process reads it: drawn live, never moved from here."""

    read_only = True

    def __init__(self, arm: Arm, follower: Follower, *, poll_hz: float = 10.0,
                 stale_s: float = STALE_S, history_s: float = 30.0) -> None:
        super().__init__(arm, poll_hz=poll_hz, history_s=history_s)
        self.follower = follower
        self.stale_s = stale_s
        self._reading: Reading | None = None
        self._following = "following: waiting for telemetry"
        self._stale: str | None = "no telemetry read yet"
        self._path: np.ndarray | None = None
        self._owner_moving = False
        self._last_read_t: float | None = None
        self._plan_key: tuple[str, object] | None = None
        self._plan_cache: np.ndarray | None = None
        self._message = "read-only: Move is off while another process holds the port"

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Read the channel once (it must be there: else the caller says why), then poll."""
        self._reading = self.follower.read()
        self.poll_once()
        self._poll_thread = threading.Thread(target=self._poll_loop, name="armctl-view-follow",
                                             daemon=True)
        self._poll_thread.start()

    def close(self) -> None:
        super().close()
        self.follower.close()

    @property
    def owner(self) -> str:
        r = self._reading
        return "another process" if r is None else f"{r.command} (pid {r.pid})"

    # ------------------------------------------------------------------ state
    def snapshot(self) -> Snapshot:
        with self._lock:
            return Snapshot(
                q=None if self._q is None else self._q.copy(),
                read_error=self._read_error,
                plan=None,
                message=self._message,
                moving=self._owner_moving,
                servos=list(self._servos),
                following=self._following,
                stale=self._stale,
                followed_path=self._path,
            )

    def poll_once(self, *, status: bool = False) -> None:
        try:
            r = self.follower.read()
        except TelemetryError as exc:
            if self._reading is not None and not self.follower.exists():
                why = f"{self.owner} has stopped (its telemetry is gone)"
            elif self._reading is not None and not owner_alive(self._reading.pid):
                why = f"{self.owner} is gone"
            else:
                why = exc.message
            with self._lock:
                self._stale = f"stale: {why}; the pose shown is the last one read"
                self._owner_moving = False
                self._path = None
            self._notify()
            return
        try:
            self._take(r)
        except TelemetryError as exc:
            with self._lock:
                self._read_error = exc.message
                self._stale = f"stale: the owner's telemetry did not make sense ({exc.message})"
            self._notify()
            return
        self._notify()

    def _take(self, r: Reading) -> None:
        arm = self.arm
        ids = list(arm.joints.ids)
        pos = _positions(r)
        q: np.ndarray | None = None
        age = math.inf
        missing = [sid for sid in ids if sid not in pos]
        if not missing:
            ticks = {sid: v for sid, (_, v) in pos.items()}
            q = self._angles(self._checked_positions(ticks, ids))
            age = max(pos[sid][0] for sid in ids)  # the oldest of the joints' readings
        alive = owner_alive(r.pid)
        who = f"{r.command} (pid {r.pid})"
        if not alive:
            stale: str | None = f"stale: {who} is gone; its last read was {age:.1f} s ago"
        elif q is None:
            stale = (f"stale: {who} has read no position of servo "
                     f"{', '.join(map(str, missing))} (yet; or it drives another arm than "
                     "this config's)")
        elif age > self.stale_s:
            stale = f"stale: {who} last read the servos {age:.1f} s ago"
        else:
            stale = None
        goals = r.stamped("goals")
        moving = alive and goals is not None and goals[0] <= self.stale_s
        path = self._plan_angles(r, ids) if moving else None
        servos = self._servo_reports(r)
        with self._lock:
            self._reading = r
            self._following = f"following {r.command} pid {r.pid}, read-only"
            self._stale = stale
            self._read_error = None
            self._owner_moving = bool(moving)
            self._path = path
            if servos:
                self._servos = servos
            if q is not None:
                self._q = q
                t_read = time.monotonic() - age
                if stale is None and t_read != self._last_read_t:
                    self._last_read_t = t_read
                    self.history.append((t_read - self._t0, q))

    def _checked_positions(self, ticks: Mapping[int, int], ids: Sequence[int]) -> dict[int, int]:
        """Every joint's servo, each value one the register can hold: else not telemetry."""
        out: dict[int, int] = {}
        for sid in ids:
            if sid not in ticks:
                raise TelemetryError(f"the owner reads no position for servo {sid}: it drives "
                                     "another arm than this config's",
                                     hint="give the view the owner's config",
                                     param="config")
            lo, hi = self.arm.bus.register(sid, "present_position").bounds()
            v = ticks[sid]
            if type(v) is not int or not lo <= v <= hi:
                raise TelemetryError(f"servo {sid}: position {v} in telemetry is not a position")
            out[sid] = v
        return out

    def _angles(self, ticks: Mapping[int, int]) -> np.ndarray:
        """Checked ticks as angles, each inside its joint's range (give or take the slack)."""
        q = self.arm.joints.angles_from_dict(ticks)
        slack = math.radians(RANGE_SLACK_DEG)
        for jc in self.arm.config.joints:
            v = float(q[self.arm.names.index(jc.name)])
            if not jc.min_rad - slack <= v <= jc.max_rad + slack:
                raise TelemetryError(
                    f"{jc.name}: the telemetry says {math.degrees(v):.1f} deg, outside its range "
                    f"{math.degrees(jc.min_rad):.0f} .. {math.degrees(jc.max_rad):.0f} deg",
                    hint="give the view the owner's config", param="config")
        return q

    def _plan_angles(self, r: Reading, ids: Sequence[int]) -> np.ndarray | None:
        """The owner's path in angles; the same array while it is the same plan (the page
        redraws a path only when it changes)."""
        plan = r.doc.get("plan")
        if not isinstance(plan, dict):
            return None
        key = (r.session, plan.get("t"))
        if key == self._plan_key:
            return self._plan_cache
        self._plan_key, self._plan_cache = key, self._convert_plan(plan, ids)
        return self._plan_cache

    def _convert_plan(self, plan: dict[str, object], ids: Sequence[int]) -> np.ndarray | None:
        try:
            pids = [int(i) for i in plan["ids"]]  # type: ignore[attr-defined]
            rows = [self._checked_positions(dict(zip(pids, row, strict=True)), ids)
                    for row in plan["ticks"]]  # type: ignore[attr-defined]
        except (KeyError, TypeError, ValueError, TelemetryError):
            return None
        if len(rows) < 2 or len(rows) > 10 * PLAN_POINTS:
            return None
        try:
            return np.array([self._angles(row) for row in rows])
        except TelemetryError:
            return None  # a path with a sample off the arm's ranges is not drawn

    def _servo_reports(self, r: Reading) -> list[ServoReport]:
        blocks = r.doc.get("blocks") or {}
        torque_read = r.stamped("reads", "torque_enable")
        torque = torque_read[1] if torque_read is not None else {}
        out: list[ServoReport] = []
        for jc in self.arm.config.joints:
            sid = jc.servo_id
            entry = blocks.get(str(sid))
            if not isinstance(entry, dict):
                continue
            try:
                out.append(self._report(jc.name, sid, entry, torque.get(sid)))
            except (ArmError, KeyError, TypeError, ValueError) as exc:
                out.append(ServoReport(jc.name, sid, error=f"telemetry: {exc}"))
        return out

    def _report(self, joint: str, sid: int, entry: Mapping[str, object],
                torque: int | None) -> ServoReport:
        model = self.arm.bus.model_of(sid)
        raw = entry["values"]
        if not isinstance(raw, dict):
            raise TelemetryError("health values are not a table")
        scaled: dict[str, float] = {}
        for name in ("present_load", "present_voltage", "present_temperature"):
            if name not in raw or name not in model.registers:
                continue
            v = raw[name]
            reg = model.registers[name]
            lo, hi = _HEALTH_BOUNDS.get(name, reg.bounds())
            if type(v) is not int or not lo <= v <= hi:
                raise TelemetryError(f"{name} {v!r} is not a reading")
            scaled[name] = v * reg.scale * (100.0 if reg.unit == "fraction" else 1.0)
        error = entry.get("error", 0)
        if type(error) is not int or not 0 <= error <= 255:
            raise TelemetryError(f"error byte {error!r}")
        flags = tuple(f for f in self.arm.bus.error_flags(sid, error) if f != "hardware_alert")
        if torque is None and type(raw.get("torque_enable")) is int:
            torque = raw["torque_enable"]  # status reads it servo by servo
        return ServoReport(joint, sid, temperature=scaled.get("present_temperature"),
                           load=scaled.get("present_load"),
                           voltage=scaled.get("present_voltage"),
                           torque=None if torque is None else bool(torque), flags=flags)

    # ------------------------------------------------------------------ refused here
    def _refusal(self) -> str:
        return (f"refused: {self._following}; {self.owner} holds the port and decides what the "
                "arm does (Stop asks it to stop)")

    def _plan_with(self, make: Callable[[], Plan]) -> Plan | None:
        self._set_message(self._refusal())
        return None

    def move(self) -> bool:
        self._set_message(self._refusal())
        return False

    # ------------------------------------------------------------------ Stop
    def stop(self) -> str:
        """Ask the owner to stop, as Ctrl-C in its terminal would (it holds the arm)."""
        try:
            r = self.follower.read()
            if not owner_alive(r.pid):
                text = f"stop: {r.command} (pid {r.pid}) is gone: nothing here commands the arm"
            else:
                self.follower.request_stop(r, by="armctl view")
                text = (f"stopped: asked {r.command} (pid {r.pid}) to stop as on Ctrl-C; it "
                        "holds the arm where it is")
        except TelemetryError as exc:
            text = f"stop: {exc.message}" + (f"; {exc.hint}" if exc.hint else "")
        self._set_message(text)
        return text


def _positions(r: Reading) -> dict[int, tuple[float, int]]:
    """id -> (age in s, ticks): the newest of the owner's position reads, from its sync reads
    (moves, teleop) or its register block reads (``status --watch``)."""
    best: dict[int, tuple[float, int]] = {}
    read = r.stamped("reads", "present_position")
    if read is not None:
        age, ticks = read
        best = {sid: (age, v) for sid, v in ticks.items()}
    now = time.monotonic()
    blocks = r.doc.get("blocks") or {}
    for key, entry in blocks.items():
        if not isinstance(entry, dict):
            continue
        values, t = entry.get("values"), entry.get("t")
        if isinstance(t, dict):  # each register's own read time
            t = t.get("present_position")
        if not isinstance(values, dict) or not is_stamp(t):
            continue
        v = values.get("present_position")
        try:
            sid = int(key)
        except ValueError:
            continue
        if isinstance(v, int) and (sid not in best or now - t < best[sid][0]):
            best[sid] = (now - t, v)
    return best
