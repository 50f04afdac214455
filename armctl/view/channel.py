"""The follower's side of a port's telemetry (``armctl.telemetry`` is the owner's).

``Follower`` reads the owner's head file (checked: this user's own regular file in this user's
own 0700 directory), rings the owner's doorbell (a datagram to its socket there) until the head
names the owner's Zenoh link, then connects a Zenoh session of its own to that one endpoint and
keeps the newest sample of the owner's session; a new owner on the port (a new session) starts
it afresh. ``request_stop`` asks the owner to stop as on Ctrl-C, over the same link.

What is taken comes from the owner and nobody else, checked before the link is used:

* the endpoint is a ``unixsock-stream`` socket in this user's 0700 directory, this user's own,
  not open to others; on Linux the kernel says which process listens on it (``/proc/net/unix``
  and the holder's ``/proc/PID/fd``): it must be the head file's pid (as ``SCM_CREDENTIALS``
  said for each datagram of the Unix channel this replaced);
* the follower's session connects to that endpoint only, listens on nothing, and scouts for
  nobody (no multicast, no gossip); its one peer must be the Zenoh id the head file names. A
  Zenoh peer does not pass on what a third session publishes, so another process of this user
  that connects to the owner's socket too still reaches no follower (tested);
* each sample must be of the session shown, no bigger than ``MAX_BYTES``, stamped with a time
  that is a time (finite, not ahead of this clock).

Another process of this user can still rewrite the head file (its own pid, its own link); what
it sends is then still checked value by value (``armctl.view.follow``: register bounds and the
arm's ranges), and the page says where the pose comes from. Text from the channel (the owner's
command line) is shown only as plain text. Without eclipse-zenoh, reading says how to install it.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import socket
import stat
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeGuard

from armctl.telemetry import (
    MAX_BYTES,
    RENEW_S,
    VERSION,
    ZENOH_HINT,
    TelemetryError,
    channel_dir,
    channel_name,
    dir_path,
    link_config,
    link_key,
    plain_text,
    zenoh_or_none,
)

AHEAD_S = 0.1  # a sample stamped further ahead of this clock than this is not a reading
STOP_WAIT_S = 1.0  # how long a stop waits for the owner's answer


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
    """The follower's side of one port's channel: the owner's head file, its doorbell, and a
    Zenoh session connected to the owner's link alone."""

    def __init__(self, port: str) -> None:
        self.port = port
        stem = channel_name(port)
        self.path = dir_path() / f"{stem}.json"
        self.sock_path = dir_path() / f"{stem}.sock"
        self.key = link_key(port)
        self._rung = -1e9
        self._session: str | None = None
        self._z: Any = None
        self._sub: Any = None
        self._zid = ""
        self._raw: bytes | None = None  # the newest sample, stored by Zenoh's thread
        self._raw_lock = threading.Lock()
        self._latest: dict[str, Any] | None = None
        #: samples dropped: another session, too big, malformed, or stamped off this clock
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
            if not isinstance(doc.get("link", {}), dict):
                raise ValueError("its link is not a table")
        except (ValueError, KeyError, TypeError, RecursionError) as exc:
            raise TelemetryError(f"{self.path} is not armctl telemetry: {exc}") from None
        return doc

    def read(self) -> Reading:
        """The owner's latest values (ringing, then connecting, as needed). Before the first
        sample arrives the reading has the head only (no positions)."""
        head = self.head()
        session, pid = str(head["session"]), int(head["pid"])
        if session != self._session:  # a new owner on this port: start afresh
            self._disconnect()
            self._session, self._latest, self._rung = session, None, -1e9
        link = head.get("link") or {}
        now = time.monotonic()
        if not owner_alive(pid):  # its last values stand, for the view to show as the dead's
            self._disconnect()
        elif self._z is None:
            if "endpoint" in link:
                self._connect(link, pid)
            elif "error" in link:
                raise TelemetryError(f"pid {pid} cannot publish its telemetry: "
                                     f"{plain_text(link['error'], 160)}",
                                     hint=plain_text(link.get("hint") or "", 120) or None)
            elif now - self._rung >= RENEW_S:
                self._ring(session)
                self._rung = now
        else:
            self._check_peer(pid)
        self._take(session)
        doc = dict(self._latest or {})
        doc.update(head)
        try:
            for key in ("reads", "blocks"):
                if not isinstance(doc.get(key, {}), dict):
                    raise ValueError(f"{key} is not a table")
            age = now - float(doc["t"]) if "t" in doc else math.inf
        except (ValueError, TypeError) as exc:
            raise TelemetryError(f"telemetry from pid {pid} is garbled: {exc}") from None
        # shown on the terminal and the page: plain text only
        label = plain_text(head.get("label") or head.get("command", "?"), 80) or "?"
        return Reading(pid, label, session, doc, age)

    # the doorbell
    def _ring(self, session: str) -> None:
        msg = json.dumps({"op": "ring", "session": session}).encode()
        try:
            with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
                s.setblocking(False)
                s.sendto(msg, str(self.sock_path))
        except OSError as exc:
            raise TelemetryError(f"the port's holder does not answer: {exc.strerror or exc}",
                                 hint="it has stopped (or crashed)") from None

    # the link
    def _connect(self, link: dict[str, Any], pid: int) -> None:
        zenoh = zenoh_or_none()
        if zenoh is None:
            raise TelemetryError("following another process needs eclipse-zenoh", hint=ZENOH_HINT)
        endpoint, zid = link.get("endpoint"), link.get("zid")
        if not isinstance(endpoint, str) or not isinstance(zid, str):
            raise TelemetryError(f"{self.path} is not armctl telemetry: its link is garbled")
        where = Path(endpoint.removeprefix("unixsock-stream/"))
        check_endpoint(where, pid, endpoint)
        try:
            z = zenoh.open(link_config(zenoh, connect=[endpoint]))
        except Exception as exc:  # zenoh.ZError: nobody listens there (any more)
            why = plain_text(str(exc).splitlines()[0] if str(exc) else repr(exc), 120)
            raise TelemetryError(f"the port's holder does not answer on its link: {why}",
                                 hint="it has stopped (or crashed)") from None
        self._z, self._zid = z, zid
        try:
            self._check_peer(pid)
            self._sub = z.declare_subscriber(
                self.key, zenoh.handlers.Callback(self._on_sample, None, indirect=False))
        except BaseException:
            self._disconnect()
            raise

    def _on_sample(self, sample: Any) -> None:
        with self._raw_lock:
            self._raw = bytes(sample.payload.to_bytes())

    def _check_peer(self, pid: int) -> None:
        """The link's one peer is the owner the head file names: else nothing is taken."""
        try:
            peers = [str(z) for z in self._z.info.peers_zid()]
        except Exception:
            peers = []
        if peers != [self._zid]:
            self._disconnect()
            if not peers:
                raise TelemetryError(f"the port's holder (pid {pid}) does not answer on its "
                                     "link", hint="it has stopped (or crashed)")
            raise TelemetryError(f"the link to pid {pid} has another peer than the head "
                                 "file names: refusing it")

    def _take(self, session: str) -> None:
        """Keep the newest sample if it is this session's, a table, stamped with a time."""
        with self._raw_lock:
            raw, self._raw = self._raw, None
        if raw is None:
            return
        doc: Any = None
        if len(raw) <= MAX_BYTES:
            with contextlib.suppress(ValueError, RecursionError):
                doc = json.loads(raw)
        if isinstance(doc, dict) and doc.get("session") == session and is_stamp(doc.get("t")):
            self._latest = doc
        else:
            self.dropped += 1

    def request_stop(self, reading: Reading, *, by: str) -> None:
        """Ask the owner of ``reading`` to stop (as on Ctrl-C). Raises if it cannot be told."""
        msg = json.dumps({"op": "stop", "session": reading.session, "by": by,
                          "pid": os.getpid()}).encode()
        z = self._z
        if z is None:
            raise TelemetryError(f"could not reach pid {reading.pid} to stop it: no link to it "
                                 "yet", hint="press Ctrl-C in its terminal")
        answer: str | None = None
        with contextlib.suppress(Exception):
            for r in z.get(f"{self.key}/stop", payload=msg, timeout=STOP_WAIT_S):
                if r.ok is not None:
                    return
                answer = plain_text(bytes(r.err.payload.to_bytes()).decode(errors="replace"),
                                    120)
        raise TelemetryError(f"could not reach pid {reading.pid} to stop it"
                             + (f": {answer}" if answer else ""),
                             hint="press Ctrl-C in its terminal")

    def _disconnect(self) -> None:
        sub, z = self._sub, self._z
        self._sub, self._z, self._zid = None, None, ""
        if sub is not None:
            with contextlib.suppress(Exception):
                sub.undeclare()
        if z is not None:
            with contextlib.suppress(Exception):
                z.close()

    def close(self) -> None:
        self._disconnect()


