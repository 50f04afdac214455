"""``armctl serve``: one arm on the network, through the very same ``Arm`` as the command line.

Why this shape: the server is only a door. Every command it takes is an ``Arm`` method (plan,
``execute``, ``follow``, ``gripper``, ...), so the ranges, the workspace, the speed limits, the
per-step cap and the calibration gate are the ones the CLI applies, and nothing reaches the bus
by another road. The arm is driven by one loop, in the calling (main) thread: it runs the
queued commands one at a time, steps a streamed target at the control rate, and publishes the
state every control period. Zenoh's threads and two small receiver threads only decode, check
and queue; they never touch the bus. Ctrl-C and SIGTERM therefore land where they do in the CLI:
a move holds, the loop ends, the arm's exit policy applies.

Fail-safe: the arm moves only while its controlling client is heard (a command, a target or a
heartbeat under its lease). During a move or a stream, a holder silent for ``hold_after``
(default 0.1 s) stops it at the next control step, holding where it is; the lease then ends, so
a client that comes back (unfrozen, reconnected) must acquire control again and its old commands
are refused by epoch and sequence number: nothing is replayed. A client whose Zenoh liveliness
token vanishes (its process died and its connection closed) is treated as silent at once.
"""

# lazy imports: zenoh is the optional [remote] extra (+3 ms CPU), imported where a session
# is opened; require_remote says how to install it
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

import contextlib
import logging
import math
import queue
import sys
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl.errors import ArmError, MoveInterrupted, UsageError
from armctl.remote import protocol as p
from armctl.remote import report
from armctl.remote.commands import Commands, RemoteStop
from armctl.remote.lease import Lease
from armctl.remote.net import direct

if TYPE_CHECKING:
    from armctl.arm.core import Arm
    from armctl.arm.follow import Follow

log = logging.getLogger(__name__)

DEFAULT_HOLD_AFTER = 0.1  # s, as teleop's leader timeout
DEFAULT_LEASE_TTL = 2.0  # s
QUEUE_DEPTH = 8


#: Zenoh's own log, for a served arm: the TLS and QUIC links' warnings (each refused handshake:
#: "peer sent no certificates", "invalid peer certificate: UnknownIssuer"), errors otherwise;
#: ``RUST_LOG`` replaces it (docs/security.md)
ZENOH_LOG = "error,zenoh_link_tls=warn,zenoh_link_quic=warn"
_zenoh_log_started = False


def start_zenoh_log() -> None:
    """Let Zenoh log what only it sees: a client refused during the TLS handshake (without a
    certificate, or with one no configured CA signed) never reaches armctl, so without this
    line a refused client leaves no trace on the server. Once per process; Zenoh writes the
    lines to standard output, one per refusal."""
    global _zenoh_log_started
    if _zenoh_log_started:
        return
    _zenoh_log_started = True
    with contextlib.suppress(Exception):  # already set up by the program embedding armctl
        import zenoh

        zenoh.init_log_from_env_or(ZENOH_LOG)


def _now_ms(t: float) -> float:
    return round(t, 6)


