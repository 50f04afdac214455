"""What both ends of the telemetry channel share: its constants, where it lives (the per-user
0700 directory, checked), the Zenoh link's config, plain text. ``armctl.telemetry`` says why."""

# lazy imports: zenoh is an optional extra (+3 ms CPU): zenoh_or_none says None where it
# is missing and the bus runs without telemetry
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import stat
import struct
import sys
import tempfile
from collections.abc import Sequence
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


VALUED = frozenset({"--config", "-c", "--port", "-p"})  # global options that take a value


def command_line() -> tuple[str, str]:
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
        elif tok in VALUED:
            skip = True
        elif not tok.startswith("-"):
            verb = tok
            break
    label = f"{prog} {verb}".strip()
    return (text if len(text) <= 200 else text[:197] + "..."), label[:60]


