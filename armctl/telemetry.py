"""Telemetry: what the process holding a servo port reads and writes, for others to follow.

A serial port has one owner (``armctl.bus.sdk.lock``). While ``armctl teleop`` or ``move-to-xy``
owns it, ``armctl view`` cannot read the servos itself; instead the owner passes on what it
already reads and writes, and the view draws that, read-only. Nothing extra goes on the wire.

The transport is Zenoh, the same as for arms on the network (``armctl.remote``), here on a Unix
socket only: one transport, not two. Per port (named after the device's real path, like its
lock) everything lives in a per-user directory: ``$XDG_RUNTIME_DIR/armctl``, else
``/dev/shm/armctl-UID``, else ``/tmp/armctl-UID``, mode 0700, refused if it is anyone else's or
open to others. In it:

* ``NAME.json`` (0600), written atomically when the port is opened: who holds the port (pid,
  command line, a random session id) and, once a follower has asked for it, the Zenoh link:
  its endpoint and the owner's Zenoh id;
* ``NAME.sock`` (0600), the doorbell: a Unix datagram socket the owner's thread sleeps on. Its
  one message is ``ring`` (this session), from this user (the kernel's ``SCM_CREDENTIALS``);
  it carries no data and no command. A ring makes the owner open its Zenoh session;
* ``NAME.z`` (0600, and Zenoh's ``NAME.z.lock``), the Zenoh session's only endpoint
  (``unixsock-stream/``): peer mode, no TCP, no multicast or gossip scouting, at most
  ``MAX_FOLLOWERS`` sessions. Only this user (and root) can connect to a socket in a 0700
  directory. On it the owner publishes ``armctl/telemetry/NAME`` at most ``RATE_HZ`` times a
  second, only while a subscriber matches (Zenoh's matching status): the last values of every
  sync read (``present_position``, ``torque_enable``...), of every register block read (the
  watch's and status's health reads), the last goals written and the planned path (ticks per
  id), each with the ``time.monotonic()`` it happened at (one clock for every process on Linux
  and macOS, so a follower can tell how old it is); and answers ``armctl/telemetry/NAME/stop``.

Why a doorbell and not a Zenoh session from the start: every command that opens a port would
pay for importing zenoh and opening a session (about 15 ms and two runtime threads, measured by
``scripts/bench_follow_startup.py``) for a view that is almost never there; and Zenoh stays
an optional extra: a command without it runs as before, and only a follower is told how to
install it. With nobody following, the owner does nothing but store references (about a
microsecond a cycle); following costs one non-blocking Zenoh ``put`` (congestion control
``DROP``: a follower too slow to read loses a sample, the owner never blocks) of a few kB per
period, from the thread that read the servos.

A valid ``stop`` (this session, over the link only this user can reach) makes the owner raise
SIGINT in itself: exactly the path of Ctrl-C in its terminal, which every command already
answers by holding the arm where it is. Why a signal to itself and not a flag each loop polls:
Ctrl-C's path is the one tested everywhere (moves hold, teleop holds, calibration restores
torque, a second signal cannot cut the clean-up short: ``armctl.interrupts``), and it works in
every command, even one blocked in a read, without a line in each loop. Why through the owner
and not a ``kill`` from the view: the link lives and dies with the process that holds the port,
so a stop can never reach a pid reused after the owner exited; the session in the request must
match the one being shown; and the owner says on its own stderr who stopped it (as plain text:
the pid in it is the asker's own word).

Publishing never raises into the bus: a channel or a link that cannot be set up is logged and
skipped (the arm matters more than the view); a link that could not be opened is said in the
head file, for the follower to show. The bus layer publishes ticks by servo id only; turning
them into angles is the follower's business, with its config. The follower's side (the view's)
is ``armctl.view.channel``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import operator
import os
import secrets
import signal
import socket
import stat
import struct
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from armctl.errors import ArmError

log = logging.getLogger(__name__)

RATE_HZ = 30.0  # samples per second to the followers, at most
RENEW_S = 0.5  # how often a follower rings again while the owner's link is not open yet
MAX_FOLLOWERS = 8  # Zenoh sessions the owner's link accepts at once
STALE_S = 0.5  # a position read older than this is not "live"
VERSION = 1
MAX_BYTES = 1 << 16  # a head file or sample bigger than this is not one of ours
MAX_REQUEST = 1024  # a ring or a stop request bigger than this is not one of ours
PLAN_POINTS = 200  # a published path is thinned to at most this many samples
STOP_DEBOUNCE_S = 1.0
RETRY_LINK_S = 5.0  # a link that failed to open is tried again at a ring after this long
CRED = struct.Struct("3i")  # struct ucred: pid, uid, gid (Linux SCM_CREDENTIALS)
KEY_PREFIX = "armctl/telemetry"
ZENOH_HINT = "pip install 'armctl[view]' (it brings eclipse-zenoh, the view's transport)"


class TelemetryError(ArmError):
    """The telemetry channel is missing, unsafe (someone else's), or unreadable."""


def plain_text(value: object, limit: int) -> str:
    """``value`` as one line safe to print on a terminal or a page: every control character
    (ESC of a terminal escape, CR, BEL...), format character (bidi overrides) and line break
    becomes a space (``str.isprintable``), runs of spaces one, cut to ``limit`` characters.
    What another process sends is shown only through this."""
    text = "".join(c if c.isprintable() else " " for c in str(value))
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:max(0, limit - 3)] + "..."


