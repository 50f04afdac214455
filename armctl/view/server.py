"""The page: a viser server drawing a ``ViewSession`` and wiring its controls.

viser serves its own prebuilt client (one HTML file in its wheel: no CDN, works offline) and keeps
every scene node and GUI element in sync over one websocket. This module only says what to draw
and which control calls which session method; it never talks to the bus itself.

Who may move the arm (``docs/security.md`` is the manual): a websocket must come from the view's
own origin, or it is closed before viser reads a message from it; a page of that origin gets its
controls only with the session's token, on loopback as on the network (``armctl.view.access``
has the rules, ``armctl.view.door`` applies them to viser's connections). Every control handler
checks that the connection the event came from was let in, so a hand-made message from any other
connection is refused too.
"""

# lazy imports: viser is the optional [view] extra (+228 ms CPU): the module imports
# without it; armctl.view.require_viser says how to install it
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

import contextlib
import io
import logging
import math
import secrets
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl.telemetry import plain_text
from armctl.view import geometry
from armctl.view.access import Access, bound_addresses, one_port
from armctl.view.door import Door, ServedPage
from armctl.view.lighting import light
from armctl.view.mesh_layer import MeshLayer
from armctl.view.quiet import QuietConnections
from armctl.view.session import Snapshot, ViewSession

if TYPE_CHECKING:
    from armctl.arm.core import Plan
    from armctl.view.share import SharedBus

log = logging.getLogger(__name__)

LINK = (40, 90, 200)
JOINT = (20, 40, 90)
GOAL = (245, 150, 30)
PATH = (220, 30, 30)
RANGE_OK = (60, 170, 90)
RANGE_NEAR = (220, 40, 40)
KEEP_OUT = (220, 60, 60)
FLOOR = (150, 150, 150)
STALE = (160, 160, 160)  # the arm drawn from a reading that is not live
PLOT_PERIOD = 0.5  # s between joint-angle plot refreshes


@dataclass
class _Controls:
    """One authorised page's controls (each page has its own sliders and target)."""

    sliders: dict[str, Any] = field(default_factory=dict)
    tip: Any = None
    target: Any = None
    path: Any = None


