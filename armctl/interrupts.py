"""Ctrl-C, SIGTERM and SIGHUP: one way to stop, and clean-up that a second signal cannot cut.

Stopping an arm is itself a sequence of bus transactions: write the hold goal, apply the exit
policy, put calibration's torque back as it was found. A second Ctrl-C (people press it twice),
a ``kill`` after a Ctrl-C, or a terminal closing mid-move must not abort that sequence half-way
and leave a joint limp or a goal unsent. So:

* ``install()`` (the CLI does it first, before importing its commands: ``armctl.cli.main``)
  makes SIGTERM and SIGHUP behave exactly like Ctrl-C:
  they raise ``KeyboardInterrupt`` in the main thread, which every code path already handles
  (hold, exit policy, torque restored as found). The exception is an ``Interrupted``, which
  knows which signal it was.
* ``shielded()`` marks clean-up that must run to its end: a signal arriving inside it is noted
  (one line on stderr) and delivered when the shield ends, or dropped if the program is
  already stopping because of an earlier one. Outside a shield, a signal interrupts at once.

A shield also works without ``install()`` (a Python program using ``armctl.Arm``): for its
duration it takes over SIGINT if Python's default handler is in place, and gives it back after.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from types import FrameType, TracebackType

#: the signals that stop armctl like Ctrl-C does (SIGHUP: the terminal went away)
SIGNALS: tuple[signal.Signals, ...] = tuple(
    s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP"))
    if s is not None
)


class Interrupted(KeyboardInterrupt):
    """A stop request: Ctrl-C, SIGTERM or SIGHUP (``signum``), handled as Ctrl-C everywhere."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        self.signum = signum
        super().__init__(signal_name(signum))


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


_depth = 0  # shields entered and not yet left (main thread only)
_pending: int | None = None  # a signal that arrived inside a shield
_installed = False


def _note(text: str) -> None:
    """One line on stderr from inside a signal handler: a raw write, never Python's buffered
    stream (it may be half-way through a write of its own; re-entering it raises)."""
    with contextlib.suppress(OSError):  # the terminal is gone (SIGHUP): nothing to tell
        os.write(2, f"armctl: {text}\n".encode())


_stopping = False  # the program is on its way out: later signals are noted, not raised


def stopping() -> None:
    """The program is exiting (its error or interrupt reported): a later signal only says
    "already stopping" instead of raising somewhere in the way out (a traceback at shutdown)."""
    global _stopping
    _stopping = True


def exiting() -> None:
    """The process is exiting: ignore these signals from now on. Python puts the default
    handlers back while it shuts down, and a second Ctrl-C landing then would kill it by the
    signal (exit status -2, not the README's 130) after the arm was already left holding."""
    stopping()
    if threading.current_thread() is not threading.main_thread():
        return
    for s in SIGNALS:
        with contextlib.suppress(OSError, ValueError):
            signal.signal(s, signal.SIG_IGN)


def _handler(signum: int, frame: FrameType | None) -> None:
    global _pending
    if _stopping:
        _note(f"{signal_name(signum)}: already stopping")
        return
    if _depth > 0:
        if _pending is None:
            _note(f"{signal_name(signum)}: finishing the stop first (holding the arm, "
                  "restoring torque), one moment")
        _pending = signum
        return
    raise Interrupted(signum)


def early_stop(exc: BaseException) -> None:
    """A stop that landed outside every command's own handling (while the CLI was still
    importing its commands, or parsing the command line): one line on stderr, as a command
    would say it; the caller exits 130."""
    stopping()
    why = f" ({exc.args[0]})" if isinstance(exc, Interrupted) and exc.args else ""
    _note(f"interrupted{why}")


def install() -> None:
    """SIGINT, SIGTERM and SIGHUP stop armctl the way Ctrl-C does (main thread only)."""
    global _installed
    if threading.current_thread() is not threading.main_thread():
        return
    for s in SIGNALS:
        try:
            signal.signal(s, _handler)
        except (OSError, ValueError):  # pragma: no cover - a platform without it
            continue
    _installed = True


class shielded:
    """Clean-up that a signal must not cut short (see the module docstring)."""

    __slots__ = ("_discard", "_took_sigint")

    def __init__(self, discard: bool = False) -> None:
        """``discard``: the caller is already stopping (an interrupt or a fault is being
        handled where Python cannot tell, e.g. in ``__exit__``): drop a held-back signal."""
        self._discard = discard
        self._took_sigint: object = None

    def __enter__(self) -> shielded:
        global _depth
        if threading.current_thread() is not threading.main_thread():
            return self
        if _depth == 0 and not _installed:
            try:
                if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
                    self._took_sigint = signal.signal(signal.SIGINT, _handler)
            except (OSError, ValueError):  # pragma: no cover
                pass
        _depth += 1
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        global _depth, _pending
        if threading.current_thread() is not threading.main_thread():
            return
        _depth -= 1
        if _depth > 0:
            return
        if self._took_sigint is not None:
            signal.signal(signal.SIGINT, self._took_sigint)  # type: ignore[arg-type]
            self._took_sigint = None
        signum, _pending = _pending, None
        if signum is None:
            return
        # already leaving with an exception (typically the first Ctrl-C): that one stands;
        # otherwise the stop request is delivered now that the clean-up is done
        if exc_type is None and sys.exc_info()[0] is None and not self._discard:
            raise Interrupted(signum)


__all__ = [
    "SIGNALS",
    "Interrupted",
    "early_stop",
    "exiting",
    "install",
    "shielded",
    "signal_name",
    "stopping",
]
