"""A served arm's stream of targets: ``with remote.follow() as f: f.set_tip(xyz)``.

The server runs the very ``Follow`` of ``Arm.follow()`` (ramped within the speed and
acceleration limits, posture kept, targets refused as locally), stepped by its loop at the
control rate. Targets go out as Zenoh puts (no round trip per target), each with the lease's
epoch and a sequence number, so a late or repeated one is never taken; the client's heartbeat
re-sends the newest one every ``hold_after / 5``. A target the server refuses comes back in its
state (``stream.error``), and the next ``set_*`` raises it as its own ``armctl.errors`` type;
a stream the server ended (a stop, a silent client, a bus fault) raises on the next ``set_*``.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Mapping, Sequence
from types import TracebackType
from typing import Any, Protocol

from armctl.errors import ArmError, MotionError
from armctl.remote import protocol as p


class Streaming(Protocol):
    """What a remote follow needs of its client (a ``RemoteArm``): its name and lease, the
    newest state, and the calls that stream a target. A Protocol, so the client can return a
    ``RemoteFollow`` without the two modules importing each other."""

    name: str
    client: str
    epoch: int

    @property
    def gone(self) -> str | None: ...
    @property
    def latest_state(self) -> dict[str, Any] | None: ...
    def clear_target(self) -> None: ...
    def command(self, op: str, control: bool = ..., timeout: float = ...,
                **fields: Any) -> dict[str, Any]: ...
    def put_target(self, fields: dict[str, Any]) -> None: ...
    def state(self, max_age: float | None = None) -> dict[str, Any]: ...
    def read_vector(self) -> list[float]: ...


class RemoteFollow:
    def __init__(self, arm: Streaming, *, saturate: bool = False) -> None:
        self.arm = arm
        self.saturate = saturate
        self._reported = -1  # the target seq whose refusal was already raised
        self._target: list[float] | None = None
        self._active = False

    def start(self) -> RemoteFollow:
        self.arm.clear_target()
        self.arm.command("follow_start", saturate=self.saturate, timeout=10.0)
        self._active = True
        return self

    def close(self) -> None:
        if not self._active:
            return
        self._active = False
        self.arm.clear_target()
        if self.arm.epoch and not self.arm.gone:
            with contextlib.suppress(ArmError):  # it has ended anyway (lease or server gone)
                self.arm.command("follow_end", timeout=5.0)

    def __enter__(self) -> RemoteFollow:
        return self.start()

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # ------------------------------------------------------------------ targets
    def _check(self) -> None:
        """Raise what the server said of this stream: ended, or a target refused."""
        if self.arm.gone:
            raise p.RemoteError(self.arm.gone)
        st = self.arm.latest_state or {}
        stream = st.get("stream")
        if not self.arm.epoch:
            raise p.LeaseLostError(f"{self.arm.name}: this client's control lease ended; the "
                                   "arm holds and the stream is over")
        if isinstance(stream, dict) and stream.get("client") == self.arm.client \
                and stream.get("epoch") == self.arm.epoch:
            if not stream.get("active", False):
                raise MotionError(f"{self.arm.name}: the stream ended: {stream.get('ended')}",
                                  hint="start a new follow() once the cause is gone")
            err, seq = stream.get("error"), stream.get("error_seq")
            if err and isinstance(seq, int) and seq > self._reported:
                self._reported = seq
                raise p.error_from(err, self.arm.name)

    def set_joints(self, targets: Mapping[str, float]) -> None:
        """Joint targets (rad); joints not named keep theirs (checked on the server)."""
        self._check()
        self.arm.put_target({"kind": "joints",
                             "joints": {str(k): float(v) for k, v in targets.items()}})

    def set_vector(self, q: Sequence[float]) -> None:
        self._check()
        self._target = [float(v) for v in q]
        self.arm.put_target({"kind": "joints", "vector": self._target})

    def set_tip(self, xyz: Sequence[float], pitch: float | None = None) -> None:
        self._check()
        self.arm.put_target({"kind": "tip", "tip": [float(v) for v in xyz], "pitch": pitch})

    @property
    def state(self) -> dict[str, Any]:
        return self.arm.state()

    def wait(self, timeout: float = 10.0, tol: float = math.radians(1.0)) -> None:
        """Until the arm's joints read within ``tol`` of the last ``set_vector`` target."""
        if self._target is None:
            raise ArmError("wait() needs a set_vector target")
        end = time.monotonic() + timeout
        while True:
            self._check()
            q = self.arm.read_vector()
            if all(abs(a - b) <= tol for a, b in zip(q, self._target, strict=True)):
                return
            if time.monotonic() > end:
                raise ArmError("the stream did not reach its target in time")
            time.sleep(0.02)
