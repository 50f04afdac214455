"""Arm descriptions: a TOML file in, typed and validated frozen objects out.

The file speaks millimetres and degrees (keys carry their unit: ``length_mm``, ``min_deg``); the
objects speak metres and radians. Loading is strict: an unknown key, a wrong type or an inconsistent
value is refused with the file, the key and what is wrong, because a typo in a joint range on a real
arm is a crash waiting to happen, not something to guess around.

See docs/config-reference.md for the format.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl import bounds
from armctl.bus import BACKENDS, FAMILIES
from armctl.bus.defaults import (
    DEFAULT_BAUDRATE,
    DEFAULT_LATENCY_MS,
    DEFAULT_RETRIES,
    DYNAMIXEL_PROTOCOLS,
    protocol_for,
)
from armctl.bus.models import model_by_name
from armctl.bus.settings import BusSettings
from armctl.choices import KINDS, ON_EXIT, ROLES, ArmKind, OnExit, Role, one_of
from armctl.config.geometry import derived_numbers, fixed_point, load_geometry
from armctl.config.physics import (
    GraspSettings,
    PhysicsSettings,
    WatchSettings,
    check_supply,
    parse_grasp,
    parse_physics,
    parse_watch,
)
from armctl.config.reader import Reader, short
from armctl.errors import ArmError, ConfigError, WorkspaceError
from armctl.fileio import UnreadableFile, read_text
from armctl.numfmt import apart
from armctl.plan.joints import resolution, ticks_at, ticks_per_rad
from armctl.plan.workspace import DEFAULT_LINK_STEP, KeepOut, Points, Workspace, check

if TYPE_CHECKING:
    from armctl.config.geometry import UrdfGeometry
    from armctl.plan.workspace import KeepOut, Workspace

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib



#: the ``[bus]`` section: the bus layer's own settings (every default lives with them)
BusConfig = BusSettings


@dataclass(frozen=True)
class JointConfig:
    name: str
    servo_id: int
    model: str
    zero_ticks: int  # ticks at 0 rad
    direction: int  # +1 or -1
    min_rad: float
    max_rad: float
    role: Role = "planar"
    ticks_per_turn: float | None = None  # None: from the model's table
    max_speed: float | None = None  # rad/s; None: the arm's default
    max_accel: float | None = None  # rad/s^2
    # the servo's own homing-offset register, as calibration wrote it (None: not managed);
    # zero_ticks and the range are in the ticks the servo reports with this offset applied
    homing_offset: int | None = None
    # gripper only: the angles of "open" and "closed"
    open_rad: float | None = None
    closed_rad: float | None = None
    # kept clear of each recorded end stop (min_rad / max_rad): moves stay inside lo_rad..hi_rad
    margin_rad: float = 0.0

    @property
    def lo_rad(self) -> float:
        """The lowest angle a move may command: the recorded stop plus the margin."""
        return self.min_rad + self.margin_rad

    @property
    def hi_rad(self) -> float:
        return self.max_rad - self.margin_rad


@dataclass(frozen=True)
class MotionConfig:
    control_hz: float = 50.0
    max_speed: float = math.radians(90.0)  # rad/s, default per joint
    max_accel: float = math.radians(360.0)  # rad/s^2
    max_step: float = math.radians(5.0)  # rad per control period, a safety net under the limits
    tip_speed: float = 0.10  # m/s, default Cartesian speed
    arrival_tolerance: float = math.radians(2.0)  # rad
    arrival_timeout: float = 2.0  # s after the last step
    # the longest move armctl plans (s): a slip of the finger (--speed 0.001) would otherwise
    # plan, and start, a 30-hour move
    max_move_s: float = 300.0
    on_exit: OnExit = "hold"
    rest_pose: Mapping[str, float] = field(default_factory=dict)  # joint -> rad
    range_margin: float = math.radians(1.0)  # rad kept clear of each recorded end stop
    jog_step_max: float = math.radians(10.0)  # rad: the most one interactive key press moves


@dataclass(frozen=True)
class ArmConfig:
    name: str
    kind: ArmKind
    bus: BusConfig
    segments: tuple[float, ...]  # metres, root to tip, one per planar joint
    joints: tuple[JointConfig, ...]
    motion: MotionConfig
    shoulder_height: float = 0.0  # metres, yaw arms
    needs_calibration: bool = False
    zero_pose: str = ""  # how the zero pose looks, for calibration prompts
    workspace: Workspace | None = None  # floor and keep-outs ([workspace]); None: none given
    path: Path | None = None
    builtin: bool = False
    # [physics] (the physical simulation), [gripper] (grasp force), [watch] (servo health)
    physics: PhysicsSettings = field(default_factory=PhysicsSettings)
    grasp: GraspSettings = field(default_factory=GraspSettings)
    watch: WatchSettings = field(default_factory=WatchSettings)
    # the [teleop] table as written (joint renames, scales, offsets); parsed by armctl.teleop.loop
    teleop: Mapping[str, Any] = field(default_factory=dict)
    # [geometry] urdf = ...: the arm's own description (None: segments_mm describe the chain;
    # then ``segments`` and ``shoulder_height`` are the description's, at its zero pose)
    geometry: UrdfGeometry | None = None

    def joint(self, name: str) -> JointConfig:
        for j in self.joints:
            if j.name == name:
                return j
        raise ConfigError(
            f"no joint named {name!r}",
            path=str(self.path) if self.path else None,
            hint=f"joints are: {', '.join(j.name for j in self.joints)}",
        )

    @property
    def gripper(self) -> JointConfig | None:
        return next((j for j in self.joints if j.role == "gripper"), None)

    def servo_map(self) -> dict[int, str]:
        return {j.servo_id: j.model for j in self.joints}


# ------------------------------------------------------------------------------------- loading


def load(path: str | Path) -> ArmConfig:
    """Read and validate an arm description."""

    p = Path(path).expanduser()
    try:
        text = read_text(p)
    except UnreadableFile as exc:
        if exc.message == "file not found":
            raise ConfigError("config file not found", path=str(p),
                              hint="check the path given to --config") from None
        raise ConfigError(f"cannot use this config: {exc.message}", path=str(p),
                          hint=exc.hint or None) from None
    return loads(text, path=p)


def builtin_demo() -> ArmConfig:
    """The demo arm used when no config is given: a planar 2-link arm on the simulated bus."""
    text = resources.files("armctl").joinpath("data/demo-arm.toml").read_text(encoding="utf-8")
    cfg = loads(text, path=None)
    return _replace(cfg, builtin=True)


def _replace(cfg: ArmConfig, **changes: Any) -> ArmConfig:
    return dataclasses.replace(cfg, **changes)


def loads(text: str, path: Path | None = None) -> ArmConfig:
    spath = str(path) if path else None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", path=spath) from None
    except RecursionError:
        # tomllib parses nested arrays and inline tables recursively
        raise ConfigError("nested too deeply to be an arm description", path=spath,
                          hint="arrays and tables here are one or two levels deep") from None
    root = Reader(data, "", spath)
    try:
        cfg = _parse(root, path)
    except ArmError:
        raise
    return cfg


def _parse(root: Reader, path: Path | None) -> ArmConfig:
    name = root.get("name", str, path.stem if path else "arm")
    kind_text = root.get("kind", str, "planar")
    kind = one_of(kind_text, KINDS)
    if kind is None:
        raise root.err("kind", f"must be {' or '.join(map(repr, KINDS))}, not {kind_text!r}")
    needs_cal = root.get("needs_calibration", bool, False)
    zero_pose = root.get("zero_pose", str, "")
    root.get("description", str, "")

    bus = _parse_bus(root.table("bus"))

    geo = root.table("geometry")
    urdf_ref: tuple[str, str | None, str] | None = None
    seg_mm: list[Any] = []
    shoulder_mm = 0.0
    if "urdf" in geo.data:
        # the arm's own description: segments come from it (armctl.config.geometry)
        for other in ("segments_mm", "shoulder_height_mm"):
            if other in geo.data:
                raise geo.err(other, "the geometry comes from the URDF; remove this key")
        if kind != "yaw":
            raise root.err("kind", "an arm described by a URDF is a 3-D arm: set kind = 'yaw'")
        urdf_ref = (geo.get("urdf", str), geo.get("base_frame", str, None),
                    geo.get("tip_frame", str))
    else:
        for only in ("base_frame", "tip_frame"):
            if only in geo.data:
                raise geo.err(only, "only with [geometry] urdf = \"...\"")
        seg_mm = geo.get("segments_mm", list)
        numeric = all(isinstance(s, (int, float)) and not isinstance(s, bool) for s in seg_mm)
        if not seg_mm or not numeric:
            raise geo.err("segments_mm", "must be a non-empty array of lengths in mm")
        for i, s in enumerate(seg_mm):
            problem = bounds.SEGMENT_MM.problem(s)
            if problem:
                raise geo.err("segments_mm", f"segment {i + 1}: {problem}")
        shoulder_mm = geo.bounded("shoulder_height_mm", bounds.OFFSET_MM, 0.0)
    geo.finish()

    motion, rest_ends = _parse_motion(root.table("motion", default={}))
    physics = parse_physics(root.table("physics", default={}))
    grasp = parse_grasp(root.table("gripper", default={}))
    watch = parse_watch(root.table("watch", default={}))
    workspace = None
    if "workspace" in root.data:
        workspace = _parse_workspace(root.table("workspace"), kind)

    jlist = root.get("joints", list)
    if not jlist:
        raise root.err("joints", "at least one [[joints]] entry is needed")
    joints = tuple(
        _parse_joint(Reader(j, f"joints[{i}]", root.path) if isinstance(j, dict) else None,
                     i, root, bus, motion.range_margin)
        for i, j in enumerate(jlist)
    )
    teleop = root.get("teleop", dict, {})
    root.finish()

    # cross-checks
    names = [j.name for j in joints]
    for n in names:
        if names.count(n) > 1:
            raise root.err("joints", f"joint name {n!r} is used twice")
    ids = [j.servo_id for j in joints]
    for sid in ids:
        if ids.count(sid) > 1:
            raise root.err("joints", f"servo id {sid} is used by two joints")
    roles = [j.role for j in joints]
    planar = roles.count("planar")
    geometry = None
    segments = tuple(s / 1000.0 for s in seg_mm)
    shoulder = shoulder_mm / 1000.0
    if urdf_ref is not None:
        geometry = load_geometry(*urdf_ref, path, joints)
        segments, shoulder = derived_numbers(
            geometry, [j.name for j in joints if j.role == "planar"])
        seg_mm = [s * 1000.0 for s in segments]
    if planar != len(seg_mm):
        raise root.err(
            "geometry.segments_mm",
            f"{len(seg_mm)} segments but {planar} planar joints; they must match",
        )
    if kind == "yaw":
        if roles.count("yaw") != 1 or roles[0] != "yaw":
            raise root.err("joints", "a yaw arm needs exactly one yaw joint, listed first")
    elif "yaw" in roles:
        raise root.err("joints", "a joint has role 'yaw' but kind is 'planar'; set kind = 'yaw'")
    if roles.count("gripper") > 1 or roles.count("roll") > 1:
        raise root.err("joints", "at most one gripper and one roll joint")
    for rname in motion.rest_pose:
        if rname not in names:
            raise root.err("motion.rest_pose_deg", f"unknown joint {rname!r}")
    motion = _resolve_rest(motion, rest_ends, joints, root)
    check_supply(physics, [j.model for j in joints], root.path)  # needs the servo models

    cfg = ArmConfig(
        name=name,
        kind=kind,
        bus=bus,
        segments=segments,
        joints=joints,
        motion=motion,
        shoulder_height=shoulder,
        geometry=geometry,
        needs_calibration=needs_cal,
        physics=physics,
        grasp=grasp,
        watch=watch,
        zero_pose=zero_pose,
        workspace=workspace,
        path=path,
        teleop=teleop,
    )
    if workspace is not None:
        _check_workspace(cfg, root)
    return cfg


def _resolve_rest(motion: MotionConfig, ends: Mapping[str, str],
                  joints: tuple[JointConfig, ...], root: Reader) -> MotionConfig:
    """Rest angles given as "min" / "max" become that end of the joint's usable range (its
    recorded stop less the margin: "folded on its own stops" survives a recalibration that
    moves the stops); every rest angle must be inside the usable range."""

    rest = dict(motion.rest_pose)
    for j in joints:
        end = ends.get(j.name)
        if end is not None:
            rest[j.name] = j.lo_rad if end == "min" else j.hi_rad
        value = rest.get(j.name)
        if value is not None and not j.lo_rad - 1e-9 <= value <= j.hi_rad + 1e-9:
            lo, hi = math.degrees(j.lo_rad), math.degrees(j.hi_rad)
            v = math.degrees(value)

            d = apart(v, (lo, hi))
            raise root.err(
                "motion.rest_pose_deg",
                f"{j.name}: {v:.{d}f} deg is outside the joint's usable range "
                f"{lo:.{d}f}..{hi:.{d}f} deg (its range less the {math.degrees(j.margin_rad):g} "
                "deg margin)",
                hint='use an angle inside it, or "min" / "max" for an end stop',
            )
    return dataclasses.replace(motion, rest_pose=rest)


def _mm_list(t: Reader, key: str, count: int) -> tuple[float, ...]:
    v = t.get(key, list)
    if len(v) != count or any(bounds.OFFSET_MM.problem(x) for x in v):
        raise t.err(key, f"expected {count} numbers of mm ({bounds.OFFSET_MM.describe()}), "
                    f"got {short(v)}")
    return tuple(float(x) / 1000.0 for x in v)


def _parse_workspace(t: Reader, kind: ArmKind) -> Workspace:
    """``[workspace]``: the floor (``z_min_mm`` for a yaw arm, ``y_min_mm`` for a planar one) and
    ``[[workspace.keep_out]]`` boxes and cylinders, in mm in the arm's base frame."""

    dims = 3 if kind == "yaw" else 2
    floor_key, other = ("z_min_mm", "y_min_mm") if dims == 3 else ("y_min_mm", "z_min_mm")
    if other in t.data:
        raise t.err(other, f"a {kind} arm's floor is {floor_key}")
    floor = t.bounded(floor_key, bounds.OFFSET_MM, None)
    step = t.number("link_step_mm", DEFAULT_LINK_STEP * 1000.0)
    if not 1.0 <= step <= 100.0:
        raise t.err("link_step_mm", "must be between 1 and 100 mm")
    boxes = t.get("keep_out", list, [])
    keep = []
    for i, item in enumerate(boxes):
        if not isinstance(item, dict):
            raise t.err(f"keep_out[{i}]", "each [[workspace.keep_out]] entry must be a table")
        keep.append(_parse_keep_out(Reader(item, f"{t.where}.keep_out[{i}]", t.path), i, dims))
    names = [k.name for k in keep]
    for n in names:
        if names.count(n) > 1:
            raise t.err("keep_out", f"keep-out name {n!r} is used twice")
    t.finish()
    return Workspace(
        dims=dims,
        floor=None if floor is None else floor / 1000.0,
        keep_out=tuple(keep),
        link_step=step / 1000.0,
    )


