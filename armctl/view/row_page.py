"""The page of a row of served arms (``armctl.view.row``): viser, behind the view's own door.

Who may press Stop is decided as for every view (``docs/security.md``): a websocket from another
origin is closed, and a page of the view's origin gets its controls (an arm to choose, Stop)
only with the session's token (``armctl.view.access``, ``armctl.view.door``); each handler
checks it again. What a served arm says of itself (its name, its controller, why it is stale)
is shown as plain text, never as markup.
"""

# lazy imports: viser is the optional [view] extra (+211 ms CPU): the module imports
# without it; armctl.view.require_viser says how to install it
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

import contextlib
import io
import logging
import secrets
import threading
from typing import Any

import numpy as np

from armctl.telemetry import plain_text
from armctl.view import geometry
from armctl.view.access import Access, bound_addresses, one_port
from armctl.view.door import Door, ServedPage
from armctl.view.lighting import light
from armctl.view.quiet import QuietConnections
from armctl.view.row import JOINT, LINK, STALE, Member, ServedRow

log = logging.getLogger(__name__)

_MD_SPECIAL = frozenset("\\`*_{}[]()<>#+-.!|~&:")


def md(text: str, limit: int = 200) -> str:
    """Text as markdown showing exactly that text (plain, short, every markup character
    escaped: nothing in it becomes a link, an image or markup)."""
    return "".join("\\" + c if c in _MD_SPECIAL else c for c in plain_text(text, limit))


