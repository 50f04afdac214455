"""A served arm with the ``Arm``'s face: ``armctl.remote.connect("lab/arm1")``.

Why the same face: code written for a local ``Arm`` (``read_joints``, ``move_to``, ``jog``,
``follow()``, ``stop``) runs against a served one, and fails the same way: a refusal on the
server comes back as the same ``armctl.errors`` type with the server's message (a
``JointLimitError`` stays a ``JointLimitError``, exit code and all).

What the client adds for the network:

* it acquires the control lease on its first moving command, and while it holds it a heartbeat
  thread renews it every ``hold_after / 5`` (the server holds the arm after ``hold_after`` of
  silence, and ends the lease: a client that was frozen or cut off must acquire it again);
* it never acts on a state older than ``max_state_age``: states carry the server's read time,
  and the offset between the two clocks is estimated from query round trips (the sample with the
  shortest round trip, NTP's rule: its error is at most half that round trip);
* a server that dies is noticed by its Zenoh liveliness token (or by its state stopping) and
  raises ``RemoteError`` naming it, also in the middle of a move.
"""

from __future__ import annotations

import atexit
import contextlib
import itertools
import math
import os
import socket
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from armctl.errors import UsageError
from armctl.remote import protocol as p
from armctl.remote.follow import RemoteFollow
from armctl.remote.net import direct, endpoints_from_env, open_session, zenoh_module

#: a state older than this (s, at the server's clock) is not acted on
DEFAULT_MAX_STATE_AGE = 0.5
#: the longest a command may take (a slow move and its arrival wait); the server's death is
#: noticed long before, by its liveliness token or its silent state
COMMAND_TIMEOUT = 300.0
#: no state for this long (s) while waiting on a command: the server is frozen or cut off
STATE_SILENCE = 2.0


def client_id() -> str:
    host = "".join(c if c.isalnum() or c in "-_." else "-" for c in socket.gethostname())
    return f"{host[:40]}-{os.getpid()}-{os.urandom(3).hex()}"


def connect(name: str, *, endpoints: Sequence[str] | None = None,
            zenoh_config: Path | None = None, max_state_age: float = DEFAULT_MAX_STATE_AGE,
            timeout: float = 3.0) -> RemoteArm:
    """Connect to the arm served as ``name``; raises ``RemoteError`` if none answers within
    ``timeout`` s. ``endpoints``: where to connect (default ``ARMCTL_ZENOH_CONNECT``, else
    ``tcp/127.0.0.1:7447``)."""
    p.check_name(name)
    eps = list(endpoints) if endpoints is not None else (
        [] if zenoh_config is not None and not os.environ.get("ARMCTL_ZENOH_CONNECT")
        else endpoints_from_env())
    session = open_session(connect=eps or None, config_file=zenoh_config)
    try:
        return RemoteArm(session, name, max_state_age=max_state_age, timeout=timeout,
                         where=", ".join(eps) or "the endpoints of the Zenoh config")
    except BaseException:
        session.close()
        raise


def is_pattern(name: str) -> bool:
    """Does ``name`` name several arms (a Zenoh key expression with ``*``, ``**`` or ``$*``)?"""
    return "*" in name


def served_names(session: Any, pattern: str, timeout: float) -> list[str]:
    """The names of the arms served under the key expression ``pattern`` (``lab/*``), from
    their Zenoh liveliness tokens (``NAME/alive``), sorted; what ``armctl list`` shows."""
    zenoh = zenoh_module()
    try:
        zenoh.KeyExpr(f"{pattern}/alive")
    except Exception as exc:  # zenoh.ZError: not a key expression
        why = str(exc).split(" at /")[0].splitlines()[0][:160]
        raise UsageError(f"{pattern!r} is not a pattern of served arms' names: {why}",
                         hint="a Zenoh key expression, e.g. 'lab/*', 'lab/**' or "
                         "'lab/arm$*'") from None
    live = session.liveliness().get(f"{pattern}/alive", timeout=timeout)
    return sorted({str(r.ok.key_expr)[: -len("/alive")] for r in live if r.ok is not None})


