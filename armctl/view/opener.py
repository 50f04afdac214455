"""Opening the page in a browser without putting the token on a command line.

``webbrowser.open(url)`` starts the browser with the URL as an argument, and every local user can
read another's command lines (``ps``, ``/proc/PID/cmdline``): a token there is a token for all.
So the browser is given a ``file://`` address instead: a small HTML page, mode 0600 in the
per-user 0700 telemetry directory (``armctl.telemetry.channel_dir``), that sends the browser on
to the real URL (a meta refresh, and ``location.replace`` so the page is not kept in history).
Only this user can read it; it is removed when the view stops (and a dead view's is swept by the
next one). A browser that cannot read that directory (some sandboxed ones) shows a file error:
the page's own Token field, with the token printed on the terminal, is the way in then.
"""

from __future__ import annotations

import contextlib
import html
import json
import os
import secrets
from pathlib import Path

from armctl.telemetry import TelemetryError, channel_dir
from armctl.view.channel import owner_alive

PREFIX = "view-"


def write_opener(url: str) -> Path:
    """A 0600 page in this user's 0700 directory that opens ``url``; its path. Raises
    ``TelemetryError`` where there is no such directory (not a Unix, or one that is unsafe)."""
    if not hasattr(os, "getuid"):
        raise TelemetryError("no per-user private directory on this system")
    d = channel_dir(create=True)
    _sweep(d)
    path = d / f"{PREFIX}{os.getpid()}-{secrets.token_hex(4)}.html"
    target = json.dumps(url).replace("<", "\\u003c")  # a JS string that cannot end the script
    page = (
        "<!doctype html><html><head><meta charset=\"utf-8\">"
        f"<meta http-equiv=\"refresh\" content=\"0; url={html.escape(url, quote=True)}\">"
        "<meta name=\"referrer\" content=\"no-referrer\"><title>armctl view</title></head>"
        f"<body><script>location.replace({target});</script>"
        "<p>Opening the armctl view...</p></body></html>\n"
    )
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
    try:
        os.write(fd, page.encode())
    finally:
        os.close(fd)
    return path


def remove_opener(path: Path | None) -> None:
    if path is not None:
        with contextlib.suppress(OSError):
            path.unlink()


def _sweep(d: Path) -> None:
    """Remove the openers of views that died without removing theirs."""

    with contextlib.suppress(OSError):
        for p in d.glob(f"{PREFIX}*-*.html"):
            pid = p.name[len(PREFIX):].split("-", 1)[0]
            if pid.isdigit() and int(pid) != os.getpid() and not owner_alive(int(pid)):
                with contextlib.suppress(OSError):
                    p.unlink()
