"""Arms on the network: ``armctl serve``, ``armctl list``, and the everyday commands run with
``armctl --remote NAME`` against a served arm (docs/remote.md).

``--remote`` swaps the command for its variant here (``ArmctlGroup.get_command``): the same
arguments and options, sent to the server, which plans and checks it with the very same Arm. A
command without a remote variant is refused with --remote, before anything is sent.
"""

from __future__ import annotations

import contextlib
import math
import platform
import threading
import time
import webbrowser
from typing import TYPE_CHECKING, Any

import typer
from typer.core import TyperCommand

from armctl import bounds
from armctl.arm.connect import assumed_start
from armctl.arm.core import Arm
from armctl.choices import ELBOWS, PATHS
from armctl.cli.app import (
    NUMERIC_ARGS,
    State,
    app,
    choice,
    emit,
    positive,
    register_remote_variants,
    state,
    user_errors,
)
from armctl.cli.checks import bounded
from armctl.cli.common import load_config, make_arm
from armctl.cli.lazy import LazyGroup, lazy_group
from armctl.cli.move_options import (
    ASSIGNMENTS_ARG,
    DURATION_OPTION,
    ELBOW_OPTION,
    HOW_ARG,
    PATH_OPTION,
    PITCH_OPTION,
    SPEED_OPTION,
    X_ARG,
    Y_ARG,
    Z_OPTION,
    parse_assignments,
    parse_opening,
)
from armctl.cli.serving import view_row
from armctl.clock import RealClock
from armctl.config.resolve import resolve_config
from armctl.errors import ConfigError, UsageError
from armctl.remote import connect, require_remote
from armctl.remote.net import (
    DEFAULT_ENDPOINT,
    check_endpoint,
    direct,
    endpoints_from_env,
    open_session,
)
from armctl.teleop.mapping import check_calibrated, settings_for
from armctl.view import require_viser, start_following
from armctl.view.remote_source import RemoteFollower

# lazy imports: `armctl --help` must not import msgspec, numpy (+24, +100 ms: docs/benchmarks.md)

if TYPE_CHECKING:
    from armctl.remote.client import RemoteArm


# ---------------------------------------------------------------------------- serve, list

_HOLD_S = bounds.Bound("s", 0.005, 5.0)
_LEASE_S = bounds.Bound("s", 0.05, 600.0)
_WAIT_S = bounds.Bound("s", 0.05, 30.0)


def default_name(cfg_name: str) -> str:
    """``HOST/ARM``: the host's name (``platform.node()``, the same as ``socket.gethostname()``
    on Linux, but ``platform`` is loaded by typer anyway and ``socket`` would be 2-3 ms more at
    start-up) and the config's, as Zenoh key segments."""
    def seg(s: str) -> str:
        out = "".join(c if c.isalnum() or c in "-_." else "-" for c in s).strip("-")
        return out or "arm"

    return f"{seg(platform.node())}/{seg(cfg_name)}"


@app.command("serve")
@user_errors
def serve(
    ctx: typer.Context,
    name: str | None = typer.Option(None, "--name", help="The key it is served under, e.g. "
                                    "lab/arm1 (default: HOST/ARM, from the host and the config)."),
    listen: list[str] | None = typer.Option(None, "--listen", help="Zenoh endpoint to listen "
                                            "on (repeatable; default tcp/127.0.0.1:7447, or "
                                            "the --zenoh-config's). Off the loopback only "
                                            "with TLS/auth in --zenoh-config."),
    hold_after: float = typer.Option(0.1, "--hold-after", help="Hold the arm when its "
                                     "controlling client is silent this long during a move "
                                     "or a stream, s.", callback=bounded("--hold-after", _HOLD_S)),
    lease: float = typer.Option(2.0, "--lease", help="A control lease not renewed for this "
                                "long ends (others may take control), s.",
                                callback=bounded("--lease", _LEASE_S)),
) -> None:
    """Serve the arm on the network (Zenoh): its state, and its commands through the same
    checks as here. Ctrl-C stops serving; the arm holds, then its exit policy applies."""
    st = state(ctx)

    require_remote()  # before the arm is made: a missing extra changes nothing
    from armctl.remote import protocol as p
    from armctl.remote.server import ArmServer

    for ep in listen or []:
        check_endpoint(ep, "--listen")
    eps = list(listen or ([] if st.zenoh_config else [DEFAULT_ENDPOINT]))
    arm = make_arm(st, clock=RealClock())  # served moves run in real time, also simulated
    key = p.check_name(name or default_name(arm.config.name))
    session = open_session(listen=eps, config_file=st.zenoh_config, serving=True)
    try:
        with arm:
            server = ArmServer(arm, session, key, hold_after=hold_after, lease_ttl=lease)
            typer.echo(f"armctl serve: {key} on {', '.join(eps) or 'the Zenoh config'}",
                       err=True)
            try:
                server.serve()
            finally:
                server.close()
    finally:
        session.close()


