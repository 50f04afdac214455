"""The owner's side of the telemetry channel: ``Publisher`` (``armctl.telemetry`` says why it is
built as it is)."""

from __future__ import annotations

import contextlib
import json
import logging
import operator
import os
import secrets
import signal
import socket
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from armctl.errors import ArmError
from armctl.telemetry.base import (
    CRED,
    MAX_REQUEST,
    PLAN_POINTS,
    RATE_HZ,
    RETRY_LINK_S,
    STOP_DEBOUNCE_S,
    VERSION,
    ZENOH_HINT,
    command_line,
    link_config,
    link_key,
    paths,
    plain_text,
    zenoh_or_none,
)

log = logging.getLogger(__name__)


def _callback(zenoh: Any, fn: Callable[[Any], None]) -> Any:
    """A callback run on Zenoh's own thread: no Python thread of its own to keep the
    interpreter from exiting; each of these is short (store, or check and reply)."""
    return zenoh.handlers.Callback(fn, None, indirect=False)


# ---------------------------------------------------------------------- publishing
class Publisher:
    """The owner's side: keeps what the bus reads and writes, and publishes it to followers.

    ``note_*`` are called from the bus, in the control loop: they store a reference, and only
    while a follower's subscription matches, at most ``RATE_HZ`` times a second, send it. The
    thread ``armctl-telemetry`` only answers the doorbell (it sleeps in ``recvmsg`` otherwise);
    the Zenoh session opens at the first ring."""

    def __init__(self, port: str, *, rate_hz: float = RATE_HZ,
                 on_stop: Callable[[str], None] | None = None) -> None:
        self.port = port
        self.path, self.sock_path = paths(port, create=True)
        self.endpoint_path = self.sock_path.with_suffix(".z")
        self.key = link_key(port)
        self.session = secrets.token_hex(8)
        self.period = 1.0 / rate_hz
        #: what a stop request does (default: SIGINT to this process, as Ctrl-C); gets who asked
        self.on_stop = on_stop or _interrupt_self
        self.reads: dict[str, tuple[float, Mapping[int, int]]] = {}
        self.goals: tuple[float, Mapping[int, int]] | None = None
        #: servo id -> (register values, each one's read time, the last error byte): merged,
        #: since a status read, a torque read and a health read each bring other registers
        self.blocks: dict[int, tuple[dict[str, int], dict[str, float], int]] = {}
        self.plan: tuple[float, tuple[int, ...], Any] | None = None
        self._plan_doc: tuple[Any, str] | None = None
        #: a follower's subscription matches (Zenoh's matching status): only then is anything sent
        self.following = False
        self.sent = 0
        #: requests refused: malformed, another session, another user, or a stop too soon
        self.refused = 0
        self._next_send = 0.0
        self._last_stop = -1e9
        self._link_tried = -1e9
        self._z: Any = None  # the Zenoh session, once a follower rang
        self._pub: Any = None
        self._link_parts: list[Any] = []
        self._closed = threading.Event()
        self._send_lock = threading.Lock()
        self._link_lock = threading.Lock()
        command, label = command_line()
        self._head: dict[str, Any] = {
            "v": VERSION, "pid": os.getpid(), "uid": os.getuid(), "label": label,
            "command": command, "port": port, "session": self.session,
            "sock": str(self.sock_path)}
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            # ours to replace: only the port's lock holder publishes on this port's channel
            for stale in (self.sock_path, self.endpoint_path, _lock_of(self.endpoint_path)):
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(stale)
            self._sock.bind(str(self.sock_path))
            os.chmod(self.sock_path, 0o600)
            if hasattr(socket, "SO_PASSCRED"):
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_PASSCRED, 1)
            _write_file(self.path, json.dumps(self._head).encode())
        except BaseException:
            self._sock.close()
            with contextlib.suppress(OSError):
                os.unlink(self.sock_path)
            raise
        self._thread = threading.Thread(target=self._run, name="armctl-telemetry", daemon=True)
        self._thread.start()

    # the hooks: called in the control loop, so they do as little as they can
    def note_read(self, name: str, values: Mapping[int, int]) -> None:
        now = time.monotonic()
        self.reads[name] = (now, values)
        if self.following and now >= self._next_send:
            self.send(now)

    def note_write(self, name: str, values: Mapping[int, int]) -> None:
        if name == "goal_position":
            now = time.monotonic()
            self.goals = (now, dict(values))
            if self.following and now >= self._next_send:
                self.send(now)

    def note_block(self, servo_id: int, values: Mapping[str, int], error: int) -> None:
        now = time.monotonic()
        entry = self.blocks.get(servo_id)
        vals, times = ({}, {}) if entry is None else entry[:2]
        vals.update(values)
        times.update(dict.fromkeys(values, now))
        self.blocks[servo_id] = (vals, times, error)
        if self.following and now >= self._next_send:
            self.send(now)

    def note_plan(self, ids: Sequence[int], ticks: Any) -> None:
        """The path a move is about to stream (``ticks``: samples x ids, not changed after);
        thinned to ``PLAN_POINTS`` and encoded once, at the first send."""
        self.plan = (time.monotonic(), tuple(ids), ticks)

    # sending
    def document(self, now: float | None = None) -> bytes:
        """What a follower gets: the head, and every last value with its time."""
        doc: dict[str, Any] = dict(self._head)
        doc["t"] = time.monotonic() if now is None else now
        doc["reads"] = {name: {"t": t, "values": vals}
                        for name, (t, vals) in list(self.reads.items())}
        if self.goals is not None:
            t, vals = self.goals
            doc["goals"] = {"t": t, "values": vals}
        doc["blocks"] = {sid: {"t": times, "values": vals, "error": err}
                         for sid, (vals, times, err) in list(self.blocks.items())}
        raw = json.dumps(doc, separators=(",", ":"), default=_plain_int)
        plan = self.plan
        if plan is not None:
            if self._plan_doc is None or self._plan_doc[0] is not plan:
                t, ids, ticks = plan  # thinned and encoded once per move, not once per send
                self._plan_doc = (plan, json.dumps(
                    {"t": t, "ids": [int(i) for i in ids], "ticks": _thin(ticks)},
                    separators=(",", ":")))
            raw = raw[:-1] + ',"plan":' + self._plan_doc[1] + "}"
        return raw.encode()

    def send(self, now: float | None = None) -> None:
        """Publish the document now (the hooks do it at ``RATE_HZ``, while followed)."""
        now = time.monotonic() if now is None else now
        pub = self._pub
        if pub is None or not self._send_lock.acquire(blocking=False):
            return  # no link, or another thread is sending this very moment: that send will do
        try:
            self._next_send = now + self.period
            pub.put(self.document(now))  # congestion control DROP: never waits for a follower
            self.sent += 1
        except Exception:  # the view is a convenience: never let it hurt the owner
            log.debug("telemetry send failed", exc_info=True)
        finally:
            self._send_lock.release()

    # the doorbell's thread
    def _run(self) -> None:
        space = socket.CMSG_SPACE(CRED.size)
        while not self._closed.is_set():
            try:
                data, anc, _flags, _addr = self._sock.recvmsg(MAX_REQUEST, space)
            except OSError:
                if self._closed.is_set():
                    return
                log.debug("telemetry socket failed", exc_info=True)
                time.sleep(0.1)
                continue
            if not self._closed.is_set():
                self._on_ring(data, anc)

    def _on_ring(self, data: bytes, anc: list[tuple[int, int, bytes]]) -> None:
        for level, kind, payload in anc:
            if level == socket.SOL_SOCKET and kind == getattr(socket, "SCM_CREDENTIALS", -1):
                _pid, uid, _gid = CRED.unpack(payload[:CRED.size])
                if uid != os.getuid():
                    self.refused += 1
                    log.warning("telemetry: refused a ring from uid %d", uid)
                    return
        try:
            req = json.loads(data.decode())
            ok = (isinstance(req, dict) and req.get("session") == self.session
                  and req.get("op") == "ring")
        except (UnicodeDecodeError, ValueError, RecursionError):
            ok = False
        if not ok:
            self.refused += 1
            log.debug("telemetry: ignored a malformed ring")
            return
        self.open_link()

    # the link
    def open_link(self) -> bool:
        """Open the Zenoh session (once; a failure is said in the head file and tried again
        at a ring ``RETRY_LINK_S`` later). True if the link is open."""
        with self._link_lock:
            if self._z is not None:
                return True
            now = time.monotonic()
            if self._closed.is_set() or now - self._link_tried < RETRY_LINK_S:
                return False
            self._link_tried = now
            zenoh = zenoh_or_none()
            if zenoh is None:
                self._say_link({"error": "it has no eclipse-zenoh to publish with",
                                "hint": ZENOH_HINT})
                return False
            try:
                self._open(zenoh)
            except Exception as exc:  # zenoh.ZError: the endpoint could not be made
                self._close_link()
                log.info("no telemetry link for %s: %s", self.port, exc)
                self._say_link({"error": "its telemetry link could not be opened: "
                                + plain_text(str(exc).splitlines()[0] if str(exc) else exc, 160)})
                return False
            return True

    def _open(self, zenoh: Any) -> None:
        endpoint = f"unixsock-stream/{self.endpoint_path}"
        self._z = zenoh.open(link_config(zenoh, listen=[endpoint]))
        for made in (self.endpoint_path, _lock_of(self.endpoint_path)):
            with contextlib.suppress(FileNotFoundError):
                os.chmod(made, 0o600)
        self._pub = self._z.declare_publisher(
            self.key, congestion_control=zenoh.CongestionControl.DROP, express=True)
        self._link_parts.append(self._pub.declare_matching_listener(
            _callback(zenoh, self._on_matching)))
        self._link_parts.append(self._z.declare_queryable(
            f"{self.key}/stop", _callback(zenoh, self._on_stop_query)))
        self.following = bool(self._pub.matching_status.matching)
        self._say_link({"endpoint": endpoint, "zid": str(self._z.zid())})

    def _say_link(self, link: dict[str, Any]) -> None:
        self._head["link"] = link
        with contextlib.suppress(OSError):
            _write_file(self.path, json.dumps(self._head).encode())

    def _on_matching(self, status: Any) -> None:
        self.following = bool(status.matching)
        if self.following:
            self._next_send = 0.0  # the next read goes out at once

    def _on_stop_query(self, query: Any) -> None:
        req: Any = None
        with contextlib.suppress(Exception):
            raw = query.payload.to_bytes() if query.payload is not None else b""
            if len(raw) <= MAX_REQUEST:
                req = json.loads(bytes(raw).decode())
        if not isinstance(req, dict) or req.get("op") != "stop":
            self.refused += 1
            return  # not a request: no answer (the asker times out)
        if req.get("session") != self.session:
            self.refused += 1
            with contextlib.suppress(Exception):
                query.reply_err(b"not this session: the port's holder has changed")
            return
        now = time.monotonic()
        with contextlib.suppress(Exception):
            query.reply(query.key_expr, b'{"ok":true}')
        if now - self._last_stop < STOP_DEBOUNCE_S:
            self.refused += 1
            return  # pressed twice: one stop
        self._last_stop = now
        # printed on the owner's terminal: plain text only (a request of this user's can
        # still carry terminal escapes); the pid is the asker's own word
        by = plain_text(req.get("by", "another program"), 60) or "another program"
        pid = req.get("pid")
        self.on_stop(f"{by} (pid {pid})" if type(pid) is int and pid > 0 else by)

    def _close_link(self) -> None:
        self.following = False
        pub, z, parts = self._pub, self._z, self._link_parts
        self._pub, self._z, self._link_parts = None, None, []
        for part in parts:
            with contextlib.suppress(Exception):
                part.undeclare()
        if pub is not None:
            with contextlib.suppress(Exception):
                pub.undeclare()
        if z is not None:
            with contextlib.suppress(Exception):
                z.close()

    def close(self) -> None:
        """Stop publishing and remove the channel (a crash leaves the files: followers find
        the owner's pid gone and say so)."""
        if self._closed.is_set():
            return
        self._closed.set()
        self.following = False
        with contextlib.suppress(OSError), socket.socket(socket.AF_UNIX,
                                                          socket.SOCK_DGRAM) as wake:
            wake.sendto(b"{}", str(self.sock_path))  # wake the thread from its recvmsg
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._sock.close()
        with self._send_lock, self._link_lock:
            self._close_link()
        for p in (self.path, self.sock_path, self.endpoint_path, _lock_of(self.endpoint_path)):
            with contextlib.suppress(OSError):
                os.unlink(p)