class ViewServer(ServedPage):
    """Serve ``session`` on ``host:port`` (port 0: any free port)."""

    def __init__(
        self,
        session: ViewSession,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        token: str | None = None,
    ) -> None:
        import viser

        self.session = session
        self.arm = session.arm
        self.host = host
        #: every session has one, on loopback too (a browser's page on any site can reach
        #: loopback; so can every local user)
        self.token = token or secrets.token_urlsafe(16)
        self.three_d = self.arm.config.kind == "yaw"
        if port == 0 and len(addresses := bound_addresses(host, 0)) > 1:
            port = one_port(addresses)  # one port for all of them: the URL names one
        self._quiet = QuietConnections()
        self._quiet.install()
        # viser prints its own banner with the bare URL (without the token): ours is printed by
        # the command instead
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                self.server = viser.ViserServer(host=host, port=port,
                                                label=f"armctl: {self.arm.config.name}",
                                                verbose=False)
        except BaseException:
            self._quiet.remove()
            raise
        light(self.server)  # Stop must answer at once: armctl.view.lighting
        self.port = int(self.server.get_port())
        self.access = Access(self.token, host=host, port=self.port)
        self.shared: SharedBus | None = None  # set by armctl.view.start with share=True
        self._controls: dict[int, _Controls] = {}
        self._controls_lock = threading.Lock()
        self._last_plot = 0.0
        self._last_md: dict[str, str] = {}
        self._drawn_plan: Plan | None = None
        self._drawn_q: np.ndarray | None = None
        self._plot_stale = True
        self._was_moving = False
        self._drawn_stale: bool | None = None
        self._drawn_path: np.ndarray | None = None
        self.door = Door(self.server, self.access, loopback=self.loopback,
                         on_unlocked=self._build_controls)
        try:
            self.door.hook()
        except BaseException:
            self.close()
            raise
        self._build_scene()
        self._build_shared_gui()
        self.server.on_client_connect(self._client_connected)
        self.server.on_client_disconnect(self._client_gone)
        session.listeners.append(self.redraw)
        self.redraw()

    def close(self) -> None:
        if self.redraw in self.session.listeners:
            self.session.listeners.remove(self.redraw)
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()
        self._quiet.remove()
        if self.shared is not None:
            self.shared.close()

    # ------------------------------------------------------------------ scene
    def _build_scene(self) -> None:
        scene = self.server.scene
        reach = float(sum(self.arm.config.segments)) or 0.3
        if self.three_d:
            scene.set_up_direction("+z")
            # from the front right, the arm left of centre (the control panel sits on the right)
            self.server.initial_camera.position = (1.45 * reach, -0.8 * reach, 0.9 * reach)
            self.server.initial_camera.look_at = (0.4 * reach, 0.4 * reach, 0.15 * reach)
        else:
            scene.set_up_direction("+y")
            self.server.initial_camera.position = (0.45 * reach, 0.1 * reach, 2.4 * reach)
            self.server.initial_camera.look_at = (0.45 * reach, 0.1 * reach, 0.0)
            self.server.initial_camera.up = (0.0, 1.0, 0.0)
        scene.add_grid("/grid", width=2.5 * reach, height=2.5 * reach, plane="xy",
                       cell_size=0.05, section_size=0.25)
        k = len(geometry.joint_points(self.arm, np.zeros(len(self.arm.names))))
        zeros = np.zeros((k - 1, 2, 3))
        self.links = scene.add_line_segments("/arm/links", zeros, LINK, thickness=0.012)
        self.joints = [scene.add_icosphere(f"/arm/joint{i}", radius=0.011, color=JOINT)
                       for i in range(k)]
        self.goal = scene.add_line_segments("/plan/goal", zeros, GOAL, thickness=0.006,
                                            visible=False)
        self.path = scene.add_line_segments("/plan/path", np.zeros((1, 2, 3)), PATH,
                                            thickness=0.003, visible=False)
        self.arcs: dict[str, tuple[Any, Any]] = {}
        for arc in geometry.range_arcs(self.arm, np.zeros(len(self.arm.names))):
            seg = geometry.polyline_segments(arc.points)
            self.arcs[arc.joint] = (
                scene.add_line_segments(f"/ranges/{arc.joint}", seg, RANGE_OK, thickness=0.002),
                scene.add_line_segments(f"/ranges/{arc.joint}_now", arc.pointer[None], RANGE_OK,
                                        thickness=0.003),
            )
        # the URDF's meshes and primitives, when it has them and they are found (else a note)
        self.meshes = MeshLayer.build(scene, self.arm)
        self.meshes.stale_colour = STALE
        self.workspace_nodes: dict[str, Any] = {}
        for shape in geometry.workspace_shapes(self.arm):
            node = f"/workspace/{shape.name.replace(' ', '_')}"
            if isinstance(shape, geometry.Cylinder):
                # viser's cylinder stands along its local z: upright in the base frame
                self.workspace_nodes[shape.name] = scene.add_cylinder(
                    node, radius=shape.radius, height=shape.height, color=KEEP_OUT,
                    position=shape.centre, opacity=0.35)
            else:
                floor = shape.name == "floor"
                self.workspace_nodes[shape.name] = scene.add_box(
                    node, color=FLOOR if floor else KEEP_OUT, dimensions=shape.size,
                    position=shape.centre, opacity=0.25 if floor else 0.35)

    # ------------------------------------------------------------------ GUI
    def _build_shared_gui(self) -> None:
        gui = self.server.gui
        cfg = self.arm.config
        sim = " (SIMULATED bus)" if self.arm.simulated else ""
        gui.add_markdown(f"**{cfg.name}**{sim}: {cfg.kind} arm, {len(cfg.joints)} joints",
                         order=0)
        self.status_md = gui.add_markdown("", order=1)
        self.joints_md = gui.add_markdown("", order=20)
        names = list(self.arm.names)
        palette = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2"]
        series: list[Any] = [{"label": "t (s)"}]
        series += [{"label": n, "stroke": palette[i % len(palette)], "width": 2}
                   for i, n in enumerate(names)]
        self.plot = gui.add_uplot(
            data=tuple(np.zeros(1) for _ in range(len(names) + 1)),
            series=tuple(series),
            title="joint angles (deg) over time (s)",
            scales={"x": {"time": False}},
            aspect=1.6,
            order=30,
        )
        self.servos_md = gui.add_markdown("", order=40)

    def _client_connected(self, client: Any) -> None:
        if self.door.let_in(client):  # else: read only, and a Token field (or, from another
            self._build_controls(client)  # origin, closed already and nothing at all)

    def _build_controls(self, client: Any) -> None:
        if self.session.read_only:
            self._follow_controls(client)
            return
        gui = client.gui
        snap = self.session.snapshot()
        q = snap.q if snap.q is not None else np.zeros(len(self.arm.names))
        c = _Controls()
        move = gui.add_button("Move", color="green", order=2,
                              hint="run the planned move (same checks as the CLI)")
        stop = gui.add_button("Stop (Esc)", color="red", order=3,
                              hint="hold the arm where it is now")
        move.on_click(lambda ev: self._move(ev.client_id, ev.client))
        stop.on_click(lambda ev: self._stop(ev.client_id, ev.client))
        command = gui.add_command("Stop the arm", hotkey="escape",
                                  description="hold the arm where it is now")
        command.on_trigger(lambda ev: self._stop(ev.client_id, ev.client))
        with gui.add_folder("Joint targets (deg)", order=10):
            for jc in self.arm.config.joints:
                i = self.arm.names.index(jc.name)
                # the usable range (the recorded stops less the margin), on the slider's 0.5 deg
                # grid inside it: every slider position is a target the planner may accept
                lo, hi = _slider_range(jc)
                s = gui.add_slider(jc.name, min=lo, max=hi, step=0.5,
                                   initial_value=_clamp(round(math.degrees(q[i]), 1), lo, hi),
                                   hint=f"usable range {lo:.1f} .. {hi:.1f} deg; moving it "
                                   "only plans")
                s.on_update(lambda ev: self._slider_moved(ev.client_id, ev.client))
                c.sliders[jc.name] = s
        with gui.add_folder("Tip target (mm)", order=11):
            tip = self.arm.tip(q) * 1000
            if self.three_d:
                c.tip = gui.add_vector3("target", initial_value=tuple(float(round(v, 1))
                                                                      for v in tip), step=1.0)
            else:
                c.tip = gui.add_vector2("target", initial_value=tuple(float(round(v, 1))
                                                                      for v in tip), step=1.0)
            c.path = gui.add_dropdown("path", options=("line", "joint"), initial_value="line",
                                      hint="line: the tip moves straight; joint: joint space")
            c.tip.on_update(lambda ev: self._tip_typed(ev.client_id, ev.client))
            reset = gui.add_button("Targets = where the arm is")
            reset.on_click(lambda ev: self._sync_controls(client.client_id))
        c.target = client.scene.add_transform_controls(
            "/target", scale=0.06, disable_rotations=True,
            active_axes=(True, True, self.three_d),
            position=tuple(geometry.to_3d(self.arm.tip(q)[None])[0]))
        c.target.on_update(lambda ev: self._target_dragged(ev))
        with self._controls_lock:
            self._controls[client.client_id] = c

    def _follow_controls(self, client: Any) -> None:
        """Following another process: Stop (asks it to stop), and Move shown off, saying why."""
        gui = client.gui
        # above the status text, which changes as the owner moves: buttons that stay put
        stop = gui.add_button("Stop (Esc)", color="red", order=0.1,
                              hint="ask the process moving the arm to stop and hold")
        gui.add_button("Move", color="gray", disabled=True, order=0.2,
                       hint="off: another armctl process holds the port and moves the arm")
        gui.add_markdown(
            "**Read-only**: another armctl process holds the port, so Move is off here; Stop "
            "asks it to stop as Ctrl-C in its terminal would (it holds the arm where it is).",
            order=0.3)
        stop.on_click(lambda ev: self._stop(ev.client_id, ev.client))
        command = gui.add_command("Stop the arm", hotkey="escape",
                                  description="ask the process moving the arm to stop")
        command.on_trigger(lambda ev: self._stop(ev.client_id, ev.client))

    def _client_gone(self, client: Any) -> None:
        with self._controls_lock:
            self._controls.pop(client.client_id, None)
        self.door.forget(client.client_id)

    # ------------------------------------------------------------------ handlers
    def _refuse_unauthorised(self, client_id: int | None, client: Any) -> bool:
        if client_id is None:
            return True  # our own programmatic updates (syncing the sliders): not a request
        if self.authorised(client_id):
            return False
        log.warning("view: refused a control event from a client without the token")
        if client is not None:
            client.add_notification("Refused", "this page gave no token: it cannot move the arm",
                                    color="red", auto_close_seconds=8)
        return True

    def _controls_for(self, client_id: int | None, client: Any) -> _Controls | None:
        """The controls of the page an event came from, if that page may move the arm."""
        if self._refuse_unauthorised(client_id, client):
            return None
        assert client_id is not None
        return self._controls.get(client_id)

    def _slider_moved(self, client_id: int | None, client: Any) -> None:
        c = self._controls_for(client_id, client)
        if c is None:
            return
        targets = {n: math.radians(float(s.value)) for n, s in c.sliders.items()}
        self._report(client, self.session.plan_joints(targets) is not None)

    def _tip_typed(self, client_id: int | None, client: Any) -> None:
        c = self._controls_for(client_id, client)
        if c is None:
            return
        target = [float(v) / 1000.0 for v in c.tip.value]
        c.target.position = tuple(geometry.to_3d(np.asarray(target)[None])[0])
        self._plan_tip(client, c, target)

    def _target_dragged(self, ev: Any) -> None:
        if ev.phase != "end":
            return  # plan once, on release: a line plan per mouse event would flood the CPU
        c = self._controls_for(ev.client_id, ev.client)
        if c is None:
            return
        p = np.asarray(ev.target.position, dtype=float)
        target = list(p if self.three_d else p[:2])
        c.tip.value = tuple(float(round(v * 1000, 1)) for v in target)
        self._plan_tip(ev.client, c, target)

    def _plan_tip(self, client: Any, c: _Controls, target: list[float]) -> None:
        self._report(client, self.session.plan_tip(target, path=str(c.path.value)) is not None)

    def _move(self, client_id: int | None, client: Any) -> None:
        if self._refuse_unauthorised(client_id, client):
            return
        self._report(client, self.session.move())

    def _stop(self, client_id: int | None, client: Any) -> None:
        if self._refuse_unauthorised(client_id, client):
            return
        self.session.stop()
        self._sync_controls()

    def _report(self, client: Any, ok: bool) -> None:
        if not ok and client is not None:
            msg = self.session.snapshot().message
            client.add_notification("Refused", msg.removeprefix("refused: "), color="red",
                                    auto_close_seconds=10)

    def _sync_controls(self, only: int | None = None) -> None:
        """Every page's targets back to where the arm is (after a move, a Stop, or asked)."""
        snap = self.session.snapshot()
        if snap.q is None:
            return
        tip = self.arm.tip(snap.q)
        with self._controls_lock:
            controls = [c for cid, c in self._controls.items() if only in (None, cid)]
        for c in controls:
            for jc in self.arm.config.joints:
                s = c.sliders[jc.name]
                deg = math.degrees(float(snap.q[self.arm.names.index(jc.name)]))
                s.value = _clamp(round(deg, 1), *_slider_range(jc))
            c.tip.value = tuple(float(round(v * 1000, 1)) for v in tip)
            c.target.position = tuple(geometry.to_3d(tip[None])[0])

    # ------------------------------------------------------------------ drawing
    def redraw(self) -> None:
        snap = self.session.snapshot()
        # only what changed goes to the browsers: an arm at rest costs no traffic nor redraws
        stale = snap.stale is not None
        if snap.q is not None and (self._drawn_q is None or stale != self._drawn_stale
                                   or not np.array_equal(snap.q, self._drawn_q)):
            self._drawn_q = snap.q
            self._plot_stale = True
            self._draw_arm(snap.q, stale=stale)
        self._drawn_stale = stale
        if self.session.read_only:
            self._draw_followed(snap.followed_path)
        else:
            self._draw_plan(snap.plan)
        self._markdown(self.status_md, "status", _status_text(snap))
        self._markdown(self.joints_md, "joints", self._joints_table(snap))
        self._markdown(self.servos_md, "servos", _servos_table(snap))
        now = time.monotonic()
        if self._plot_stale and now - self._last_plot >= PLOT_PERIOD:
            self._last_plot = now
            self._plot_stale = False
            self._draw_plot()
        if self._was_moving and not snap.moving:
            self._sync_controls()
        self._was_moving = snap.moving

    def _markdown(self, handle: Any, key: str, text: str) -> None:
        if self._last_md.get(key) != text:
            self._last_md[key] = text
            handle.content = text

    def _draw_arm(self, q: np.ndarray, *, stale: bool = False) -> None:
        pts = geometry.joint_points(self.arm, q)
        seg = geometry.polyline_segments(pts)
        self.links.points = seg
        if stale != self._drawn_stale:  # new colours only when live/stale changes
            self.links.colors = _colours(len(seg), STALE if stale else LINK)
            for handle in self.joints:
                handle.color = STALE if stale else JOINT
            self.meshes.set_stale(stale)
        for handle, p in zip(self.joints, pts, strict=True):
            handle.position = np.asarray(p, dtype=float)
        self.meshes.pose(q)
        for arc in geometry.range_arcs(self.arm, q):
            line, pointer = self.arcs[arc.joint]
            colour = RANGE_NEAR if arc.near_limit else RANGE_OK
            seg = geometry.polyline_segments(arc.points)
            line.points = seg
            line.colors = _colours(len(seg), colour)
            pointer.points = arc.pointer[None]
            pointer.colors = _colours(1, colour)

    def _draw_plan(self, plan: Plan | None) -> None:
        if plan is self._drawn_plan:
            return
        self._drawn_plan = plan
        if plan is None:
            self._show_path(None, None)
            return
        tips = plan.path.tips
        if tips is None or len(tips) < 2:
            tips = np.array([self.arm.tip(q) for q in plan.path.angles])
        self._show_path(plan.goal, np.asarray(tips))

    def _draw_followed(self, path: np.ndarray | None) -> None:
        """The path the followed process is streaming (shown while it writes goals)."""
        if path is self._drawn_path:
            return
        self._drawn_path = path
        if path is None:
            self._show_path(None, None)
            return
        self._show_path(path[-1], np.array([self.arm.tip(q) for q in path]))

    def _show_path(self, goal: np.ndarray | None, tips: np.ndarray | None) -> None:
        """The goal's posture and the tip's path to it (None: neither)."""
        if goal is None or tips is None:
            self.goal.visible = False
            self.path.visible = False
            return
        self.goal.points = geometry.polyline_segments(geometry.joint_points(self.arm, goal))
        seg = geometry.polyline_segments(tips)
        self.path.points = seg
        self.path.colors = _colours(len(seg), PATH)
        self.goal.visible = True
        self.path.visible = True

    def _draw_plot(self) -> None:
        hist = list(self.session.history)
        if len(hist) < 2:
            return
        t = np.array([h[0] for h in hist])
        q = np.degrees(np.array([h[1] for h in hist]))
        self.plot.data = (t, *[q[:, i] for i in range(q.shape[1])])

    def _joints_table(self, snap: Snapshot) -> str:
        now_head = "last read (deg, STALE)" if snap.stale else "now (deg)"
        rows = [f"| joint | {now_head} | end stops (deg) | to end stop |",
                "|---|---:|---:|---:|"]
        for jc in self.arm.config.joints:
            lo, hi = math.degrees(jc.min_rad), math.degrees(jc.max_rad)  # the recorded stops
            if snap.q is None:
                now, margin = "?", "?"
            else:
                v = math.degrees(float(snap.q[self.arm.names.index(jc.name)]))
                m = min(v - lo, hi - v)
                now = f"{v:.1f}"
                margin = f"**{m:.1f}**" if m < math.degrees(geometry.NEAR_LIMIT) else f"{m:.1f}"
            rows.append(f"| {jc.name} | {now} | {lo:.0f} .. {hi:.0f} | {margin} |")
        return "\n".join(rows)


