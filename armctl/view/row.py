"""A row of served arms on one page: ``armctl view --remote 'lab/*'``.

Why a row of following sessions and not a new kind of view: each arm is drawn exactly as
``armctl view --remote lab/arm1`` draws one (``armctl.view.remote_source.RemoteFollower`` feeding
``armctl.view.follow.FollowSession``), so every check of that view holds for each arm: the
joint names compared with the view's config, positions checked against the arm's ranges, a state
that is old, or from a server that went away, shown stale and never as the arm's pose now.

The arms are found by the key expression's wildcards (``served_names``, as ``armctl list``
does) and watched by their liveliness tokens: an arm that goes away is drawn grey and labelled
gone (it stays in its place), one that comes back is live again, and one that appears while the
page is open is added at the end of the row. All of them share one Zenoh session. At most
``MAX_ARMS`` are drawn: more at the start is refused (narrow the pattern); more arriving later
are named in the page's status and not drawn.

Each arm's base is ``spacing`` apart along x (``SPACING_REACH`` times the config's reach: two
arms at full stretch towards each other do not overlap) with its name as a label above it.
The page's one control, Stop, acts on the arm chosen in its dropdown and, as every control of
the view, only for a page that gave the session's token (``armctl.view.door``).
"""

# lazy imports: the remote client needs msgspec, the optional [remote] extra (+22 ms CPU);
# this module imports with [view] alone
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl.errors import ArmError, UsageError
from armctl.remote.net import direct, zenoh_module
from armctl.telemetry import TelemetryError, plain_text
from armctl.view import geometry
from armctl.view.follow import FollowSession
from armctl.view.remote_source import RemoteFollower

if TYPE_CHECKING:
    from armctl.arm.core import Arm
    from armctl.remote.client import RemoteArm

log = logging.getLogger(__name__)

MAX_ARMS = 16  # arms on one page
SPACING_REACH = 2.2  # bases this many reaches apart
LINK = (40, 90, 200)
JOINT = (20, 40, 90)
STALE = (160, 160, 160)


@dataclass
class Member:
    """One arm of the row: where it stands, and what draws it (None until it is connected,
    or when it cannot be: ``error`` says why)."""

    name: str
    index: int
    offset: np.ndarray
    session: FollowSession | None = None
    remote: RemoteArm | None = None
    error: str | None = None
    nodes: dict[str, Any] = field(default_factory=dict)

    @property
    def gone(self) -> bool:
        return self.remote is not None and self.remote.gone is not None

    def state(self) -> str:
        """live, stale (why), gone, or not drawn (why): plain text."""
        if self.session is None:
            return f"not drawn: {self.error or 'connecting'}"
        if self.gone:
            return "gone (its server stopped or the network to it was cut)"
        stale = self.session.snapshot().stale
        return "live" if stale is None else stale