def check_endpoint(where: Path, pid: int, endpoint: str) -> None:
    """The owner's endpoint: a socket of this user's in this user's channel directory, not
    open to others, and (on Linux) listened on by ``pid``."""
    if where.parent != channel_dir():
        raise TelemetryError(f"the link {plain_text(endpoint, 120)} is not in your telemetry "
                             "directory: refusing it")
    try:
        st = os.lstat(where)
    except OSError:
        raise TelemetryError("the port's holder does not answer: its link is gone",
                             hint="it has stopped (or crashed)") from None
    if not stat.S_ISSOCK(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o077:
        raise TelemetryError(f"{where} is not a socket of yours closed to others: refusing it")
    if held_by(where, pid) is False:
        raise TelemetryError(f"{where} is not listened on by pid {pid} (the head file's): "
                             "refusing it")


def held_by(path: Path, pid: int) -> bool | None:
    """Is the Unix socket listening at ``path`` one of ``pid``'s open files? As the kernel
    says (``/proc/net/unix``, ``/proc/PID/fd``); None where there is no ``/proc`` to ask."""
    if not sys.platform.startswith("linux") or not os.path.isdir("/proc/self/fd"):
        return None
    wanted: set[str] = set()
    try:
        with open("/proc/net/unix") as f:
            next(f, None)
            for line in f:
                parts = line.split()
                # Num RefCount Protocol Flags Type St Inode Path; St 01: listening
                if len(parts) >= 8 and parts[5] == "01" and parts[7] == str(path):
                    wanted.add(f"socket:[{parts[6]}]")
        fds = os.scandir(f"/proc/{pid}/fd")
    except OSError:
        return False
    with fds:
        for fd in fds:
            with contextlib.suppress(OSError):
                if os.readlink(fd.path) in wanted:
                    return True
    return False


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