def _connect(st: State, name: str) -> RemoteArm:
    require_remote()

    if st.remote is not None:  # the options of a local arm mean nothing for a served one
        local = [o for o, on in (("--dry-run", st.dry_run), ("--port", st.port is not None),
                                 ("--physics", st.physics), ("--trace", st.trace),
                                 ("--allow-uncalibrated", st.allow_uncalibrated)) if on]
        if local:
            raise UsageError(
                f"{', '.join(local)} do{'es' if len(local) == 1 else ''} not apply with "
                f"--remote: the served arm is {name}, as its server was started",
                hint="a dry run of a served arm is its server's: armctl --dry-run serve ...; "
                "to see a plan first, the served commands print it before moving")

    return connect(name, zenoh_config=st.zenoh_config)


@app.command("list")
@user_errors
def list_arms(
    ctx: typer.Context,
    pattern: str = typer.Argument("**", help="Names to look for (a Zenoh key expression, "
                                  "e.g. 'lab/*')."),
    timeout: float = typer.Option(1.0, "--timeout", help="How long to wait for answers, s.",
                                  callback=bounded("--timeout", _WAIT_S)),
) -> None:
    """The arms served on the network (reachable from here), with their state."""
    st = state(ctx)

    require_remote()
    from armctl.remote import protocol as p
    from armctl.remote.client import served_names

    session = open_session(connect=None if st.zenoh_config else endpoints_from_env(),
                           config_file=st.zenoh_config)
    rows: list[dict[str, Any]] = []
    states: dict[str, dict[str, Any]] = {}

    def on_state(sample: Any) -> None:  # the newest state of each arm, while we look
        with contextlib.suppress(p.ProtocolError):
            states[str(sample.key_expr)[: -len("/state")]] = p.decode_json(
                bytes(sample.payload.to_bytes()), "state")

    try:
        sub = session.declare_subscriber(f"{pattern}/state", direct(on_state))
        names = served_names(session, pattern, timeout)
        for n in names:
            row: dict[str, Any] = {"name": n}
            for r in session.get(p.key(n, "info"), timeout=timeout):
                if r.ok is not None:
                    with_info = p.decode_json(bytes(r.ok.payload.to_bytes()), "info")
                    info = with_info.get("result") or {}
                    row.update(arm=info.get("arm"), kind=info.get("kind"),
                               geometry=info.get("geometry"), simulated=info.get("simulated"))
            rows.append(row)
        deadline = time.monotonic() + timeout  # a state of each, published at its control rate
        while any(n not in states for n in names) and time.monotonic() < deadline:
            time.sleep(0.01)
        sub.undeclare()
    finally:
        session.close()
    for row in rows:
        s = states.get(row["name"]) or {}
        holder = s.get("holder")
        tip = s.get("tip")
        row.update(tip_mm=[round(float(v) * 1000, 1) for v in tip] if isinstance(tip, list)
                   else None, controlled_by=holder.get("client") if isinstance(holder, dict)
                   else None, moving=bool(s.get("moving")),
                   healthy=(s.get("health") or {}).get("ok"))

    def line(r: dict[str, Any]) -> str:
        tip = "" if r["tip_mm"] is None else f" tip ({', '.join(map(str, r['tip_mm']))}) mm"
        who = f" controlled by {r['controlled_by']}" if r["controlled_by"] else " free"
        # a URDF chain is a 3-D ("yaw") arm too: say where its geometry comes from instead
        shape = r.get("geometry") if r.get("geometry") not in (None, "segments") else r.get("kind")
        return (f"{r['name']:<24} {r.get('arm') or '?':<10} {shape or '':<12}"
                f"{' simulated' if r.get('simulated') else ''}{tip}{who}"
                f"{' moving' if r['moving'] else ''}")

    emit(st, rows, lambda: "\n".join(line(r) for r in rows) or "no served arms found")


