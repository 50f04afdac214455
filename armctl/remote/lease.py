"""Who controls a served arm: one client at a time, by a lease it renews.

Why a lease and not a lock: a client on the network can vanish without a word (killed, frozen,
its cable pulled). A lease ends by itself when it is not renewed, so the arm never stays bound to
a client that is gone; and because the arm moves only while its controller is heard, the server
also needs to know *how long* it has not been heard (``silent_for``), which a lock cannot say.

Two bounds:

* ``ttl`` (s): the lease ends when its holder has not been heard this long; then any client may
  acquire control;
* the motion bound (the server's ``hold_after``, 0.1 s by default): a move or a stream stops,
  holding, when the holder has been silent that long (``silent_for``), well before the lease ends.

Every grant gets a new ``epoch``; a command carries the epoch it was sent under, and one of an
older epoch is refused, so a client that reconnects (or a delayed packet) never replays commands
of a lease that ended. All methods are thread-safe: Zenoh's threads renew, the arm's loop checks.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from armctl.remote.protocol import ControlHeldError, LeaseLostError


@dataclass(frozen=True)
class Holder:
    client: str
    epoch: int
    since: float  # when it was granted (server clock)
    heard: float  # when it was last heard (server clock)


class Lease:
    def __init__(self, ttl: float = 1.0, *, clock: Callable[[], float] = time.monotonic,
                 name: str = "the arm") -> None:
        if not (ttl > 0):
            raise ValueError("a lease's ttl must be positive")
        self.ttl = float(ttl)
        self.clock = clock
        self.name = name
        self._lock = threading.Lock()
        self._holder: Holder | None = None
        self._epoch = 0
        self.ended: str | None = None  # why the last lease ended, for the next refusal

    # ---------------------------------------------------------------- reading
    def holder(self) -> Holder | None:
        """The holder now (a lease past its ttl has ended)."""
        with self._lock:
            self._expire(self.clock())
            return self._holder

    @property
    def epoch(self) -> int:
        return self._epoch

    def silent_for(self, client: str, epoch: int) -> float:
        """How long ``client``'s lease of ``epoch`` has not been heard (inf: it is not theirs)."""
        with self._lock:
            h = self._holder
            if h is None or h.client != client or h.epoch != epoch:
                return float("inf")
            return self.clock() - h.heard

    # ---------------------------------------------------------------- changing
    def acquire(self, client: str) -> Holder:
        """Control for ``client``: a new epoch if it did not hold it, else a renewal."""
        with self._lock:
            now = self.clock()
            self._expire(now)
            h = self._holder
            if h is not None and h.client != client:
                raise self._held_error(h, now)
            if h is None:
                self._epoch += 1
                h = Holder(client, self._epoch, now, now)
            else:
                h = Holder(client, h.epoch, h.since, now)
            self._holder = h
            self.ended = None
            return h

    def heard(self, client: str, epoch: int) -> Holder:
        """``client`` renews its lease of ``epoch`` (a heartbeat, a target, a command);
        refused if that lease is not the current one."""
        with self._lock:
            now = self.clock()
            self._expire(now)
            h = self._holder
            if h is None or h.client != client or h.epoch != epoch:
                raise self._not_yours(client, epoch, h, now)
            h = Holder(client, epoch, h.since, now)
            self._holder = h
            return h

    def check(self, client: str, epoch: int) -> Holder:
        """Like ``heard``: a command is the holder being heard."""
        return self.heard(client, epoch)

    def release(self, client: str, epoch: int) -> None:
        with self._lock:
            h = self._holder
            if h is not None and h.client == client and h.epoch == epoch:
                self._holder = None
                self.ended = f"released by {client}"

    def end(self, why: str) -> Holder | None:
        """End the lease now (its client's liveliness token vanished, or it went silent during
        motion): the next command under its epoch is refused, saying ``why``."""
        with self._lock:
            h, self._holder = self._holder, None
            if h is not None:
                self.ended = why
            return h

    # ---------------------------------------------------------------- internals
    def _expire(self, now: float) -> None:
        h = self._holder
        if h is not None and now - h.heard > self.ttl:
            self._holder = None
            self.ended = (f"the lease of {h.client} expired (not renewed for "
                          f"{now - h.heard:.2f} s, limit {self.ttl:.2f} s)")

    def _held_error(self, h: Holder, now: float) -> ControlHeldError:
        return ControlHeldError(
            f"{self.name} is controlled by {h.client} (for {now - h.since:.1f} s): "
            "read-only for this client")

    def _not_yours(self, client: str, epoch: int, h: Holder | None,
                   now: float) -> ControlHeldError | LeaseLostError:
        if h is not None and h.client != client:
            return self._held_error(h, now)
        if epoch == 0:
            return LeaseLostError(f"{self.name}: this client does not hold control",
                                  hint="acquire control first (RemoteArm.acquire)")
        why = f" ({self.ended})" if self.ended else ""
        now_is = f"; now epoch {h.epoch}" if h is not None else ""
        return LeaseLostError(f"{self.name}: the control lease of epoch {epoch} ended{why}"
                              f"{now_is}; the command was not run")