def _lock_of(endpoint: Path) -> Path:
    """Zenoh's lock file beside a ``unixsock-stream`` endpoint."""
    return endpoint.with_name(endpoint.name + ".lock")


def _plain_int(v: Any) -> int:
    """A numpy integer a caller wrote (``sync_write`` accepts them) as a JSON number."""
    try:
        return operator.index(v)
    except TypeError:
        raise TypeError(f"{type(v).__name__} is not a register value") from None


def _write_file(path: Path, raw: bytes) -> None:
    """A whole file or none: a temporary file in the same directory, then a rename."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o600)
    try:
        os.write(fd, raw)
    finally:
        os.close(fd)
    os.replace(tmp, path)


def _thin(ticks: Any) -> list[list[int]]:
    """At most ``PLAN_POINTS`` rows of a path, the last one always kept."""
    rows = len(ticks)
    step = max(1, -(-rows // PLAN_POINTS))
    picked = [[int(v) for v in ticks[k]] for k in range(0, rows, step)]
    if rows and (rows - 1) % step:
        picked.append([int(v) for v in ticks[rows - 1]])
    return picked


def _interrupt_self(who: str) -> None:
    """A stop request: the same as Ctrl-C in this process's terminal."""
    with contextlib.suppress(OSError):
        os.write(2, f"armctl: Stop pressed in {who}: stopping as on Ctrl-C\n".encode())
    os.kill(os.getpid(), signal.SIGINT)


def open_publisher(port: str) -> Publisher | None:
    """A publisher for a port just opened, or None (logged) where the channel cannot be made:
    the owner runs on without it."""
    if os.environ.get("ARMCTL_TELEMETRY", "1") == "0" or not all(
            hasattr(m, n) for m, n in ((socket, "AF_UNIX"), (socket, "CMSG_SPACE"),
                                       (os, "getuid"))):
        return None  # switched off, or not a Unix
    try:
        return Publisher(port)
    except (OSError, ArmError) as exc:
        log.info("no telemetry for %s: %s", port, exc)
        return None