@app.command("stop")
@user_errors
def stop_local(ctx: typer.Context) -> None:
    """Stop a served arm (with --remote NAME): its move or stream ends, holding."""

    raise UsageError("stop acts on a served arm", hint="armctl --remote NAME stop")


# ---------------------------------------------------------------------------- --remote NAME

remote_app = typer.Typer(rich_markup_mode=None, add_completion=False, cls=LazyGroup)


def _report(st: State, result: dict[str, Any], what: str) -> None:
    tip = result.get("final_tip_mm") or []
    head = "arrived" if result.get("arrived") else "stopped"
    sim = " (simulated)" if result.get("simulated") else ""
    emit(st, result, f"{head}: tip at ({', '.join(f'{v:.1f}' for v in tip)}) mm{sim} [{what}]")


def _plan_text(result: dict[str, Any]) -> str:
    tip = result.get("tip_mm") or []
    lines = [f"plan: {result.get('path')} path, {result.get('steps')} steps, "
             f"{result.get('duration_s', 0):.2f} s; tip -> "
             f"({', '.join(f'{v:.1f}' for v in tip)}) mm"]
    for n, j in (result.get("joints") or {}).items():
        lines.append(f"  {n:<14} {j['start_deg']:8.2f} -> {j['goal_deg']:8.2f} deg   "
                     f"goal {j['goal_ticks']:5d} ticks (id {j['servo_id']})")
    lines.extend(f"  note: {n}" for n in result.get("notes") or [])
    return "\n".join(lines)


def _move(st: State, arm: RemoteArm, op: str, **fields: Any) -> None:
    """Plan on the server (printed), then move: the plan is checked before anything moves."""
    plan = arm.command(op, plan_only=True, **fields)
    typer.echo(_plan_text(plan.get("plan", plan)), err=st.json)
    _report(st, arm.command(op, **fields), arm.name)


@remote_app.command("move-to-xy", context_settings=NUMERIC_ARGS)
@user_errors
def r_move_to_xy(
    ctx: typer.Context,
    x: float = X_ARG,
    y: float = Y_ARG,
    z: float | None = Z_OPTION,
    pitch: float | None = PITCH_OPTION,
    elbow: str = ELBOW_OPTION,
    speed: float | None = SPEED_OPTION,
    duration: float | None = DURATION_OPTION,
    path: str = PATH_OPTION,
) -> None:
    """Move the served arm's tip to X Y (mm)."""
    st = state(ctx)

    elbow_c, path_c = choice(elbow, ELBOWS, "--elbow"), choice(path, PATHS, "--path")
    positive(speed, "--speed", "mm/s")
    positive(duration, "--duration", "seconds")
    with _connect(st, _name(st)) as arm:
        yaw = arm.info.get("kind") == "yaw"
        if yaw and z is None:
            raise UsageError(f"{arm.name} is a 3-D (yaw) arm: the target needs a height",
                             hint="give --z HEIGHT in mm (above the base)")
        if not yaw and z is not None:
            raise UsageError(f"{arm.name} is a planar arm: --z does not apply",
                             hint="give x y only")
        target = [x, y, z] if z is not None else [x, y]
        _move(st, arm, "move_to", target=[v / 1000.0 for v in target],
              pitch=None if pitch is None else math.radians(pitch), elbow=elbow_c, path=path_c,
              speed=None if speed is None else speed / 1000.0, duration=duration)


@remote_app.command("move-joints", context_settings=NUMERIC_ARGS)
@user_errors
def r_move_joints(
    ctx: typer.Context,
    assignments: list[str] = ASSIGNMENTS_ARG,
    duration: float | None = DURATION_OPTION,
) -> None:
    """Move the served arm's joints to absolute angles (deg)."""
    st = state(ctx)
    positive(duration, "--duration", "seconds")
    targets = parse_assignments(assignments)
    with _connect(st, _name(st)) as arm:
        _move(st, arm, "move_joints", targets=targets, duration=duration)


@remote_app.command("jog", context_settings=NUMERIC_ARGS)
@user_errors
def r_jog(
    ctx: typer.Context,
    joint: str = typer.Argument(..., help="Joint name."),
    delta: float = typer.Argument(..., help="Degrees to turn it by."),
) -> None:
    """Turn one joint of the served arm by DELTA degrees."""
    st = state(ctx)
    with _connect(st, _name(st)) as arm:
        _move(st, arm, "jog", joint=joint, delta=math.radians(delta))


