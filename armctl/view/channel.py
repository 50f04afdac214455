"""The follower's side of a port's telemetry channel (``armctl.telemetry`` is the owner's).

``Follower`` reads the owner's head file (checked: this user's own regular file in this user's
own 0700 directory), binds a socket of its own in that directory, subscribes (renewing the
lease every ``RENEW_S``) and keeps the newest datagram of the owner's session; a new owner on
the port (a new session) starts it afresh. ``request_stop`` asks the owner to stop as on Ctrl-C.

A datagram is kept only if it is the owner's: this user's, from the head file's pid (Linux's
``SCM_CREDENTIALS``: the kernel says who sent it, a sender cannot forge it), of the session
shown, and stamped with a time that is a time (finite, not ahead of this clock). Another process
of this user can still write the head file; what it sends is then still checked value by value
(``armctl.view.follow``: register bounds and the arm's ranges), and the page says where the pose
comes from. Text from the channel (the owner's command line) is shown only as plain text.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
import socket
import stat
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeGuard

from armctl.telemetry import (
    CRED,
    MAX_BYTES,
    RENEW_S,
    VERSION,
    TelemetryError,
    channel_dir,
    channel_name,
    dir_path,
    plain_text,
)

AHEAD_S = 0.1  # a datagram stamped further ahead of this clock than this is not a reading


@dataclass(frozen=True)
class Reading:
    """One read of a channel: the owner, and its document (validated shape, raw values)."""

    pid: int
    command: str  # e.g. "armctl teleop" (the whole command line is ``doc["command"]``)
    session: str
    doc: dict[str, Any]
    age: float  # s since the owner last wrote the file

    def stamped(self, key: str, name: str | None = None) -> tuple[float, dict[int, int]] | None:
        """(age in s, {id: value}) of a read register (``key="reads"``) or of the goals."""
        entry = self.doc.get(key)
        if name is not None:
            entry = entry.get(name) if isinstance(entry, dict) else None
        if not isinstance(entry, dict):
            return None
        t = entry.get("t")
        if not is_stamp(t):
            raise TelemetryError(f"telemetry {key} {name or ''}: {_shown(t)} is not a time of "
                                 "this clock")
        return time.monotonic() - float(t), _int_map(entry.get("values"))


class Follower:
    """The follower's side of one port's channel: the owner's head file, a socket of its own
    (in the same 0700 directory) that the owner sends to, and a subscription it renews."""

    def __init__(self, port: str) -> None:
        self.port = port
        stem = channel_name(port)
        self.path = dir_path() / f"{stem}.json"
        self.sock_path = dir_path() / f"{stem}.sock"
        self._sock: socket.socket | None = None
        self._addr = ""
        self._renewed = -1e9
        self._session: str | None = None
        self._latest: dict[str, Any] | None = None
        #: datagrams dropped: not the owner's (another pid), another session, or malformed
        self.dropped = 0

    def exists(self) -> bool:
        return self.path.exists()

    def head(self) -> dict[str, Any]:
        """The owner's head file, after checking it is this user's own regular file in this
        user's own 0700 directory."""
        channel_dir()
        try:
            fd = os.open(self.path, os.O_RDONLY | os.O_NOFOLLOW)
        except FileNotFoundError:
            raise TelemetryError(f"no telemetry for {self.port}",
                                 hint="the port's holder has stopped, or publishes nothing"
                                 ) from None
        except OSError as exc:
            raise TelemetryError(f"cannot read {self.path}: {exc.strerror}") from None
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                raise TelemetryError(f"{self.path} is not a regular file: refusing it")
            if st.st_uid != os.getuid():
                raise TelemetryError(f"{self.path} belongs to uid {st.st_uid}, not you: "
                                     "refusing to follow it")
            if st.st_mode & 0o077:
                raise TelemetryError(f"{self.path} is readable by others: refusing it")
            if st.st_size > MAX_BYTES:
                raise TelemetryError(f"{self.path} is {st.st_size} bytes: not telemetry")
            raw = os.read(fd, MAX_BYTES + 1)
        finally:
            os.close(fd)
        try:
            doc = json.loads(raw)
            if not isinstance(doc, dict) or doc.get("v") != VERSION:
                raise ValueError("not a version-1 telemetry document")
            if type(doc["pid"]) is not int or doc["pid"] <= 0:
                raise ValueError(f"pid {doc['pid']!r}")
            if not isinstance(doc["session"], str):
                raise ValueError("no session")
        except (ValueError, KeyError, TypeError) as exc:
            raise TelemetryError(f"{self.path} is not armctl telemetry: {exc}") from None
        return doc

    def read(self) -> Reading:
        """The owner's latest values (subscribing, and renewing the subscription, as needed).
        Before the first datagram arrives the reading has the head only (no positions)."""
        head = self.head()
        session = str(head["session"])
        if session != self._session:  # a new owner on this port: start afresh
            self._session, self._latest, self._renewed = session, None, -1e9
        now = time.monotonic()
        if now - self._renewed >= RENEW_S:
            self._subscribe(session)
            self._renewed = now
        self._drain(session, int(head["pid"]))
        doc = dict(self._latest or {})
        doc.update(head)
        try:
            for key in ("reads", "blocks"):
                if not isinstance(doc.get(key, {}), dict):
                    raise ValueError(f"{key} is not a table")
            age = now - float(doc["t"]) if "t" in doc else math.inf
        except (ValueError, TypeError) as exc:
            raise TelemetryError(f"telemetry from pid {head['pid']} is garbled: {exc}") from None
        # shown on the terminal and the page: plain text only
        label = plain_text(head.get("label") or head.get("command", "?"), 80) or "?"
        return Reading(int(head["pid"]), label, session, doc, age)

    def _socket(self) -> socket.socket:
        if self._sock is None:
            _sweep(self.path.parent)
            s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            # short: a socket's address has room for about 100 bytes
            addr = self.path.with_name(f"v{os.getpid()}-{secrets.token_hex(3)}.sock")
            try:
                s.bind(str(addr))
                os.chmod(addr, 0o600)
                if hasattr(socket, "SO_PASSCRED"):
                    s.setsockopt(socket.SOL_SOCKET, socket.SO_PASSCRED, 1)
                s.setblocking(False)
            except OSError as exc:
                s.close()
                raise TelemetryError(f"cannot make a socket to follow with: {exc}") from None
            self._sock, self._addr = s, str(addr)
        return self._sock

    def _subscribe(self, session: str) -> None:
        s = self._socket()
        msg = json.dumps({"op": "sub", "session": session, "addr": self._addr})
        try:
            s.sendto(msg.encode(), str(self.sock_path))
        except OSError as exc:
            raise TelemetryError(f"the port's holder does not answer: {exc.strerror or exc}",
                                 hint="it has stopped (or crashed)") from None

    def _drain(self, session: str, owner: int) -> None:
        """Keep the newest valid datagram of this session from the owner's pid (older ones, and
        anyone else's, are dropped)."""
        s = self._socket()
        space = socket.CMSG_SPACE(CRED.size)
        while True:
            try:
                data, anc, _flags, _addr = s.recvmsg(MAX_BYTES, space)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                raise TelemetryError(f"telemetry socket: {exc}") from None
            creds = [CRED.unpack(payload[:CRED.size]) for level, kind, payload in anc
                     if level == socket.SOL_SOCKET
                     and kind == getattr(socket, "SCM_CREDENTIALS", -1)
                     and len(payload) >= CRED.size]
            if any(uid != os.getuid() or pid != owner for pid, uid, _gid in creds):
                self.dropped += 1
                continue  # another user's, or not the owner's process: never read
            try:
                doc = json.loads(data)
            except (ValueError, RecursionError):
                self.dropped += 1
                continue
            if (isinstance(doc, dict) and doc.get("session") == session
                    and is_stamp(doc.get("t"))):
                self._latest = doc
            else:
                self.dropped += 1

    def request_stop(self, reading: Reading, *, by: str) -> None:
        """Ask the owner of ``reading`` to stop (as on Ctrl-C). Raises if it cannot be told."""
        msg = json.dumps({"op": "stop", "session": reading.session, "by": by}).encode()
        try:
            self._socket().sendto(msg, str(self.sock_path))
        except OSError as exc:
            raise TelemetryError(
                f"could not reach pid {reading.pid} to stop it: {exc.strerror or exc}",
                hint="press Ctrl-C in its terminal") from None

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
            with contextlib.suppress(OSError):
                os.unlink(self._addr)