class ServedRow:
    """The arms served under ``pattern``, each followed on the shared Zenoh ``zsession``;
    ``make_arm()`` makes the (never opened) arm that draws one of them, from the view's config."""

    def __init__(self, zsession: Any, pattern: str, make_arm: Callable[[], Arm], *,
                 timeout: float = 3.0, max_arms: int = MAX_ARMS, poll_hz: float = 10.0,
                 where: str = "") -> None:
        self.zsession = zsession
        self.pattern = pattern
        self.make_arm = make_arm
        self.timeout = timeout
        self.max_arms = max_arms
        self.poll_hz = poll_hz
        self.where = where
        self.members: dict[str, Member] = {}
        self.left_out: set[str] = set()  # arms that appeared past the maximum
        self.listeners: list[Callable[[], None]] = []
        self._lock = threading.Lock()
        self._arriving: list[str] = []
        self._wake = threading.Event()
        self._closed = threading.Event()
        self._watch: Any = None
        self._thread: threading.Thread | None = None
        arm = make_arm()
        self.reach = float(sum(arm.config.segments)) or 0.3
        self.spacing = SPACING_REACH * self.reach
        self.three_d = arm.config.kind == "yaw"
        self.arm_name = arm.config.name

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Find the arms (refusing none, or more than the maximum), connect each, and watch
        for arms that appear."""
        from armctl.remote.client import served_names

        names = served_names(self.zsession, self.pattern, self.timeout)
        if not names:
            raise UsageError(f"no served arm answers as {self.pattern!r}"
                             + (f" (at {self.where})" if self.where else ""),
                             hint="armctl list shows the arms served; start one with "
                             "armctl serve --name NAME")
        if len(names) > self.max_arms:
            raise UsageError(f"{len(names)} served arms match {self.pattern!r}: one page draws "
                             f"at most {self.max_arms}",
                             hint="narrow the pattern, e.g. 'lab/arm1$*', or open two views")
        for n in names:
            self._add(n)

        self._watch = self.zsession.liveliness().declare_subscriber(
            f"{self.pattern}/alive", direct(self._on_alive))
        self._thread = threading.Thread(target=self._arrivals, name="armctl-view-row",
                                        daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._closed.set()
        self._wake.set()
        if self._watch is not None:
            with contextlib.suppress(Exception):
                self._watch.undeclare()
        if self._thread is not None:
            self._thread.join(timeout=5)
        for m in list(self.members.values()):
            if m.session is not None:
                m.session.close()  # closes its follower and its client (not the shared session)

    # ------------------------------------------------------------------ members
    def _add(self, name: str) -> None:
        from armctl.remote.client import RemoteArm

        with self._lock:
            if name in self.members:
                return
            if len(self.members) >= self.max_arms:
                self.left_out.add(name)
                return
            k = len(self.members)
            m = Member(name, k, np.array([k * self.spacing, 0.0, 0.0]))
            self.members[name] = m
        arm = self.make_arm()
        remote = None
        try:
            remote = RemoteArm(self.zsession, name, timeout=self.timeout, where=self.where,
                               owns_session=False)
            follower = RemoteFollower(remote, arm)
            session = FollowSession(arm, follower, poll_hz=self.poll_hz)  # type: ignore[arg-type]
            session.start()
        except (ArmError, TelemetryError) as exc:
            if remote is not None:
                remote.close()
            m.error = plain_text(exc.message if isinstance(exc, ArmError) else exc, 160)
            self._notify()
            return
        m.remote, m.session = remote, session
        session.listeners.append(self._notify)
        self._notify()

    def _on_alive(self, sample: Any) -> None:
        """Zenoh's thread: an arm's token appeared (connected in ``_arrivals``, never here:
        connecting waits for replies) or vanished (its own client notices and says gone)."""

        name = str(sample.key_expr)[: -len("/alive")]
        if sample.kind != zenoh_module().SampleKind.DELETE and name not in self.members:
            with self._lock:
                self._arriving.append(name)
            self._wake.set()
        self._notify()

    def _arrivals(self) -> None:
        while not self._closed.is_set():
            self._wake.wait(1.0)
            self._wake.clear()
            with self._lock:
                arriving, self._arriving = self._arriving, []
            for name in arriving:
                if self._closed.is_set():
                    return
                try:
                    self._add(name)
                except Exception:  # one arm that cannot be drawn never ends the page
                    log.warning("view: could not add %s", name, exc_info=True)

    def _notify(self) -> None:
        for fn in list(self.listeners):
            try:
                fn()
            except Exception:
                log.debug("view row listener failed", exc_info=True)

    # ------------------------------------------------------------------ drawing data
    def points(self, m: Member) -> np.ndarray | None:
        """The arm's chain (base, joints, tip) at its place in the row, or None (no pose)."""
        if m.session is None:
            return None
        q = m.session.snapshot().q
        if q is None:
            return None
        return geometry.joint_points(m.session.arm, q) + m.offset

    def stop(self, name: str) -> str:
        """The page's Stop for one arm: the served arm's stop (always accepted)."""
        m = self.members.get(name)
        if m is None or m.session is None:
            return f"stop: {name} is not drawn here"
        return f"{name}: {m.session.stop()}"