@remote_app.command("home")
@user_errors
def r_home(ctx: typer.Context) -> None:
    """Move the served arm to its rest pose."""
    st = state(ctx)
    with _connect(st, _name(st)) as arm:
        _move(st, arm, "home")


@remote_app.command("gripper", context_settings=NUMERIC_ARGS)
@user_errors
def r_gripper(
    ctx: typer.Context,
    how: str = HOW_ARG,
    force: float | None = typer.Option(None, "--force", help="close: the holding force, %."),
) -> None:
    """Open, set or close (grasp) the served arm's gripper."""
    st = state(ctx)

    frac, grasping = parse_opening(how)
    with _connect(st, _name(st)) as arm:
        if grasping:
            r = arm.grasp(force)
            emit(st, r, f"grasp: {r.get('grasp')}")
            return
        if force is not None:
            raise UsageError("--force applies to `gripper close` only")
        _report(st, arm.gripper(frac), arm.name)


@remote_app.command("torque")
@user_errors
def r_torque(
    ctx: typer.Context,
    switch: str = typer.Argument(..., metavar="on|off", help="on: hold position; off: limp."),
) -> None:
    """Switch all of the served arm's joints on (holding where they are) or off (limp)."""
    st = state(ctx)

    if switch not in ("on", "off"):
        raise UsageError(f"torque takes on or off, not {switch!r}")
    with _connect(st, _name(st)) as arm:
        emit(st, arm.set_torque(switch == "on"), f"torque {switch}: {arm.name}")


@remote_app.command("stop")
@user_errors
def r_stop(ctx: typer.Context) -> None:
    """Stop the served arm (always accepted): its move or stream ends at the next step,
    holding; queued commands are cancelled."""
    st = state(ctx)
    with _connect(st, _name(st)) as arm:
        r = arm.stop()
        emit(st, r, f"stopped {arm.name} ({r.get('cancelled', 0)} queued commands cancelled)")


def _status(ctx: typer.Context) -> None:
    st = state(ctx)
    with _connect(st, _name(st)) as arm:
        s = arm.state()
        joints = {n: round(math.degrees(v), 3) for n, v in arm.read_joints().items()}
        tip = [round(v * 1000, 3) for v in arm.read_pose()]
        holder = s.get("holder")
        data = {"name": arm.name, "arm": arm.info.get("arm"), "joints_deg": joints,
                "tip_mm": tip, "holder": holder, "health": s.get("health"),
                "moving": s.get("moving"), "stream": s.get("stream"),
                "age_s": round(arm.server_now() - float(s["read_t"]), 4),
                "clock_offset_s": arm.offset, "rtt_s": arm.rtt}
        lines = [f"  {n:<14} {v:8.2f} deg" for n, v in joints.items()]
        lines.append(f"tip at ({', '.join(f'{v:.1f}' for v in tip)}) mm")
        lines.append("control: " + (f"{holder['client']} (epoch {holder['epoch']})"
                                    if isinstance(holder, dict) else "free"))
        health = s.get("health") or {}
        lines.append("health: " + ("ok" if health.get("ok") else str(health.get("error"))))
        emit(st, data, "\n".join(lines))


@remote_app.command("status")
@user_errors
def r_status(ctx: typer.Context) -> None:
    """The served arm's state: joints, tip, who controls it, health."""
    _status(ctx)


@remote_app.command("pose")
@user_errors
def r_pose(ctx: typer.Context) -> None:
    """Where the served arm is (as status)."""
    _status(ctx)