def _parse_keep_out(t: Reader, i: int, dims: int) -> KeepOut:
    name = t.get("name", str, f"keep-out {i + 1}")
    kind = t.get("kind", str)
    if kind == "box":
        lo = _mm_list(t, "min_mm", dims)
        hi = _mm_list(t, "max_mm", dims)
        if not all(a < b for a, b in zip(lo, hi, strict=True)):
            raise t.err("max_mm", "every max_mm must be above its min_mm")
        out = KeepOut(name, "box", lo=lo, hi=hi)
    elif kind == "cylinder":
        c = _mm_list(t, "center_mm", 2) if "center_mm" in t.data else (0.0, 0.0)
        t.used.add("center_mm")
        r = t.bounded("radius_mm", bounds.RADIUS_MM)
        if dims == 3:
            zlo = t.bounded("z_min_mm", bounds.OFFSET_MM)
            zhi = t.bounded("z_max_mm", bounds.OFFSET_MM)
            if not zlo < zhi:
                raise t.err("z_max_mm", "must be above z_min_mm")
            out = KeepOut(name, "cylinder", lo=(zlo / 1000.0,), hi=(zhi / 1000.0,),
                          center=(c[0], c[1]), radius=r / 1000.0)
        else:
            out = KeepOut(name, "cylinder", center=(c[0], c[1]), radius=r / 1000.0)
    else:
        raise t.err("kind", f"unknown keep-out kind {kind!r}", hint="use 'box' or 'cylinder'")
    t.finish()
    return out