# ---------------------------------------------------------------------- where
def dir_path() -> Path:
    base = os.environ.get("XDG_RUNTIME_DIR")
    if base and os.path.isdir(base):
        return Path(base) / "armctl"
    if os.path.isdir("/dev/shm"):  # Linux without a login session: memory, like the above
        return Path("/dev/shm") / f"armctl-{os.getuid()}"
    return Path(tempfile.gettempdir()) / f"armctl-{os.getuid()}"


def channel_dir(*, create: bool = False) -> Path:
    """The per-user directory of telemetry channels (checked: ours, mode 0700)."""
    d = dir_path()
    if create:
        with contextlib.suppress(FileExistsError):
            d.mkdir(mode=0o700)
    try:
        st = os.lstat(d)
    except FileNotFoundError:
        raise TelemetryError(f"no telemetry directory {d}",
                             hint="the port's holder publishes nothing") from None
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
        raise TelemetryError(f"{d} is not a directory of yours (uid {st.st_uid}): refusing it",
                             hint="remove it, or set XDG_RUNTIME_DIR to a directory of yours")
    if st.st_mode & 0o077:
        raise TelemetryError(f"{d} is open to other users (mode {st.st_mode & 0o777:o}): "
                             "refusing it", hint=f"chmod 700 {d}")
    return d


def channel_name(port: str) -> str:
    """The channel's file stem for a device: its real path (so a by-id alias and the tty it
    points to share one channel), made a file name, short enough for a socket address."""
    real = os.path.realpath(port)
    safe = "".join(c if c.isalnum() or c in "-._" else "_" for c in real.strip("/")) or "root"
    digest = hashlib.sha1(real.encode(), usedforsecurity=False).hexdigest()[:8]
    return f"{safe[-24:]}-{digest}"


def paths(port: str, *, create: bool = False) -> tuple[Path, Path]:
    """(head file, doorbell socket) of ``port``."""
    d = channel_dir(create=create)
    stem = channel_name(port)
    return d / f"{stem}.json", d / f"{stem}.sock"


def link_key(port: str) -> str:
    """The Zenoh key the owner of ``port`` publishes its document on (``/stop``: its stop)."""
    return f"{KEY_PREFIX}/{channel_name(port)}"


def link_config(zenoh: Any, *, listen: Sequence[str] = (), connect: Sequence[str] = ()) -> Any:
    """The Zenoh config of a telemetry link, owner's or follower's: peer mode on the given
    ``unixsock-stream`` endpoints only (no default TCP listener), no multicast or gossip
    scouting (a follower talks to the one owner it connected to, and learns of nobody else),
    no admin space, at most ``MAX_FOLLOWERS`` sessions; a connect that fails fails at once."""
    cfg = zenoh.Config()
    for key, value in (("mode", "peer"), ("scouting/multicast/enabled", False),
                       ("scouting/gossip/enabled", False), ("adminspace/enabled", False),
                       ("transport/unicast/max_sessions", MAX_FOLLOWERS),
                       ("listen/endpoints", list(listen)), ("connect/endpoints", list(connect))):
        cfg.insert_json5(key, json.dumps(value))
    if connect:
        cfg.insert_json5("connect/exit_on_failure", "true")
        cfg.insert_json5("connect/timeout_ms", "1000")
    return cfg


def zenoh_or_none() -> Any:
    """``zenoh``, or None where the optional extra is not installed."""
    try:
        import zenoh
    except ImportError:
        return None
    return zenoh


def _callback(zenoh: Any, fn: Callable[[Any], None]) -> Any:
    """A callback run on Zenoh's own thread: no Python thread of its own to keep the
    interpreter from exiting; each of these is short (store, or check and reply)."""
    return zenoh.handlers.Callback(fn, None, indirect=False)


_VALUED = frozenset({"--config", "-c", "--port", "-p"})  # global options that take a value


def _command_line() -> tuple[str, str]:
    """(the whole command line, a short label: the program and its subcommand)."""
    argv = list(sys.argv)
    prog = Path(argv[0]).name if argv else "python"
    if prog in ("__main__.py", "-m", "-c") or prog.startswith("armctl"):
        prog = "armctl"
    text = " ".join([prog, *argv[1:]])
    verb, skip = "", False
    for tok in argv[1:]:
        if skip:
            skip = False
        elif tok in _VALUED:
            skip = True
        elif not tok.startswith("-"):
            verb = tok
            break
    label = f"{prog} {verb}".strip()
    return (text if len(text) <= 200 else text[:197] + "..."), label[:60]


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
        command, label = _command_line()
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