@remote_app.command("view")
@user_errors
def r_view(
    ctx: typer.Context,
    host: str = typer.Option("127.0.0.1", "--host", help="Address the page listens on."),
    http_port: int = typer.Option(8080, "--http-port", help="TCP port of the page."),
    no_browser: bool = typer.Option(False, "--no-browser", help="Only print the URL."),
) -> None:
    """Draw the served arm live in the browser, read-only (Stop stops it); a pattern
    (--remote 'lab/*') draws every arm it matches side by side. --config: the served arm's
    config, for the drawing."""
    st = state(ctx)
    from armctl.remote.client import is_pattern

    if is_pattern(_name(st)):
        view_row(st, _name(st), host=host, http_port=http_port, no_browser=no_browser)
        return

    if not 0 <= http_port <= 65535:
        raise ConfigError(f"--http-port must be 0..65535, not {http_port}")
    require_viser()
    cfg = load_config(st)
    # the drawing's arm: never opened, no port read (the served arm's process owns its port)
    arm = Arm.from_config(cfg, dry_run=True, start=assumed_start(cfg), clock=RealClock())
    remote = _connect(st, _name(st))
    follower = RemoteFollower(remote, arm)
    # the Follower face, duck-typed (armctl.view.remote_source says which of it)
    session, server = start_following(arm, follower, host=host,  # type: ignore[arg-type]
                                      port=http_port)
    try:
        typer.echo(f"armctl: view of {remote.name} at {server.url} (read-only; Ctrl-C to stop)")
        if not no_browser:
            webbrowser.open(server.url)
        threading.Event().wait()
    finally:
        server.close()
        session.close()


def _name(st: State) -> str:
    assert st.remote is not None
    return st.remote


_LOCAL_TOO = ("list", "serve")


def remote_command(name: str) -> Any:
    """The ``--remote`` variant of command ``name``, a refusal for one without (None: the
    command runs as it is: ``list``)."""
    if name in _LOCAL_TOO:
        return None
    cmds = lazy_group(remote_app).commands  # builds only the variant asked for
    if name in cmds:
        return cmds[name]

    @user_errors
    def refuse() -> None:
        raise UsageError(f"{name} does not run against a served arm (--remote)",
                         hint=f"--remote runs {', '.join(sorted(cmds))}")

    settings = {"ignore_unknown_options": True, "allow_extra_args": True}
    return TyperCommand(name, callback=refuse, context_settings=settings)


# ---------------------------------------------------------------------------- teleop


def teleop_remote(st: State, leader_remote: str | None, follower_remote: str | None, *,
                  leader: Any, follower: Any, leader_port: str | None,
                  follower_port: str | None, hz: float | None, seconds: float | None,
                  dry_run: bool, leader_timeout_ms: float | None) -> None:
    """``armctl teleop --leader-remote A --follower-remote B`` (either side may be local:
    ``--leader``/``--follower`` configs): ``armctl.remote.teleop``."""

    from armctl.remote import teleop as rt

    lcfg = resolve_config(leader) if leader is not None else None
    fcfg = resolve_config(follower) if follower is not None else None
    for role, cfg, remote in (("leader", lcfg, leader_remote), ("follower", fcfg, follower_remote)):
        if cfg is None and remote is None:
            raise UsageError(f"teleop needs the {role}: --{role}-remote NAME or --{role} "
                             "CONFIG")
        if cfg is not None and remote is None and not dry_run:
            check_calibrated(cfg, role)  # before any port is opened
    timeout = (leader_timeout_ms / 1000.0 if leader_timeout_ms is not None else
               settings_for(lcfg, fcfg).leader_timeout if lcfg and fcfg else 0.1)
    with contextlib.ExitStack() as stack:
        def side(remote: str | None, cfg: Any, port: str | None) -> Any:
            if remote is not None:
                return stack.enter_context(_connect(st, remote))
            arm = Arm.from_config(cfg, port=port, dry_run=dry_run, clock=RealClock())
            return stack.enter_context(arm)

        la = side(leader_remote, lcfg, leader_port)
        fa = side(follower_remote, fcfg, follower_port)
        mapping = rt.Mapping(tuple(la.names), tuple(fa.names), lcfg, fcfg)
        lead = rt.LeaderSide(la, timeout)
        lead.start()
        rate = hz or (fa.info.get("control_hz") if follower_remote else
                      fa.config.motion.control_hz) or 50.0
        follow = stack.enter_context(fa.follow(saturate=True))
        who = f"{leader_remote or la.config.name} -> {follower_remote or fa.config.name}"
        typer.echo(f"armctl: teleop {who} at {rate:.0f} Hz; leader timeout "
                   f"{timeout * 1000:.0f} ms; Ctrl-C stops (the follower holds)", err=True)
        s = rt.run(lead, follow, mapping, hz=float(rate), seconds=seconds)
    emit(st, {"cycles": s.cycles, "sent": s.sent, "stale": s.stale, "held": s.held},
         f"teleop: {s.sent} targets sent in {s.cycles} cycles; {s.stale} without a fresh "
         "leader reading (the follower kept its target)")


register_remote_variants(remote_command)