def _check_workspace(cfg: ArmConfig, root: Reader) -> None:
    """The shoulder never moves: a workspace that puts it past a limit would refuse every move.
    (The rest pose is checked where the kinematics are built: ``model.build_kinematics``.)"""

    ws = cfg.workspace
    assert ws is not None
    shoulder = np.array([[0.0, 0.0, cfg.shoulder_height]] if ws.dims == 3 else [[0.0, 0.0]])
    label = "the shoulder"
    if cfg.geometry is not None:
        # the first moving joint's frame never moves (it is on its own axis); the base frame
        # itself is not checked: it is where the arm stands, on or under the table, and a floor
        # above it (a margin over the table) is the usual case (config.geometry.fixed_point)
        shoulder, label = fixed_point(cfg.geometry)
    try:
        check(ws, Points(shoulder[None, :, :], (label,) * len(shoulder)), None,
              from_start=False)
    except WorkspaceError as exc:
        raise root.err("workspace", f"{exc.message}; it never moves, so no move could "
                       "leave it") from None


def _parse_bus(t: Reader) -> BusConfig:
    backend = t.get("backend", str)
    if backend not in BACKENDS:
        names = tuple(BACKENDS)
        raise t.err("backend", f"unknown backend {backend!r}", hint=f"use one of {names}")
    family = t.get("family", str, backend if backend != "sim" else ...)
    if family not in FAMILIES:
        raise t.err("family", f"unknown servo family {family!r}", hint=f"use one of {FAMILIES}")
    if backend != "sim" and family != backend:
        raise t.err("family", f"family {family!r} does not match backend {backend!r}")
    port = t.get("port", str, None)
    baud = t.bounded("baudrate", bounds.BAUDRATE, DEFAULT_BAUDRATE)
    protocol = t.get("protocol", (int, float), None)
    if family == "dynamixel":
        protocol = protocol_for(family, protocol)
        if protocol not in DYNAMIXEL_PROTOCOLS:
            raise t.err("protocol", "Dynamixel protocol must be 1.0 or 2.0")
    elif protocol is not None:
        raise t.err("protocol", "Feetech servos have one protocol; remove this key")
    retries = t.bounded("retries", bounds.RETRIES, DEFAULT_RETRIES)
    latency = float(t.bounded("latency_ms", bounds.LATENCY_MS, DEFAULT_LATENCY_MS))
    t.finish()
    return BusSettings(backend, family, port, baud, protocol, retries, latency)