class ArmServer(Commands):
    """Serve ``arm`` (opened) on ``session`` under ``name``. ``serve()`` runs the arm's loop;
    the commands it runs are ``Commands``'s (``armctl.remote.commands``)."""

    def __init__(self, arm: Arm, session: Any, name: str, *,
                 hold_after: float = DEFAULT_HOLD_AFTER, lease_ttl: float = DEFAULT_LEASE_TTL,
                 clock: Callable[[], float] = time.monotonic,
                 say: Callable[[str], None] | None = None) -> None:
        if not (0.005 <= hold_after <= 5.0):
            raise UsageError(f"hold_after must be 0.005..5 s, not {hold_after}",
                             param="hold_after")
        if not (hold_after < lease_ttl <= 600):
            raise UsageError(f"lease_ttl must be more than hold_after and at most 600 s, "
                             f"not {lease_ttl}", param=("lease_ttl", "hold_after"))
        self.arm = arm
        self.session = session
        self.name = p.check_name(name)
        self.hold_after = float(hold_after)
        self.clock = clock  # the server's clock: state times, silence (injectable for tests)
        self.lease = Lease(lease_ttl, clock=clock, name=name)
        self.period = float(arm.dt)
        self.say = say or (lambda m: print(f"armctl serve: {name}: {m}", file=sys.stderr,
                                           flush=True))
        self._jobs: queue.Queue[tuple[Any, p.CmdMsg]] = queue.Queue(QUEUE_DEPTH)
        self._lock = threading.Lock()
        self._closing = threading.Event()
        self._stops = 0  # stop requests so far: a move or stream ends when this changes
        self._target: p.Target | None = None
        # (client, epoch, seq) of the newest target or heartbeat taken, and of the newest command
        self._target_seq: tuple[str, int, int] = ("", -1, -1)
        self._last_cmd: tuple[str, int, int] = ("", -1, -1)
        self._follow: Follow | None = None
        self._follow_owner: tuple[str, int] = ("", -1)
        self._follow_stops = 0
        self._stream: dict[str, Any] | None = None  # the stream, as the state says it
        self._moving: dict[str, Any] | None = None
        self._goals: dict[int, int] = {}
        self._q: list[float] | None = None
        self._read_t = 0.0
        self._health: dict[str, Any] = {"ok": True, "error": None}
        self._state_seq = 0
        self._last_pub = -math.inf
        self.holds: list[dict[str, Any]] = []  # every fail-safe hold: why, how long silent
        self.refused = 0  # payloads refused by the schema or the size bound
        self._pub_lock = threading.Lock()
        self._keepalive = threading.Thread(target=self._keep_publishing, daemon=True,
                                           name="armctl-serve-keepalive")
        start_zenoh_log()
        self._declare()

    # ------------------------------------------------------------------ zenoh
    def _declare(self) -> None:
        s, n = self.session, self.name
        # one server per name: a second one would take the same commands (the clients refuse
        # a name two servers answer to; this says it where it is started, as far as it sees)
        for r in s.liveliness().get(p.key(n, "alive"), timeout=0.3):
            if r.ok is not None:
                raise UsageError(f"{n} is already served on the network",
                                 hint="serve this arm under another name",
                                 param="name")
        self._pub = s.declare_publisher(p.key(n, "state"))
        # callbacks, on Zenoh's threads: info and ctl are answered there at once (no bus); a
        # command is decoded, checked and queued for the arm's loop
        self._q_info = s.declare_queryable(p.key(n, "info"), direct(self._serve_info))
        self._q_ctl = s.declare_queryable(p.key(n, "ctl"), direct(self._serve_ctl))
        # stop and time on keys of their own, so that Zenoh's access control can give a
        # read-only client stop and the clock without control (docs/remote.md)
        self._q_stop = s.declare_queryable(p.key(n, "stop"), direct(
            lambda q: self._serve_ctl(q, only=p.Stop)))
        self._q_time = s.declare_queryable(p.key(n, "time"), direct(
            lambda q: self._serve_ctl(q, only=p.TimeQuery)))
        self._q_cmd = s.declare_queryable(p.key(n, "cmd"), direct(self._receive_cmd))
        self._sub = s.declare_subscriber(p.key(n, "target"), direct(self._on_target))
        live = s.liveliness()
        self._clients = live.declare_subscriber(p.key(n, "clients/*"), direct(self._on_client))
        self._token = live.declare_token(p.key(n, "alive"))
        self._keepalive.start()

    def _keep_publishing(self) -> None:
        """While the arm's loop is in a long call with no step (a move's arrival wait, a
        grasp), the state still goes out, with its old read time: the server is alive (clients
        wait on), the reading is as old as it says (clients do not act on it)."""
        quiet = max(4 * self.period, 0.1)
        while not self._closing.wait(quiet / 2):
            if self.clock() - self._last_pub > quiet:
                self.publish()

    def close(self) -> None:
        self._closing.set()
        for ent in (self._token, self._clients, self._sub, self._q_cmd, self._q_ctl,
                    self._q_stop, self._q_time, self._q_info, self._pub):
            with contextlib.suppress(Exception):
                ent.undeclare()

    def _reply(self, query: Any, data: dict[str, Any]) -> None:
        data.setdefault("t", self.clock())
        try:
            payload = p.encode(data)
        except Exception as exc:  # a bug: say it, and still answer
            self.say(f"internal error: reply not encodable: {exc}")
            payload = p.encode({"ok": False, "t": self.clock(), "error": p.error_info(
                p.RemoteError(f"{self.name}: internal server error: {exc}"))})
        with contextlib.suppress(Exception):  # the client may be gone: nothing to tell it
            query.reply(query.key_expr, payload)
        with contextlib.suppress(Exception):
            query.drop()

    def _reply_error(self, query: Any, exc: ArmError) -> None:
        self._reply(query, {"ok": False, "error": p.error_info(exc)})

    @staticmethod
    def _payload(query: Any) -> bytes:
        return b"" if query.payload is None else bytes(query.payload.to_bytes())

    # ------------------------------------------------------------------ receivers
    def _serve_info(self, query: Any) -> None:
        self._reply(query, {"ok": True, "result": self.info()})

    def info(self) -> dict[str, Any]:
        return report.info(self.arm, self.name, hold_after=self.hold_after,
                           lease_ttl=self.lease.ttl, period=self.period)

    def _serve_ctl(self, query: Any, only: type | None = None) -> None:
        try:
            msg = p.decode_ctl(self._payload(query))
            if only is not None and not isinstance(msg, only):
                raise p.ProtocolError(f"{query.key_expr} takes {only.__name__} messages only")
            self._reply(query, {"ok": True, "result": self._ctl(msg)})
        except ArmError as exc:
            if isinstance(exc, p.ProtocolError):
                self.refused += 1
            self._reply_error(query, exc)

    def _ctl(self, msg: p.CtlMsg) -> dict[str, Any]:
        if isinstance(msg, p.TimeQuery):
            return {"server_time": self.clock()}
        if isinstance(msg, p.Stop):
            with self._lock:
                self._stops += 1
            cancelled = 0
            while True:  # commands queued before the stop never run
                try:
                    query, _ = self._jobs.get_nowait()
                except queue.Empty:
                    break
                cancelled += 1
                self._reply_error(query, MoveInterrupted(
                    f"{self.name}: cancelled by a stop from {msg.client} before it ran",
                    hint=""))
            self.say(f"stop from {msg.client}")
            return {"stopped": True, "cancelled": cancelled}
        if isinstance(msg, p.Acquire):
            h = self.lease.acquire(msg.client)
            return {"epoch": h.epoch, "ttl_s": self.lease.ttl, "hold_after_s": self.hold_after,
                    "granted_t": h.heard}
        if isinstance(msg, p.Renew):
            h = self.lease.heard(msg.client, msg.epoch)
            return {"epoch": h.epoch}
        assert isinstance(msg, p.Release)
        self.lease.release(msg.client, msg.epoch)
        return {"released": True}

    def _receive_cmd(self, query: Any) -> None:
        try:
            msg = p.decode_cmd(self._payload(query))
        except ArmError as exc:
            self.refused += 1
            self._reply_error(query, exc)
            return
        try:
            self._jobs.put_nowait((query, msg))
        except queue.Full:
            self._reply_error(query, p.ControlHeldError(
                f"{self.name} is busy: {QUEUE_DEPTH} commands are queued",
                hint="wait for them to finish"))

    def _on_target(self, sample: Any) -> None:
        """A streamed target or a heartbeat (Zenoh's thread: decode, check, store; no bus)."""
        try:
            msg = p.decode_target(bytes(sample.payload.to_bytes()))
        except ArmError:
            self.refused += 1
            return
        with self._lock:
            c, e, s = self._target_seq
            if (c, e) == (msg.client, msg.epoch) and msg.seq <= s:
                return  # late or replayed: neither taken nor counted as the client heard
            try:
                self.lease.heard(msg.client, msg.epoch)
            except ArmError:  # not the holder's, or of an ended lease
                self.refused += 1
                return
            self._target_seq = (msg.client, msg.epoch, msg.seq)
            if msg.kind != "beat":
                self._target = msg

    def _on_client(self, sample: Any) -> None:
        import zenoh

        if sample.kind != zenoh.SampleKind.DELETE:
            return
        client = str(sample.key_expr).rsplit("/", 1)[-1]
        h = self.lease.holder()
        if h is not None and h.client == client:
            self.lease.end(f"{client} disappeared from the network")
            self.say(f"{client} disappeared: its lease ended")

    # ------------------------------------------------------------------ the arm's loop
    def serve(self, until: Callable[[], bool] | None = None) -> None:
        """Run the arm's loop until ``until()`` is true, ``close()`` or Ctrl-C."""
        self.say(f"serving {self.arm.config.name} ({'simulated' if self.arm.simulated else 'real'}"
                 f"), hold after {self.hold_after * 1000:.0f} ms of silence")
        next_t = self.clock()
        while not self._closing.is_set() and not (until is not None and until()):
            if self._follow is None:
                try:
                    job = self._jobs.get(timeout=max(0.0, next_t - self.clock()))
                except queue.Empty:
                    job = None
                if job is not None:
                    self._run_job(*job)
                    next_t = self.clock()
                    continue
            self._cycle()
            next_t += self.period
            now = self.clock()
            if self._follow is not None:
                with contextlib.suppress(queue.Empty):  # a command during a stream
                    self._run_job(*self._jobs.get_nowait())
                time.sleep(max(0.0, next_t - self.clock()))
            if next_t < now - self.period:  # late (a slow read): no burst to catch up
                next_t = now

    def _cycle(self) -> None:
        f = self._follow
        try:
            if f is not None:
                self._feed(f)
            if self._follow is not None:
                self._follow.step()
                self._goals = dict(self._follow.last_goals)
                # the step read the servos back already (or raised): its reading is the state,
                # not a second read in the same control period
                present = self._follow.present
                assert present is not None
                self._take(self.arm.joints.angles_from_dict(present))
            else:
                self._read()
            self._health = {"ok": True, "error": None}
        except ArmError as exc:
            self._health = {"ok": False, "error": str(exc)}
            if self._follow is not None:
                self._end_follow(f"the stream stopped: {exc}")
            time.sleep(self.period)  # a bus that fails is retried at the control rate
        self.publish()

    def _read(self) -> None:
        self._take(self.arm.read_vector())

    def _take(self, q: Any) -> None:
        """A reading just made (``read_vector``, or a stream step's read-back) becomes the
        state's joints, with the time it was taken."""
        t = self.clock()
        self._q = [float(v) for v in q]  # before its time: a state never looks newer than it is
        self._read_t = t

    def _feed(self, f: Follow) -> None:
        client, epoch = self._follow_owner
        silent = self.lease.silent_for(client, epoch)
        if self._stops != self._follow_stops:
            self._end_follow("stopped by a stop request")
            return
        if silent > self.hold_after:
            self._fail_safe(client, silent, "the stream")
            return
        with self._lock:
            tgt, self._target = self._target, None
        if tgt is None or (tgt.client, tgt.epoch) != (client, epoch):
            return
        assert self._stream is not None
        try:
            if tgt.kind == "tip":
                f.set_tip(tgt.tip, None if tgt.pitch is None else float(tgt.pitch))
            elif tgt.vector:
                f.set_vector(np.asarray(tgt.vector, float))
            else:
                f.set_joints(tgt.joints)
            self._stream.update(seq=tgt.seq)
        except (ArmError, ValueError, IndexError) as exc:  # the latest refusal stays said
            err = exc if isinstance(exc, ArmError) else p.ProtocolError(str(exc))
            self._stream.update(seq=tgt.seq, error=p.error_info(err), error_seq=tgt.seq)
        if f.saturate:
            self._stream["held"] = [str(h) for h in f.held]
            self._stream["workspace_hold"] = f.workspace_hold

    def _fail_safe(self, client: str, silent: float, what: str) -> None:
        why = (f"{client} silent for {silent:.3f} s (limit {self.hold_after:.3f} s)"
               if math.isfinite(silent) else f"the lease of {client} ended"
               f" ({self.lease.ended or 'released'})")
        self.holds.append({"t": self.clock(), "silent_s": silent, "what": what})
        self.lease.end(f"{client} went silent during {what}")
        if self._follow is not None:
            self._end_follow(f"held: {why}")
        self.say(f"{what} held: {why}")

    def _end_follow(self, why: str) -> None:
        f, self._follow = self._follow, None
        if f is not None:
            f.hold()  # the servos keep their last goal: the arm holds where it is
            f.close()
        if self._stream is not None:
            self._stream.update(active=False, ended=why)

    def publish(self) -> None:
        with self._pub_lock:
            self._publish()

    def _publish(self) -> None:
        now = self.clock()
        h = self.lease.holder()
        tip = None
        if self._q is not None:
            with contextlib.suppress(ArmError):
                tip = [float(v) for v in self.arm.tip(self._q_array())]
        self._state_seq += 1
        state = {
            "name": self.name, "seq": self._state_seq, "t": now, "read_t": self._read_t,
            "joints": (None if self._q is None
                       else dict(zip(self.arm.names, self._q, strict=True))),
            "tip": tip, "goals": {str(k): v for k, v in self._goals.items()},
            "moving": self._moving, "stream": self._stream, "health": self._health,
            "holder": None if h is None else {"client": h.client, "epoch": h.epoch,
                                              "for_s": now - h.since,
                                              "silent_s": now - h.heard},
            "lease_ended": self.lease.ended, "holds": len(self.holds),
        }
        with contextlib.suppress(Exception):
            self._pub.put(p.encode(state))
        self._last_pub = now

    def _q_array(self) -> Any:
        return np.asarray(self._q, float)


__all__ = ["DEFAULT_HOLD_AFTER", "DEFAULT_LEASE_TTL", "ArmServer", "RemoteStop",
           "start_zenoh_log"]
