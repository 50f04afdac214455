"""Leader-follower teleoperation: a person moves a leader arm (torque off), a follower mirrors it.

The steps, and why each is there:

1. Both arms must be calibrated (``needs_calibration = false``): mirroring uncalibrated angles
   would drive the follower to wherever the nominal numbers point.
2. The leader's joints are mapped to the follower's **by name** (``TeleopMap``); the follower's
   ``[teleop]`` table may rename, scale or offset a joint, and grippers map open-to-open and
   closed-to-closed, whatever their angles.
3. The leader's torque goes off (a person moves it), then the follower makes an ordinary planned,
   limited move from its own pose to the leader's: no jump at the start.
4. Following: every cycle reads the leader, maps it, and steps the follower toward it through a
   ``Follow`` stream in ``saturate`` mode: each step bounded by the follower's speed and
   acceleration limits and the per-step cap, so a jerk of the leader never makes the follower
   lunge. A leader beyond the follower's range holds the follower at the edge (less the margin)
   and the status says which joint and why: the only place armctl holds at a limit instead of
   refusing. Every goal is checked against the follower's ``[workspace]`` before it is written
   (``Follow.advance``); one outside is not written, and the follower holds at the edge.
5. A leader that cannot be read (a timeout, a corrupt reply, the port gone) for longer than
   ``leader_timeout`` (default 100 ms): the follower holds where it is and no goal is written
   until the leader reads again; it then catches up along the same ramp. A follower fault stops
   everything and names the servo.
6. The follower is read back at 30 Hz (a fault shows only on a read) and watched as in a move
   (``armctl.arm.watch``: health reads, the torque check before a goal, stalls on the read-backs),
   each cycle carrying at most one of these periodic reads.

Both buses work at the same time from one thread: the follower's goals are a sync write with no
reply (its bytes cross their wire while the loop goes on), and on a port whose replies take time
the next leader reading is asked for as soon as this one is in (``_LeaderReader.pipelined``), with
the cycle's periodic follower read at its start, so the leader's wire is busy while the follower's
is used. ``threaded`` puts the leader on its own thread instead. ``scripts/bench_teleop.py``
(in-process emulator: the software's cost) and ``scripts/bench_teleop_wire.py`` (wire-paced
buses on ptys) measure both against a plain raw-SDK loop.

No terminal code here: the CLI (``armctl.cli.commands_teleop``) shows ``Status``. The files:
this one is the running loop; ``armctl.teleop.mapping`` the ``[teleop]`` table and the joint map,
``armctl.teleop.status`` what the status line and the summary report, ``armctl.teleop.hand``
the dry run's scripted hand (all re-exported here).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from armctl import bounds
from armctl.arm.follow import Follow
from armctl.errors import ArmError, BusError, UsageError, rephrased
from armctl.interrupts import shielded
from armctl.teleop.hand import ScriptedHand
from armctl.teleop.mapping import (
    DEFAULT_LEADER_TIMEOUT,
    JointLink,
    TeleopMap,
    TeleopSettings,
    check_calibrated,
    settings_for,
)
from armctl.teleop.spring import engage_spring, spring_fraction
from armctl.teleop.status import Status, Summary

if TYPE_CHECKING:
    from armctl.arm.core import Arm
    from armctl.teleop.spring import Spring

log = logging.getLogger(__name__)

DEFAULT_READBACK_HZ = 30.0
#: the oldest a reading asked for ahead (``_LeaderReader.pipelined``) may be when it is taken;
#: older (a slow periodic read in between, the scheduler), it is dropped and read afresh
PIPELINE_MAX_AGE = 0.005
#: threaded, as fast as the buses allow: how long the follower's thread lets go of the
#: interpreter after taking a reading, so the leader's thread sends its next request at once
#: (see ``Teleop.cycle``)
HANDOVER_S = 0.0001


class _LeaderReader:
    """The leader's newest reading (raw ticks by servo id); in threaded mode produced by its own
    thread."""

    def __init__(self, arm: Arm, hook: Callable[[float], None] | None) -> None:
        self.arm = arm
        self.hook = hook
        self.cond = threading.Condition()
        self.seq = 0
        self.ticks: dict[int, int] | None = None  # the newest good reading
        self._ids = list(arm.joints.ids)
        self.threaded = False
        self.t_read = 0.0  # when the newest good reading was asked for
        self.t_ok = arm.clock.now()  # when the leader last answered
        self.error: ArmError | None = None
        self.fatal: BaseException | None = None
        self.consumed = 0  # the newest sequence number the follower has taken
        self.stop = threading.Event()
        self.period = 0.0
        self.thread: threading.Thread | None = None
        #: ask for the next reading as soon as this one is in (``Bus.ask_positions``), so the
        #: leader's wire carries it while the follower's goals are computed and written; one
        #: thread, both wires busy at once. Only when the loop runs as fast as the buses allow
        #: (with ``--hz`` a reading asked for a period ahead would be a period old) and the
        #: leader's replies take wire time (``Bus.replies_take_time``)
        self.pipelined = False
        self._asked: float | None = None  # when the reading in flight was asked for
        self.handover_s = HANDOVER_S

    @property
    def q(self) -> list[float] | None:
        """The newest reading as calibrated angles (rad, leader joint order)."""
        ticks = self.ticks
        if ticks is None:
            return None
        jm = self.arm.joints
        return jm.to_angles([ticks[sid] for sid in jm.ids]).tolist()  # type: ignore[no-any-return]

    def read_once(self) -> bool:
        """Take the newest reading: the one asked for ahead if there is one and it is recent
        (``PIPELINE_MAX_AGE``), else a read now; then, pipelined, ask for the next."""
        now = self.arm.clock.now
        bus = self.arm.bus
        t0 = self._asked
        self._asked = None
        if t0 is not None and now() - t0 <= PIPELINE_MAX_AGE:
            read = bus.take_positions
        else:  # nothing in flight, or asked too long ago: the bus drops its replies first
            t0 = now()
            if self.hook is not None:
                self.hook(t0)
            read = bus.read_positions
        try:
            ticks = read(self._ids)
        except BusError as exc:
            self.error = exc
            return False
        t1 = now()
        if not self.threaded:  # nobody else looks: no lock to take
            self.ticks, self.t_read, self.t_ok, self.error = ticks, t0, t1, None
            self.seq += 1
            return True
        with self.cond:
            self.ticks, self.t_read, self.t_ok, self.error = ticks, t0, t1, None
            self.seq += 1
            self.cond.notify_all()
        return True

    @property
    def in_flight(self) -> bool:
        """A reading has been asked for ahead and not yet taken."""
        return self._asked is not None

    def ask_next(self) -> None:
        """Ask for the next reading now (pipelined: ``Teleop.cycle`` calls this as soon as it
        has one, or after the cycle's periodic read when there is one, so the reading is not
        kept waiting behind it); ``read_once`` takes it."""
        now = self.arm.clock.now()
        if self.hook is not None:
            self.hook(now)
        try:
            self.arm.bus.ask_positions(self._ids)
        except BusError:
            return  # nothing in flight: the next read_once reads afresh and says what is wrong
        self._asked = now

    def start(self, period: float) -> None:
        self.period = period
        self.threaded = True
        self.thread = threading.Thread(target=self._run, name="armctl-leader", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        clock = self.arm.clock
        next_t = clock.now()
        try:
            while not self.stop.is_set():
                ok = self.read_once()
                if ok:
                    # pipelined hand-over: the next reading is taken while the follower writes
                    # this one, not many readings that nobody uses (which on one interpreter
                    # would only starve the follower's thread)
                    with self.cond:
                        while self.consumed < self.seq and not self.stop.is_set():
                            self.cond.wait(0.01)
                if self.period > 0:
                    next_t += self.period
                    clock.sleep(next_t - clock.now())
                elif not ok:
                    clock.sleep(0.001)  # a dead port fails at once: do not spin
        except BaseException as exc:
            self.fatal = exc
            with self.cond:
                self.cond.notify_all()

    def close(self) -> None:
        self.stop.set()
        if self._asked is not None:  # a reading in flight: its replies off the line
            self._asked = None
            try:
                self.arm.bus.sync_read_drop()
            except ArmError as exc:  # on the way out (maybe of that very port's fault)
                log.debug("leader: dropping the reading in flight: %s", exc)
        if self.thread is not None:
            self.thread.join(timeout=2.0)
            self.thread = None


class Teleop:
    """One teleoperation session between two open arms.

    ``hz``: the follower's goal rate (None: as fast as both buses allow). ``threaded``: read the
    leader on its own thread, pipelined with the follower's writes (off by default: one thread
    asking ahead measured faster, ``scripts/bench_teleop_wire.py``). ``on_status`` is called
    about ``status_hz`` times a second; ``on_sample(t, leader_q, follower_present_q)`` at every
    follower read-back (for recording).
    ``leader_hook(t)`` runs before each leader read (the dry run's scripted hand, the tests).
    """

    def __init__(
        self,
        leader: Arm,
        follower: Arm,
        *,
        hz: float | None = None,
        threaded: bool = False,
        leader_timeout: float | None = None,
        readback_hz: float | None = None,
        on_status: Callable[[Status], None] | None = None,
        status_hz: float = 5.0,
        on_sample: Callable[[float, np.ndarray, np.ndarray], None] | None = None,
        leader_hook: Callable[[float], None] | None = None,
    ) -> None:
        check_calibrated(leader.config, "leader")
        check_calibrated(follower.config, "follower")
        # the API's own checks, in its words and with the bounds the CLI's options use (which
        # refuse the same values while the command line is parsed, naming --hz and the like)
        problem = None if hz is None else bounds.CONTROL_HZ.problem(hz)
        if problem:
            raise UsageError(f"the follower goal rate (hz) {problem}")
        self.settings = settings_for(leader.config, follower.config)
        if leader_timeout is not None:
            problem = bounds.LEADER_TIMEOUT_MS.problem(leader_timeout * 1000.0)
            if problem:
                raise UsageError(f"the leader timeout {problem}")
            self.settings = TeleopSettings(self.settings.links, leader_timeout,
                                           self.settings.margin)

        self.spring_fraction = spring_fraction(leader.config)  # None: the leader stays limp
        self.spring: Spring | None = None
        self.leader = leader
        self.follower = follower
        self.map = TeleopMap(leader.config, follower.config, self.settings.links)
        self.map.bind_leader(leader.joints)
        self.hz = hz
        self.threaded = threaded
        # the follower is read back (a fault shows only on a read: goals are sync writes without
        # replies) at 30 Hz, the rate a recording keeps (LeRobot's datasets are 30 fps): often
        # enough to stop within a few tens of ms, rarely enough to cost ~2% of the loop's rate
        self.readback_period = 1.0 / (readback_hz or DEFAULT_READBACK_HZ)
        self.on_status = on_status
        self.status_period = 1.0 / status_hz
        self.on_sample = on_sample
        self.reader = _LeaderReader(leader, leader_hook)
        self.stream = Follow(follower, thread=False, saturate=True, margin=self.settings.margin,
                             hz=hz or follower.config.motion.control_hz)
        self.latencies: deque[float] = deque(maxlen=20_000)
        self.cycles = 0
        self.holds = 0
        self.saturated: dict[str, int] = {}
        self.holding = False
        # the follower's last read-back: kept as ticks, converted to angles only when asked
        # (``follower_present``: a recording, a caller), not in the loop that has no use for it
        self._present: np.ndarray | None = None
        self._present_ticks: list[int] | None = None
        self._t0 = 0.0
        self._next_readback = -math.inf  # on a grid: a read-back put off a cycle is not lost
        self._next_periodic = -math.inf  # when the next periodic read is due
        self._fids = list(follower.joints.ids)
        self._last_status = -math.inf
        self._win: deque[float] = deque(maxlen=2000)  # write times, for the rate
        self._used_seq = 0
        self.fault: BusError | None = None  # a follower fault ends the session for good

    @property
    def follower_present(self) -> np.ndarray | None:
        """The follower's angles (rad) at its last read-back (None before ``prepare``)."""
        if self._present_ticks is not None:
            self._present = self.follower.joints.to_angles(self._present_ticks)
            self._present_ticks = None
        return self._present

    # ------------------------------------------------------------------ phases
    def prepare(self) -> None:
        """Leader torque off, read it, and bring the follower to its pose by a planned move."""
        leader = self.leader
        leader.bus.set_torque(list(leader.joints.ids), False)
        if self.spring_fraction is not None:
            self.spring = engage_spring(leader, self.spring_fraction)
        if not self.reader.read_once():
            assert self.reader.error is not None
            raise self._leader_gone(self.reader.error)
        assert self.reader.q is not None
        target = self._target(np.array(self.reader.q))
        f = self.follower
        try:
            plan = f.plan_move_joints(dict(zip(f.names, target.tolist(), strict=True)))
            result = f.execute(plan)
        except BusError as exc:
            raise self._follower_fault(exc) from None
        self._present, self._present_ticks = result.final, None
        self.stream.start(present=result.final)
        f.watch.reset(None)  # a stream from here: watched by the clock (``_periodic``)
        # as fast as the buses allow, one thread, on a wire whose replies take time: ask for
        # each reading as the last one is in (on the in-process emulator a reply is there the
        # moment it is asked for: asking ahead would only make it older)
        self.reader.pipelined = (not self.threaded and self.hz is None
                                 and self.leader.bus.replies_take_time)

    def _target(self, q_leader: np.ndarray) -> np.ndarray:
        s = self.stream
        q = self.map(q_leader)
        return np.clip(q, s.lo, s.hi)

    def run(self, seconds: float | None = None, stop: threading.Event | None = None) -> Summary:
        """Prepare, then follow until ``seconds`` have passed, ``stop`` is set or Ctrl-C (which
        propagates after the follower has been left holding its last goal)."""
        problem = None if seconds is None else bounds.SESSION_S.problem(seconds)
        if problem:
            raise UsageError(f"the session's length (seconds) {problem}")
        try:
            self.prepare()
            clock = self.follower.clock
            self._t0 = clock.now()
            end = math.inf if seconds is None else self._t0 + seconds
            period = 0.0 if self.hz is None else 1.0 / self.hz
            if self.threaded:
                self.reader.start(period)
            next_t = clock.now()
            while clock.now() < end and not (stop is not None and stop.is_set()):
                wrote = self.cycle()
                if period and not self.threaded:
                    now = clock.now()
                    # on the grid; but after a stall of more than a period the missed slots
                    # are dropped, not made up for by a burst of goals (--hz is the most goals
                    # a second): the next one is a period after the late one
                    next_t += period
                    if next_t < now - period:
                        next_t = now + period
                    clock.sleep(next_t - now)
                elif not wrote and not self.threaded and self.reader.error is not None:
                    clock.sleep(0.001)  # a dead port fails at once: do not spin (as the reader)
        finally:
            self.close()
        return self.summary()

    def close(self) -> None:
        """End the session's side effects (``run`` does this on every way out): the leader
        thread stops, and a spring-back leader gripper goes limp with its force limit put back.
        A restore that fails is said on stderr (log) and does not replace the error on its way
        out."""

        self.reader.close()
        spring, self.spring = self.spring, None
        if spring is None:
            return
        with shielded():  # a second Ctrl-C must not leave the trigger powered
            failed = spring.release()
        for what in failed:
            log.warning("the leader gripper (servo %d) was not restored: %s; switch its torque "
                        "off with `armctl --config LEADER torque off %d`", spring.servo_id, what,
                        spring.servo_id)

    def cycle(self) -> bool:
        """One follower cycle; True if a goal was written.

        The hot path, kept lean (``scripts/bench_teleop.py`` measures it against a bare SDK
        loop): the leader's raw ticks go to follower targets in one multiply-add per joint
        (``TeleopMap.from_ticks``), saturate at the range (``Follow.set_list``), and one pass of
        the ramp, the band and the servo-range check makes the goals, which are checked against
        the workspace before they are written (``Follow.advance``: a goal outside is not
        written, and the cycle counts as a workspace hold; a leader pose outside is followed
        only as far as the workspace allows). Then at most one periodic read (``_periodic``), so no
        cycle carries two."""
        if self.fault is not None:
            raise self.fault
        r = self.reader
        clock = self.follower.clock
        ahead = False  # this cycle's periodic read was (or was not, nothing being due) done first
        if self.threaded:
            with r.cond:
                if r.seq == self._used_seq and r.fatal is None:
                    r.cond.wait(timeout=0.005)
            if r.fatal is not None:
                raise r.fatal
            fresh = r.seq != self._used_seq
            now = clock.now()
        else:
            # pipelined, with a leader reading in flight: this cycle's periodic read of the
            # follower goes now, on the follower's wire while the reading crosses the leader's,
            # so neither waits for the other (and the torque check still precedes the goal)
            ahead = r.pipelined and r.in_flight
            if ahead:
                self._periodic_ahead()
            fresh = r.read_once()
            now = r.t_ok if fresh else clock.now()
            if fresh and r.pipelined:
                r.ask_next()  # the next reading crosses its wire while this one is used
        if not fresh:
            silent = now - r.t_ok
            if silent > self.settings.leader_timeout:
                if not self.holding:
                    self.holds += 1
                    self.holding = True
                    self.stream.hold()
                self._watch_while_holding()
                self._maybe_status(now, silent)
                return False
            if self.stream.settled:
                self._maybe_status(now, None)
                return False
        if self.threaded:
            with r.cond:
                ticks, t_read = r.ticks, r.t_read
                self._used_seq = r.consumed = r.seq
                r.cond.notify_all()
            if r.period == 0 and r.handover_s > 0:
                # The leader's thread, woken, needs the interpreter to send its next request;
                # this thread would hold it through the goals' arithmetic, and the reads poll
                # holding it too, so the request left only when this thread reached its own
                # write: no overlap at all. A short sleep lets it go now, and the leader's wire
                # carries the next read while the goals are computed. Measured side by side on
                # wire-paced buses (``scripts/bench_teleop_wire.py --compare-handover``, 18
                # invocations, faster in each): 0.74-0.89 of the raw loop's rate without it,
                # 0.83-1.07 with it; each goal's reading is 0.3 ms older. Real time, not the
                # arm's clock: it is the interpreter that waits
                time.sleep(r.handover_s)
        else:
            ticks, t_read = r.ticks, r.t_read
            self._used_seq = r.seq
        assert ticks is not None
        self.holding = False
        stream = self.stream
        stream.set_list(self.map.from_ticks(ticks))
        if stream.saturation:
            for i, _ in stream.saturation:
                name = stream.names[i]
                self.saturated[name] = self.saturated.get(name, 0) + 1
        watch = self.follower.watch
        written = stream.steps_written
        try:
            # asked ahead, whatever was due went at the start (``_periodic_ahead``); else the
            # torque check goes before the goal (a goal would switch a Feetech servo's torque
            # back on, hiding the loss) and is then this cycle's one periodic read, or another
            # due read goes after the goal
            torque = not ahead and watch.torque_due(now)
            if torque:
                watch.stream_torque(now)
            stream.advance(now)
            t_w = clock.now()
            if not ahead and not torque and t_w >= self._next_periodic:
                self._periodic(t_w)
        except BusError as exc:
            raise self._follower_fault(exc) from None
        if stream.at_workspace_edge:
            # the goal toward the leader's pose was outside (not written): the follower stays
            # at its last goal inside, and this cycle counts as a hold
            self.saturated["workspace"] = self.saturated.get("workspace", 0) + 1
        if stream.steps_written == written:
            self._maybe_status(t_w, None)
            return False
        if fresh:
            self.latencies.append(t_w - t_read)
        self.cycles += 1
        self._win.append(t_w)
        if self.on_status is not None:
            self._maybe_status(t_w, None)
        return True

    def _periodic_ahead(self) -> None:
        """The follower's periodic read due now, if any: the torque check (it must precede the
        goal, and does: the goal is written later in this cycle), else the read-back or a
        health read."""
        now = self.follower.clock.now()
        watch = self.follower.watch
        try:
            if watch.torque_due(now):
                watch.stream_torque(now)
            elif now >= self._next_periodic:
                self._periodic(now)
        except BusError as exc:
            raise self._follower_fault(exc) from None

    def _watch_while_holding(self) -> None:
        """While the follower holds for a silent leader no goal is written, but it is still read
        back and watched at the same rates (``_periodic``): a follower fault during the silence
        stops the session then, naming the servo, not when the leader comes back."""
        now = self.follower.clock.now()
        if now < self._next_periodic:
            return
        try:
            self._periodic(now)
        except BusError as exc:
            raise self._follower_fault(exc) from None

    def _periodic(self, now: float) -> None:
        """The one extra read a cycle may carry, whichever is due first (a read put off by a
        cycle is none the worse):

        * the follower's positions at ``readback_hz`` (a fault shows only on a read: goals are
          sync writes without replies), which also feed the watch's stall check and the
          recording;
        * the watch's health read (``armctl.arm.watch``: load, voltage, temperature), one servo at a
          time at its low rate.

        (The watch's torque check, every few control periods, is the third; it goes before the
        goal, in ``cycle``.)"""
        f = self.follower
        watch = f.watch
        if now >= self._next_readback:
            nxt = self._next_readback + self.readback_period
            self._next_readback = nxt if nxt > now else now + self.readback_period
            ticks = f.bus.read_positions(self._fids)
            self._present_ticks = [ticks[sid] for sid in self._fids]
            watch.stall_step(self.stream.last_goals, ticks)
            if self.on_sample is not None:
                q = self.reader.q
                assert q is not None
                present = self.follower_present
                assert present is not None
                self.on_sample(now - self._t0, np.array(q), present)
        elif now >= watch.next_health:
            watch.stream_health(now)
        self._next_periodic = min(self._next_readback, watch.next_health)

    # ------------------------------------------------------------------ reporting
    def _maybe_status(self, now: float, silent: float | None) -> None:
        if self.on_status is None or now - self._last_status < self.status_period:
            return
        self._last_status = now
        self.on_status(self.status(now, silent))

    def status(self, now: float | None = None, silent: float | None = None) -> Status:
        clock = self.follower.clock
        now = clock.now() if now is None else now
        w = [t for t in self._win if now - t <= 1.0]
        rate = (len(w) - 1) / (w[-1] - w[0]) if len(w) > 1 and w[-1] > w[0] else 0.0
        p50, p99 = self._percentiles()
        return Status(self.cycles, rate, p50, p99, list(self.stream.held),
                      None if silent is None else silent * 1e3, now - self._t0,
                      self.stream.workspace_hold)

    def _percentiles(self) -> tuple[float, float]:
        if not self.latencies:
            return 0.0, 0.0
        lat = np.fromiter(self.latencies, dtype=float) * 1e3
        return float(np.percentile(lat, 50)), float(np.percentile(lat, 99))

    def summary(self) -> Summary:
        clock = self.follower.clock
        secs = clock.now() - self._t0
        p50, p99 = self._percentiles()
        return Summary(self.cycles, secs, self.cycles / secs if secs > 0 else 0.0, p50, p99,
                       self.holds, dict(self.saturated))

    # ------------------------------------------------------------------ errors
    def _follower_fault(self, exc: BusError) -> BusError:
        self.reader.stop.set()
        f = self.follower
        who = ""
        if exc.servo_id is not None:
            name = next((j.name for j in f.config.joints if j.servo_id == exc.servo_id), None)
            who = f" (servo {exc.servo_id}" + (f", joint {name!r})" if name else ")")
        err = rephrased(exc, f"teleop stopped: follower fault{who}: {exc.message}; "
                         "no further goals were sent")
        assert isinstance(err, BusError)
        self.fault = err
        return err

    def _leader_gone(self, exc: ArmError) -> ArmError:
        return rephrased(exc, f"the leader arm cannot be read: {exc.message}")


__all__ = [
    "DEFAULT_LEADER_TIMEOUT", "DEFAULT_READBACK_HZ", "JointLink", "ScriptedHand", "Status",
    "Summary", "Teleop", "TeleopMap", "TeleopSettings", "check_calibrated", "settings_for",
]