def _parse_motion(t: Reader) -> tuple[MotionConfig, dict[str, str]]:
    d = MotionConfig()
    deg = math.pi / 180.0

    def num(key: str, bound: bounds.Bound, default: float, scale: float = 1.0) -> float:
        v = t.bounded(key, bound, None)
        return default if v is None else float(v) * scale

    on_exit = one_of(t.get("on_exit", str, d.on_exit), ON_EXIT)
    if on_exit is None:
        raise t.err("on_exit", f"must be one of {ON_EXIT}")
    rest = t.get("rest_pose_deg", dict, {})
    for k, v in rest.items():
        if v in ("min", "max"):
            continue  # an end of the joint's usable range, resolved with the joints
        problem = bounds.ANGLE_DEG.problem(v)
        if problem:
            raise t.err("rest_pose_deg", f"{k}: {problem}", hint='or "min" or "max"')
    margin = t.bounded("range_margin_deg", bounds.RANGE_MARGIN_DEG, math.degrees(d.range_margin))
    m = MotionConfig(
        control_hz=num("control_hz", bounds.CONTROL_HZ, d.control_hz),
        max_speed=num("max_speed_deg_s", bounds.JOINT_SPEED_DEG_S, d.max_speed, deg),
        max_accel=num("max_accel_deg_s2", bounds.JOINT_ACCEL_DEG_S2, d.max_accel, deg),
        max_step=num("max_step_deg", bounds.STEP_DEG, d.max_step, deg),
        tip_speed=num("tip_speed_mm_s", bounds.TIP_SPEED_MM_S, d.tip_speed, 1e-3),
        arrival_tolerance=num("arrival_tolerance_deg", bounds.TOLERANCE_DEG,
                              d.arrival_tolerance, deg),
        arrival_timeout=num("arrival_timeout_s", bounds.TIMEOUT_S, d.arrival_timeout),
        max_move_s=num("max_move_s", bounds.MAX_MOVE_S, d.max_move_s),
        on_exit=on_exit,
        # "min" / "max" stay as NaN here until the joints are known (see _resolve_rest)
        rest_pose={k: math.radians(v) if not isinstance(v, str) else math.nan
                   for k, v in rest.items()},
        range_margin=math.radians(margin),
        jog_step_max=num("jog_step_max_deg", bounds.JOG_STEP_DEG, d.jog_step_max, deg),
    )
    if on_exit == "rest-then-limp" and not rest:
        raise t.err("on_exit", "\"rest-then-limp\" needs a rest pose to go to",
                    hint="add rest_pose_deg (e.g. the arm folded on its stops), or use "
                    "on_exit = \"hold\"")
    t.finish()
    return m, {k: v for k, v in rest.items() if isinstance(v, str)}