def _sweep(d: Path) -> None:
    """Remove the sockets of followers that died without closing them (``v<pid>-*.sock``)."""
    with contextlib.suppress(OSError):
        for p in d.glob("v*-*.sock"):
            pid = p.name[1:].split("-", 1)[0]
            if pid.isdigit() and not owner_alive(int(pid)):
                with contextlib.suppress(OSError):
                    p.unlink()


def is_stamp(t: Any) -> TypeGuard[float]:
    """A ``time.monotonic()`` stamp of this machine: a finite number, not in the future."""
    return (type(t) in (int, float) and math.isfinite(t)
            and t <= time.monotonic() + AHEAD_S)


def owner_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _int_map(values: Any) -> dict[int, int]:
    """{"1": 2048, ...} -> {1: 2048}; anything else is not telemetry."""
    if not isinstance(values, dict):
        raise TelemetryError("telemetry values are not a table")
    out: dict[int, int] = {}
    for k, v in values.items():
        try:
            sid = int(k)
        except ValueError:
            raise TelemetryError(f"telemetry id {_shown(k)} is not a servo id") from None
        if type(v) is not int:
            raise TelemetryError(f"telemetry value for id {sid} is not an integer: {_shown(v)}")
        out[sid] = v
    return out


def _shown(value: Any) -> str:
    """A value from the channel, in an error message: its repr, plain and short."""
    return plain_text(repr(value)[:200], 40)