class RemoteArm:
    """The client of one served arm. Use as a context manager (it releases control and closes
    its session on exit)."""

    def __init__(self, session: Any, name: str, *, max_state_age: float = DEFAULT_MAX_STATE_AGE,
                 timeout: float = 3.0, where: str = "", owns_session: bool = True) -> None:
        self.session = session
        #: close the session with this client (False: it is shared, e.g. by a row of arms)
        self.owns_session = owns_session
        self.name = name
        self.where = where
        self.max_state_age = float(max_state_age)
        self.client = client_id()
        self._seq = itertools.count(1)
        self.epoch = 0
        self._closed = False
        self._granted_t = math.inf  # when the server granted the lease (its clock)
        self._lock = threading.Lock()
        self._state: dict[str, Any] | None = None
        self._state_at = -math.inf  # local monotonic time the newest state arrived
        self._state_cv = threading.Condition()
        self._gone: str | None = None
        self._beat: threading.Thread | None = None
        self._beat_stop = threading.Event()
        self._target: dict[str, Any] | None = None  # a follow's newest target, re-sent on beats
        self.offset = 0.0  # server clock - local clock (s)
        self.rtt = math.inf
        zenoh = zenoh_module()
        self._zenoh = zenoh
        live = session.liveliness()
        self._token = live.declare_token(p.key(name, f"clients/{self.client}"))
        self._alive = live.declare_subscriber(p.key(name, "alive"), direct(self._on_alive),
                                              history=True)
        self._sub = session.declare_subscriber(p.key(name, "state"), direct(self._on_state))
        self._pub = session.declare_publisher(p.key(name, "target"),
                                              congestion_control=zenoh.CongestionControl.DROP,
                                              express=True)
        self.info = self._get_info(timeout)
        if self.info.get("protocol") != p.PROTOCOL:
            raise p.RemoteError(f"{name} speaks remote protocol {self.info.get('protocol')!r}, "
                                f"this client {p.PROTOCOL}", hint="use the same armctl version")
        self.names: tuple[str, ...] = tuple(str(n) for n in self.info.get("names", []))
        self.hold_after = p.finite(self.info.get("hold_after_s"), "info")
        self.sync_clock()
        # a script that never closes its client still releases control and its session at exit
        atexit.register(self.close)

    # ------------------------------------------------------------------ plumbing
    def _on_alive(self, sample: Any) -> None:
        if sample.kind != self._zenoh.SampleKind.DELETE:
            # back (the connection restored): reachable again; the lease it held did not
            # survive (the server ended it when this client vanished), so nothing resumes
            self._gone = None
            return
        self._gone = f"{self.name}: the served arm went away (its server stopped or the " \
            "network to it was cut)"
        with self._state_cv:
            self._state_cv.notify_all()

    def _on_state(self, sample: Any) -> None:
        try:
            st = p.decode_json(bytes(sample.payload.to_bytes()), "state")
            p.finite(st.get("read_t"), "state read_t")
        except p.ProtocolError:
            return  # a state that does not parse is not a state: the newest good one stands
        with self._state_cv:
            self._state = st
            self._state_at = time.monotonic()
            h = st.get("holder")
            newer = isinstance(st.get("t"), float) and st["t"] > self._granted_t
            if self.epoch and newer and (not isinstance(h, dict) or h.get("client") != self.client
                               or h.get("epoch") != self.epoch):
                self.epoch = 0  # our lease ended on the server: never act as if we held it
            self._state_cv.notify_all()

    def _get_info(self, timeout: float) -> dict[str, Any]:
        """The served arm's description; refused if more than one server answers as this name
        (two hosts serving "lab/arm1" by mistake: a command would move both arms)."""
        infos: list[dict[str, Any]] = []
        # every reply, not consolidated into one: two servers must show as two
        for r in self.session.get(p.key(self.name, "info"), timeout=timeout,
                                  consolidation=self._zenoh.ConsolidationMode.NONE):
            if r.ok is not None:
                data = p.decode_json(bytes(r.ok.payload.to_bytes()), "info reply")
                if data.get("ok") and isinstance(data.get("result"), dict):
                    infos.append(data["result"])
        if len(infos) > 1:
            raise p.RemoteError(f"{len(infos)} servers answer as {self.name}: refusing to drive "
                                "any of them (a command would reach them all)",
                                hint="serve each arm under its own name",
                                param="name")
        if not infos:
            raise p.RemoteError(f"no served arm answers as {self.name} "
                                f"(at {self.where or '?'})")
        return infos[0]

    def _call(self, leaf: str, msg: dict[str, Any], timeout: float = 10.0) -> dict[str, Any]:
        """One query; its reply's result, or the error it carries, raised as its own type."""
        if self._gone:
            raise p.RemoteError(self._gone)
        t0 = time.monotonic()
        got: list[Any] = []
        done = threading.Event()

        def on_reply(r: Any) -> None:
            got.append(r)
            done.set()

        self.session.get(p.key(self.name, leaf), direct(on_reply, done.set),
                         payload=p.encode(msg), timeout=timeout,
                         consolidation=self._zenoh.ConsolidationMode.NONE)
        # wait for the reply (or the query's end), watching the server meanwhile: a move may
        # take minutes, a server that died or froze must not
        while not done.wait(0.05):
            if self._gone:
                raise p.RemoteError(f"{self._gone}, during {msg.get('op')}")
            quiet = time.monotonic() - max(self._state_at, t0)
            if quiet > STATE_SILENCE:
                raise p.RemoteError(f"{self.name}: the server stopped answering during "
                                    f"{msg.get('op')} (no state for {quiet:.1f} s)")
        reply = got[0] if got else None
        if reply is None or reply.ok is None:
            raise p.RemoteError(f"{self.name}: no reply to {msg.get('op')} within "
                                f"{timeout:.1f} s (at {self.where or '?'})")
        data = p.decode_json(bytes(reply.ok.payload.to_bytes()), "reply")
        if not data.get("ok"):
            raise p.error_from(data.get("error"), self.name)
        result = data.get("result")
        return result if isinstance(result, dict) else {}

    @property
    def gone(self) -> str | None:
        """Why the served arm is gone (its liveliness token vanished), or None."""
        return self._gone

    @property
    def latest_state(self) -> dict[str, Any] | None:
        """The newest state received, whatever its age (``state()`` checks the age)."""
        return self._state

    def clear_target(self) -> None:
        """No streamed target to re-send on heartbeats (a follow ended or begins)."""
        self._target = None

    def command(self, op: str, control: bool = True, timeout: float = COMMAND_TIMEOUT,
                **fields: Any) -> dict[str, Any]:
        """One command of the protocol (``protocol.CmdMsg``), by its op name."""
        return self._cmd(op, control, timeout, **fields)

    def _cmd(self, op: str, control: bool = True, timeout: float = COMMAND_TIMEOUT,
             **fields: Any) -> dict[str, Any]:
        if control and not self.epoch:
            self.acquire()
        with self._lock:
            seq = next(self._seq)
        return self._call("cmd", {"op": op, "client": self.client, "epoch": self.epoch,
                                  "seq": seq, **fields}, timeout=timeout)

    def sync_clock(self, samples: int = 5) -> float:
        """Estimate the server's clock offset from ``samples`` time queries: the one with the
        shortest round trip (its error is at most half of it). Returns the offset (s)."""
        best = (math.inf, 0.0)
        for _ in range(samples):
            t0 = time.monotonic()
            r = self._call("time", {"op": "time", "client": self.client}, timeout=2.0)
            t1 = time.monotonic()
            ts = p.finite(r.get("server_time"), "time reply")
            if t1 - t0 < best[0]:
                best = (t1 - t0, ts - (t0 + t1) / 2)
        self.rtt, self.offset = best
        return self.offset

    def server_now(self) -> float:
        return time.monotonic() + self.offset

    # ------------------------------------------------------------------ control
    def acquire(self) -> int:
        """Take control (the lease): one client at a time; others get ``ControlHeldError``."""
        r = self._call("ctl", {"op": "acquire", "client": self.client})
        self._granted_t = p.finite(r.get("granted_t"), "acquire reply")
        self.epoch = int(r["epoch"])
        self._start_beat()
        return self.epoch

    def release(self) -> None:
        self._beat_stop.set()
        if self.epoch and not self._gone:
            with contextlib.suppress(p.RemoteError):
                self._call("ctl", {"op": "release", "client": self.client,
                                   "epoch": self.epoch}, timeout=2.0)
        self.epoch = 0

    def _start_beat(self) -> None:
        if self._beat is not None and self._beat.is_alive():
            return
        self._beat_stop.clear()
        self._beat = threading.Thread(target=self._beat_loop, name="armctl-remote-beat",
                                      daemon=True)
        self._beat.start()

    def _beat_loop(self) -> None:
        period = self.hold_after / 5
        while not self._beat_stop.wait(period):
            if not self.epoch:
                continue
            msg = dict(self._target or {"kind": "beat"})
            with self._lock, contextlib.suppress(Exception):  # sent in sequence order
                msg.update(client=self.client, epoch=self.epoch, seq=next(self._seq))
                self._pub.put(p.encode(msg))

    def put_target(self, fields: dict[str, Any]) -> None:
        """Stream a target (the follow's); the heartbeat re-sends the newest one."""
        self._target = fields
        with self._lock:  # sent in sequence order (the heartbeat sends too)
            msg = {**fields, "client": self.client, "epoch": self.epoch, "seq": next(self._seq)}
            self._pub.put(p.encode(msg))

    def stop(self) -> dict[str, Any]:
        """Stop whatever the arm does (any client may, with or without control): a move or a
        stream ends at its next control step, holding; queued commands are cancelled."""
        return self._call("stop", {"op": "stop", "client": self.client}, timeout=5.0)

    # ------------------------------------------------------------------ reading
    def state(self, max_age: float | None = None) -> dict[str, Any]:
        """The newest state, no older than ``max_age`` (default ``max_state_age``) at the
        server's clock; waits that long for a fresh one, else ``StaleStateError``."""
        bound = self.max_state_age if max_age is None else max_age
        deadline = time.monotonic() + max(bound, 0.05) + 1.0
        with self._state_cv:
            while True:
                if self._gone:
                    raise p.RemoteError(self._gone)
                st = self._state
                if st is not None:
                    age = self.server_now() - float(st["read_t"])
                    if age <= bound:
                        return st
                left = deadline - time.monotonic()
                if left <= 0:
                    what = "no state" if st is None else f"its newest state is {age:.2f} s old"
                    raise p.StaleStateError(f"{self.name}: {what} (bound {bound:.2f} s)")
                self._state_cv.wait(min(left, 0.05))

    def read_joints(self) -> dict[str, float]:
        """Present angle of every joint (rad), from a state no older than the bound."""
        joints = self.state().get("joints")
        if not isinstance(joints, dict) or set(joints) != set(self.names):
            raise p.StaleStateError(f"{self.name}: the state carries no joint reading",
                                    hint="check the server's bus (its state says why)")
        return {n: p.finite(joints[n], f"joint {n}") for n in self.names}

    def read_vector(self) -> list[float]:
        j = self.read_joints()
        return [j[n] for n in self.names]

    def read_pose(self) -> list[float]:
        tip = self.state().get("tip")
        if not isinstance(tip, list):
            raise p.StaleStateError(f"{self.name}: the state carries no tip")
        return [p.finite(v, "tip") for v in tip]

    def read(self) -> dict[str, Any]:
        """A fresh read on the server (its loop reads the servos for this)."""
        return self._cmd("read", control=False, timeout=10.0)

    # ------------------------------------------------------------------ moving
    def plan_move_to(self, target: Sequence[float], **kw: Any) -> dict[str, Any]:
        return self._cmd("move_to", target=[float(v) for v in target], plan_only=True, **kw)

    def move_to(self, target: Sequence[float], **kw: Any) -> dict[str, Any]:
        """The tip to ``target`` (m), like ``Arm.move_to`` (``pitch``, ``elbow``, ``path``,
        ``speed``, ``duration``); the result is the move's report (plan, arrival, final)."""
        return self._cmd("move_to", target=[float(v) for v in target], **kw)

    def plan_move_joints(self, targets: Mapping[str, float], **kw: Any) -> dict[str, Any]:
        return self._cmd("move_joints", targets=dict(targets), plan_only=True, **kw)

    def move_joints(self, targets: Mapping[str, float], **kw: Any) -> dict[str, Any]:
        return self._cmd("move_joints", targets={k: float(v) for k, v in targets.items()}, **kw)

    def jog(self, joint: str, delta: float) -> dict[str, Any]:
        return self._cmd("jog", joint=joint, delta=float(delta))

    def home(self) -> dict[str, Any]:
        return self._cmd("home")

    def gripper(self, fraction: float) -> dict[str, Any]:
        return self._cmd("gripper", fraction=float(fraction))

    def grasp(self, force: float | None = None) -> dict[str, Any]:
        return self._cmd("grasp", force=force)

    def set_torque(self, on: bool) -> dict[str, Any]:
        return self._cmd("torque", on=bool(on))

    def follow(self, *, saturate: bool = False) -> RemoteFollow:
        """A stream of targets, as ``Arm.follow()``: ``with arm.follow() as f: f.set_tip(...)``.
        The server steps it at its control rate, within the same limits and checks."""

        return RemoteFollow(self, saturate=saturate)

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        atexit.unregister(self.close)
        if self._closed:
            return
        self._closed = True
        self.release()
        if self._beat is not None:
            self._beat.join(timeout=1.0)
        for ent in (self._pub, self._sub, self._alive, self._token):
            with contextlib.suppress(Exception):
                ent.undeclare()
        if self.owns_session:
            with contextlib.suppress(Exception):
                self.session.close()

    def __enter__(self) -> RemoteArm:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

