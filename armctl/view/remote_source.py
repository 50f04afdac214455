"""A served arm as the view's data source: ``armctl view --remote lab/arm1``.

Why a data source and not a new view: the view already draws an arm another process drives,
read-only (``armctl.view.follow.FollowSession``, fed by the local telemetry channel). This module
gives it the same ``Follower`` face (``read()`` -> ``Reading``, ``exists``, ``request_stop``,
``close``) with the served arm's Zenoh states behind it, so every staleness rule and refusal of
the following view applies unchanged. The view's own config (``--config``) draws the arm and
converts its angles; it must describe the served arm (the joint names are compared).

The served arm's process is on another host: its liveness is its Zenoh liveliness token, not a
pid. The ``Reading`` therefore carries this process's pid (alive while the view is), and a served
arm that went away makes ``read()`` raise, which the view shows as stale.
"""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl.telemetry import TelemetryError
from armctl.view.channel import Reading

if TYPE_CHECKING:
    from armctl.arm.core import Arm
    from armctl.remote.client import RemoteArm


class RemoteFollower:
    """The ``Follower`` of a served arm (``armctl.remote.connect``)."""

    def __init__(self, remote: RemoteArm, arm: Arm) -> None:
        if tuple(remote.names) != tuple(arm.names):
            raise TelemetryError(
                f"{remote.name} has joints {', '.join(remote.names)}, the view's config "
                f"{', '.join(arm.names)}", hint="give the view the served arm's config",
                param="config")
        self.remote = remote
        self.arm = arm
        self.port = remote.name
        remote.state()  # a first fresh state, or a RemoteError saying why there is none

    def exists(self) -> bool:
        return self.remote.gone is None

    def read(self) -> Reading:
        r = self.remote
        if r.gone:
            raise TelemetryError(r.gone)
        st = r.latest_state
        if st is None:
            raise TelemetryError(f"{r.name} has published no state yet")
        now = time.monotonic()
        try:
            read_t = float(st["read_t"]) - r.offset  # on this process's clock
            joints = st["joints"]
            q = [float(joints[n]) for n in self.arm.names]
            goals = {int(k): int(v) for k, v in (st.get("goals") or {}).items()}
        except (KeyError, TypeError, ValueError) as exc:
            raise TelemetryError(f"{r.name}: a state without joints ({exc})") from None

        ticks = np.rint(self.arm.joints.raw_ticks(np.array(q))).astype(int).tolist()
        doc: dict[str, Any] = {
            "t": float(st.get("t", read_t)) - r.offset,
            "reads": {"present_position": {"t": read_t, "values": dict(
                zip(self.arm.joints.ids, ticks, strict=True))}},
            "blocks": {},
        }
        if goals and (st.get("moving") or (st.get("stream") or {}).get("active")):
            doc["goals"] = {"t": float(st.get("t", read_t)) - r.offset, "values": goals}
        holder = st.get("holder")
        who = f"armctl serve {r.name}" + (
            f" (controlled by {holder['client']})" if isinstance(holder, dict) else "")
        return Reading(os.getpid(), who, f"{r.name}:{r.info.get('arm')}", doc,
                       now - doc["t"])

    def request_stop(self, reading: Reading, by: str = "") -> None:
        """The view's Stop: the served arm's stop (always accepted)."""
        self.remote.stop()

    def close(self) -> None:
        self.remote.close()