def _status_text(snap: Snapshot) -> str:
    parts = []
    if snap.following:
        # what the channel says is the channel's: said so, and shown as plain text only
        parts.append(f"**{_md(snap.following)}** (positions from its telemetry channel)")
        parts.append("**STALE**: " + _md(snap.stale) if snap.stale else "live")
    parts.append(f"**{'Moving' if snap.moving else 'Idle'}**: {_md(snap.message)}")
    if snap.other_host:
        parts.append(f"**Following**: {_md(snap.other_host)}")
    if snap.read_error:
        parts.append(f"**read error**: {_md(snap.read_error)}")
    return "\n\n".join(parts)


_MD_SPECIAL = frozenset("\\`*_{}[]()<>#+-.!|~&:")


def _md(text: str, limit: int = 400) -> str:
    """Text as markdown that shows exactly that text: plain (no control characters), short,
    and every markdown or HTML character escaped, so nothing in it becomes a link, an image
    (a request to another site) or markup."""
    return "".join("\\" + c if c in _MD_SPECIAL else c for c in plain_text(text, limit))


def _servos_table(snap: Snapshot) -> str:
    rows = ["| servo | temp (°C) | load (%) | volts | torque | flags |",
            "|---|---:|---:|---:|---|---|"]

    def num(v: float | None, fmt: str) -> str:
        return "n/a" if v is None else format(v, fmt)

    for r in snap.servos:
        if r.error:
            rows.append(f"| {r.joint} ({r.servo_id}) | | | | | no answer: {_md(r.error, 120)} |")
            continue
        torque = "n/a" if r.torque is None else ("on" if r.torque else "off")
        rows.append(f"| {r.joint} ({r.servo_id}) | {num(r.temperature, '.0f')} | "
                    f"{num(r.load, '.0f')} | {num(r.voltage, '.1f')} | {torque} | "
                    f"{', '.join(r.flags) or 'ok'} |")
    return "\n".join(rows)


def _colours(n: int, rgb: tuple[int, int, int]) -> np.ndarray:
    """One colour for ``n`` segments, as viser's line segments take it: (n, 2, 3) uint8."""
    return np.tile(np.asarray(rgb, dtype=np.uint8), (n, 2, 1))


def _slider_range(jc: Any) -> tuple[float, float]:
    """A joint's usable range in degrees, shrunk to the 0.5 deg grid inside it."""
    lo = math.degrees(getattr(jc, "lo_rad", jc.min_rad))
    hi = math.degrees(getattr(jc, "hi_rad", jc.max_rad))
    return math.ceil(lo * 2 - 1e-9) / 2, math.floor(hi * 2 + 1e-9) / 2


def _clamp(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)