def _parse_joint(t: Reader | None, i: int, root: Reader, bus: BusConfig,
                 default_margin: float = 0.0) -> JointConfig:
    if t is None:
        raise root.err(f"joints[{i}]", "each [[joints]] entry must be a table")
    name = t.get("name", str)
    if not name or not name.replace("_", "").replace("-", "").isalnum():
        raise t.err("name", f"{name!r}: use letters, digits, '-' and '_'")
    sid = t.get("id", int)
    if bounds.SERVO_ID.problem(sid):
        raise t.err("id", f"servo id {sid} is outside 0..252")
    model_name = t.get("model", str)

    try:
        model = model_by_name(model_name)
    except ArmError as exc:
        raise t.err("model", exc.message, hint=exc.hint) from None
    if model.vendor != bus.family:
        raise t.err("model", f"{model.name} is a {model.vendor} servo but the bus is {bus.family}")
    if bus.protocol is not None and bus.protocol not in model.protocols:
        raise t.err("model", f"{model.name} does not speak protocol {bus.protocol}")
    role_text = t.get("role", str, "planar")
    role = one_of(role_text, ROLES)
    if role is None:
        raise t.err("role", f"unknown role {role_text!r}", hint=f"use one of {ROLES}")

    encoder = resolution(model.name)  # the encoder's range (the resolution may be overridden)
    zero = t.get("zero_ticks", int)
    if not encoder.tick_min <= zero <= encoder.tick_max:
        raise t.err(
            "zero_ticks",
            f"{zero} is outside the servo's {encoder.tick_min}..{encoder.tick_max}",
        )
    direction = t.get("direction", int, 1)
    if direction not in (1, -1):
        raise t.err("direction", "must be 1 or -1")
    tpt = t.bounded("ticks_per_turn", bounds.TICKS_PER_TURN, None)
    lo = t.bounded("min_deg", bounds.ANGLE_DEG)
    hi = t.bounded("max_deg", bounds.ANGLE_DEG)
    if not lo < hi:
        raise t.err("min_deg", f"min_deg ({lo}) must be below max_deg ({hi})")
    res = resolution(model.name, tpt)
    for key, deg in (("min_deg", lo), ("max_deg", hi)):
        ticks = ticks_at(math.radians(deg), float(zero), float(direction),
                         ticks_per_rad(res.ticks_per_turn))
        if not res.tick_min <= round(ticks) <= res.tick_max:
            raise t.err(
                key,
                f"{deg} deg is {round(ticks)} ticks, outside the servo's "
                f"{res.tick_min}..{res.tick_max}",
                hint="check zero_ticks, direction and the range",
            )
    spd = t.bounded("max_speed_deg_s", bounds.JOINT_SPEED_DEG_S, None)
    acc = t.bounded("max_accel_deg_s2", bounds.JOINT_ACCEL_DEG_S2, None)
    homing = t.get("homing_offset", int, None)
    if homing is not None:
        reg = model.registers.get("homing_offset")
        if reg is None:
            raise t.err("homing_offset", f"{model.name} has no homing offset register",
                        hint="remove this key")
        h_lo, h_hi = reg.bounds()
        if not h_lo <= homing <= h_hi:
            raise t.err("homing_offset", f"{homing} is outside the {model.name}'s "
                        f"{h_lo}..{h_hi}")
    # A gripper's open and closed angles are recorded at its stops (calibration, a LeRobot
    # import) and closing on an object stalls it anyway: its margin defaults to 0.
    default = 0.0 if role == "gripper" else math.degrees(default_margin)
    margin = t.bounded("range_margin_deg", bounds.RANGE_MARGIN_DEG, default)
    if 2 * margin >= hi - lo:
        raise t.err("range_margin_deg", f"a {margin:g} deg margin at each end leaves nothing of "
                    f"the range {lo:g}..{hi:g} deg")
    open_deg = t.bounded("open_deg", bounds.ANGLE_DEG, None)
    closed_deg = t.bounded("closed_deg", bounds.ANGLE_DEG, None)
    if role == "gripper":
        if open_deg is None or closed_deg is None:
            raise t.err("open_deg", "a gripper joint needs open_deg and closed_deg")
        for key, v in (("open_deg", open_deg), ("closed_deg", closed_deg)):
            if not lo + margin - 1e-9 <= v <= hi - margin + 1e-9:
                raise t.err(key, f"{v} deg is outside the joint's usable range "
                            f"{lo + margin:g}..{hi - margin:g} (its range less the {margin:g} "
                            "deg margin)")
    elif open_deg is not None or closed_deg is not None:
        raise t.err("open_deg", "only a joint with role = 'gripper' has open/closed angles")
    t.finish()
    return JointConfig(
        name=name,
        servo_id=sid,
        model=model.name,
        zero_ticks=zero,
        direction=direction,
        min_rad=math.radians(lo),
        max_rad=math.radians(hi),
        role=role,
        ticks_per_turn=tpt,
        max_speed=math.radians(spd) if spd is not None else None,
        max_accel=math.radians(acc) if acc is not None else None,
        homing_offset=homing,
        open_rad=math.radians(open_deg) if open_deg is not None else None,
        closed_rad=math.radians(closed_deg) if closed_deg is not None else None,
        margin_rad=math.radians(margin),
    )