class RowServer(ServedPage):
    """Serve ``row`` on ``host:port`` (port 0: any free port)."""

    def __init__(self, row: ServedRow, *, host: str = "127.0.0.1", port: int = 8080,
                 token: str | None = None) -> None:
        import viser

        self.row = row
        self.host = host
        self.token = token or secrets.token_urlsafe(16)
        if port == 0 and len(addresses := bound_addresses(host, 0)) > 1:
            port = one_port(addresses)
        self._quiet = QuietConnections()
        self._quiet.install()
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                self.server = viser.ViserServer(host=host, port=port, verbose=False,
                                                label=f"armctl: {row.pattern}")
        except BaseException:
            self._quiet.remove()
            raise
        light(self.server)  # Stop must answer at once: armctl.view.lighting
        self.port = int(self.server.get_port())
        self.access = Access(self.token, host=host, port=self.port)
        self._lock = threading.RLock()
        self._drawn: dict[str, tuple[np.ndarray | None, bool, str]] = {}
        self._choice: dict[int, Any] = {}  # an authorised page's arm dropdown
        self._last_md = ""
        self.message = ""
        self.door = Door(self.server, self.access, loopback=self.access.loopback,
                         on_unlocked=self._build_controls)
        try:
            self.door.hook()
        except BaseException:
            self.close()
            raise
        self._build_scene()
        gui = self.server.gui
        gui.add_markdown(f"**{md(row.pattern)}**: served arms drawn with the config of "
                         f"{md(row.arm_name)}, read-only (at most {row.max_arms})", order=0)
        self.status_md = gui.add_markdown("", order=1)
        self.server.on_client_connect(self._client_connected)
        self.server.on_client_disconnect(self._client_gone)
        row.listeners.append(self.redraw)
        self.redraw()

    def close(self) -> None:
        if self.redraw in self.row.listeners:
            self.row.listeners.remove(self.redraw)
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()
        self._quiet.remove()

    # ------------------------------------------------------------------ scene
    def _build_scene(self) -> None:
        scene = self.server.scene
        reach, n = self.row.reach, max(1, self.row.max_arms)
        width = self.row.spacing * (len(self.row.members) or 1)  # the row, from end to end
        centre = 0.5 * self.row.spacing * max(0, len(self.row.members) - 1)
        if self.row.three_d:
            scene.set_up_direction("+z")
            self.server.initial_camera.position = (centre, -0.55 * width - 1.2 * reach,
                                                   0.9 * reach)
            self.server.initial_camera.look_at = (centre, 0.0, 0.15 * reach)
        else:
            scene.set_up_direction("+y")
            self.server.initial_camera.position = (centre, 0.1 * reach, 0.6 * width + reach)
            self.server.initial_camera.look_at = (centre, 0.1 * reach, 0.0)
            self.server.initial_camera.up = (0.0, 1.0, 0.0)
        scene.add_grid("/grid", width=self.row.spacing * n, height=2.5 * reach, plane="xy",
                       cell_size=0.05, section_size=0.25,
                       position=(0.5 * self.row.spacing * (n - 1), 0.0, 0.0))

    def _nodes(self, m: Member, k: int) -> dict[str, Any]:
        """The scene nodes of arm ``m`` (made at its first drawing: ``k`` points)."""
        if not m.nodes:
            scene = self.server.scene
            base = f"/row/arm{m.index}"
            m.nodes["links"] = scene.add_line_segments(f"{base}/links", np.zeros((k - 1, 2, 3)),
                                                       LINK, thickness=0.012)
            m.nodes["joints"] = [scene.add_icosphere(f"{base}/joint{i}", radius=0.011,
                                                     color=JOINT) for i in range(k)]
            m.nodes["label"] = scene.add_label(
                f"{base}/label", plain_text(m.name, 60),
                position=tuple(m.offset - np.array([0.0, 0.25 * self.row.reach, 0.0])))
        return m.nodes

    # ------------------------------------------------------------------ drawing
    def redraw(self) -> None:
        """Draw what changed: an arm's pose, or its live/stale/gone state; and the status."""
        with self._lock:
            for m in list(self.row.members.values()):
                self._draw(m)
            lines = ["| arm | state |", "|---|---|"]
            for m in list(self.row.members.values()):
                lines.append(f"| {md(m.name, 60)} | {md(m.state(), 160)} |")
            if self.row.left_out:
                lines.append(f"\n{len(self.row.left_out)} more arm(s) not drawn (at most "
                             f"{self.row.max_arms} on one page): "
                             + md(", ".join(sorted(self.row.left_out)), 200))
            if self.message:
                lines.append("\n" + md(self.message, 300))
            names = tuple(self.row.members)
            for choice in self._choice.values():  # an arm added later can be chosen too
                if names and tuple(choice.options) != names:
                    choice.options = names
            text = "\n".join(lines)
            if text != self._last_md:
                self._last_md = text
                self.status_md.content = text

    def _draw(self, m: Member) -> None:
        pts = self.row.points(m)
        state = m.state()
        live = state == "live"
        label = m.name if live else f"{m.name} ({'gone' if m.gone else 'stale'})"
        last = self._drawn.get(m.name)
        if last is not None and last[1] == live and last[2] == label and (
                (pts is None and last[0] is None)
                or (pts is not None and last[0] is not None and np.array_equal(pts, last[0]))):
            return  # nothing changed: no traffic
        self._drawn[m.name] = (pts, live, label)
        if pts is None:
            return
        nodes = self._nodes(m, len(pts))
        seg = geometry.polyline_segments(pts)
        nodes["links"].points = seg
        colour = LINK if live else STALE
        nodes["links"].colors = np.tile(np.array(colour, dtype=np.uint8), (len(seg), 2, 1))
        for handle, p in zip(nodes["joints"], pts, strict=True):
            handle.position = np.asarray(p, dtype=float)
            handle.color = JOINT if live else STALE
        nodes["label"].text = plain_text(label, 80)

    # ------------------------------------------------------------------ controls
    def _client_connected(self, client: Any) -> None:
        if self.door.let_in(client):
            self._build_controls(client)

    def _build_controls(self, client: Any) -> None:
        gui = client.gui
        names = tuple(self.row.members) or ("(none)",)
        choice = gui.add_dropdown("arm", options=names, initial_value=names[0], order=0.1,
                                  hint="the arm Stop acts on")
        stop = gui.add_button("Stop (Esc)", color="red", order=0.2,
                              hint="stop the chosen served arm: it holds where it is")
        stop.on_click(lambda ev: self._stop(ev.client_id, ev.client))
        command = gui.add_command("Stop the chosen arm", hotkey="escape",
                                  description="stop the chosen served arm")
        command.on_trigger(lambda ev: self._stop(ev.client_id, ev.client))
        with self._lock:
            self._choice[client.client_id] = choice

    def _client_gone(self, client: Any) -> None:
        with self._lock:
            self._choice.pop(client.client_id, None)
        self.door.forget(client.client_id)

    def _stop(self, client_id: int | None, client: Any) -> str | None:
        """Stop the arm chosen on that page, if the page gave the token (else refused)."""
        if client_id is None or not self.authorised(client_id):
            log.warning("view: refused a Stop from a client without the token")
            if client is not None:
                client.add_notification("Refused", "this page gave no token: it cannot stop "
                                        "an arm", color="red", auto_close_seconds=8)
            return None
        with self._lock:
            choice = self._choice.get(client_id)
        if choice is None:
            return None
        text = self.row.stop(str(choice.value))
        self.message = text
        self.redraw()
        return text
