"""The arm description as a MuJoCo model (MJCF text).

Built from the config alone, so every arm armctl can drive can be simulated: segment lengths
from ``geometry``, each servo's mass and size from its control table's ``[physics]``, links as
light printed-plastic capsules (``LINK_KG_PER_M``), an optional payload at the tip, and each
servo as a position actuator (the gains and force limit are set at run time by the world from
the servo's registers). Joint angles are armctl's own (radians, the config's zero and sign): a
planar arm's joints turn about the vertical (it lies on the table, gravity loads nothing), a yaw
arm's planar joints pitch in the vertical plane (positive raises the tip), roll turns about the
last segment, and the gripper's moving jaw closes onto a fixed jaw, where an object can sit.
An arm described by a URDF is built from its chain instead (``_chain_world``): every joint at
its origin, about its axis, with the URDF's angles, so the physics and the kinematics are one arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from armctl.config.loader import ArmConfig, JointConfig
from armctl.physics.constants import constants_for

LINK_KG_PER_M = 0.15  # a 3-D printed link, ~15 g per 100 mm
LINK_RADIUS = 0.012
JAW_LENGTH = 0.06  # m, pivot to tip
JAW_RADIUS = 0.004
OBJECT_AT = 0.045  # m from the jaw pivot to the object's centre, along the fixed jaw
TIMESTEP = 0.002
GRAVITY = 9.81


@dataclass(frozen=True)
class SceneOptions:
    payload_kg: float = 0.0  # held at the tip
    object_mm: float = 0.0  # diameter of a cylinder between the gripper's jaws (0: none)
    # a fixed box in the world the links collide with: (x, y, z, half x, half y, half z), m
    obstacle: tuple[float, float, float, float, float, float] | None = None


def jaw_angle_at_contact(object_mm: float) -> float:
    """Angle (rad, from closed) at which the moving jaw touches an ``object_mm`` cylinder: the
    geometry the grasp test checks the reported contact against."""
    r = object_mm / 2000.0
    cx, cz = OBJECT_AT, r - JAW_RADIUS  # the object's centre, from the moving jaw's pivot axis
    dist = r + JAW_RADIUS
    alpha = math.atan2(cz, cx)
    return alpha + math.asin(min(1.0, dist / math.hypot(cx, cz)))


def _f(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _servo_geom(j: JointConfig, pos: tuple[float, float, float]) -> str:
    c = constants_for(j.model)
    sx, sy, sz = (v / 2 for v in c.size)
    return (f'<geom name="servo_{j.name}" type="box" size="{_f(sx, sy, sz)}" pos="{_f(*pos)}" '
            f'mass="{c.mass:.6g}" rgba="0.15 0.15 0.15 1"/>')


def _joint(j: JointConfig, axis: tuple[float, float, float], ref: float = 0.0) -> str:
    c = constants_for(j.model)
    # the gearbox's friction: a limp servo creeps under load rather than swinging freely
    friction = 0.03 * c.stall_torque
    return (f'<joint name="{j.name}" type="hinge" axis="{_f(*axis)}" ref="{ref:.6g}" '
            f'range="{j.min_rad!r} {j.max_rad!r}" limited="true" armature="{c.armature:.6g}" '
            f'frictionloss="{friction:.6g}"/>')


def _link(length: float) -> str:
    """A link; it collides with the obstacle (contype 4) and nothing else."""
    mass = LINK_KG_PER_M * length
    return (f'<geom type="capsule" fromto="0 0 0 {length:.6g} 0 0" size="{LINK_RADIUS}" '
            f'mass="{mass:.6g}" contype="4" conaffinity="0" rgba="0.9 0.9 0.85 1"/>')


def _quat(rot: Any) -> tuple[float, float, float, float]:
    """A rotation matrix as MuJoCo's (w, x, y, z) quaternion."""

    m = np.asarray(rot, dtype=float)
    w = math.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2.0
    x = math.copysign(math.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2.0,
                      m[2, 1] - m[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2.0,
                      m[0, 2] - m[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2.0,
                      m[1, 0] - m[0, 1])
    return w, x, y, z


def _x_onto(d: Any) -> tuple[float, float, float, float]:
    """The quaternion turning +x onto the direction ``d``."""

    v = np.asarray(d, dtype=float)
    v = v / np.linalg.norm(v)
    axis = np.cross([1.0, 0.0, 0.0], v)
    s, c = float(np.linalg.norm(axis)), float(v[0])
    if s < 1e-12:
        return (1.0, 0.0, 0.0, 0.0) if c > 0 else (0.0, 0.0, 0.0, 1.0)
    half = math.atan2(s, c) / 2.0
    a = axis / s * math.sin(half)
    return math.cos(half), float(a[0]), float(a[1]), float(a[2])


def _chain_world(cfg: ArmConfig, opts: SceneOptions) -> list[str]:
    """The bodies of a URDF-described arm: one per joint of its chain, at the joint's origin,
    turning about its axis (so MuJoCo's arm and the kinematics are one chain); links are
    capsules from each joint to the next; the gripper (jaws modelled as for a segment arm)
    points from the last joint towards the tip frame."""

    assert cfg.geometry is not None
    chain = cfg.geometry.chain
    joints = chain.joints
    grip = cfg.gripper
    body: list[str] = []
    close: list[str] = []
    last_moving = chain.moving[-1] if chain.n else -1
    for i, j in enumerate(joints):
        o = j.origin
        body.append(f'<body name="link_{j.child}" pos="{_f(*o[:3, 3])}" '
                    f'quat="{_f(*_quat(o[:3, :3]))}">')
        close.append("</body>")
        if j.kind != "fixed":
            jc = cfg.joint(j.name)
            body.append(_joint(jc, j.axis))
            body.append(_servo_geom(jc, (0.0, 0.0, 0.0)))
        if i == last_moving:
            # the tool: from this joint to the tip frame, through the fixed joints after it
            tip = np.eye(4)
            for k in joints[i + 1:]:
                tip = tip @ k.origin
            d = tip[:3, 3]
            length = float(np.linalg.norm(d))
            if length > 1e-6:
                body.append(f'<body name="tool" pos="0 0 0" quat="{_f(*_x_onto(d))}">')
                inner = max(length - JAW_LENGTH, 0.2 * length) if grip is not None else length
                body.append(_link(inner))
                if grip is not None:
                    body.extend(_gripper(grip, inner, opts))
                if opts.payload_kg > 0:
                    body.append(f'<geom name="payload" type="sphere" size="0.015" '
                                f'pos="{length:.6g} 0 0" mass="{opts.payload_kg:.6g}" '
                                'rgba="0.8 0.2 0.2 1"/>')
                body.append("</body>")
            break
        nxt = joints[i + 1].origin[:3, 3] if i + 1 < len(joints) else None
        if nxt is not None and float(np.linalg.norm(nxt)) > 1e-3 and j.kind != "fixed":
            body.append(_link_to(nxt))
    return body + list(reversed(close))


def _link_to(end: Any) -> str:
    """A link from this body's origin to ``end`` (m, in its frame)."""
    length = float(math.hypot(*end))
    return (f'<geom type="capsule" fromto="0 0 0 {_f(*end)}" size="{LINK_RADIUS}" '
            f'mass="{LINK_KG_PER_M * length:.6g}" contype="4" conaffinity="0" '
            'rgba="0.9 0.9 0.85 1"/>')


def build_mjcf(cfg: ArmConfig, options: SceneOptions | None = None) -> str:
    """The MJCF of ``cfg``'s arm (one actuator per joint, named after it)."""
    opts = options or SceneOptions()
    if cfg.geometry is not None:
        return _document(cfg, "\n".join(_chain_world(cfg, opts)), opts)
    planar_axis = (0.0, 0.0, 1.0) if cfg.kind == "planar" else (0.0, -1.0, 0.0)
    chain = [j for j in cfg.joints if j.role == "planar"]
    yaw = next((j for j in cfg.joints if j.role == "yaw"), None)
    roll = next((j for j in cfg.joints if j.role == "roll"), None)
    grip = cfg.gripper
    body: list[str] = []
    close: list[str] = []
    if yaw is not None:
        body.append('<body name="turntable" pos="0 0 0">')
        body.append(_joint(yaw, (0.0, 0.0, 1.0)))
        body.append(_servo_geom(yaw, (0.0, 0.0, 0.02)))
        close.append("</body>")
    height = cfg.shoulder_height if cfg.kind == "yaw" else 0.0
    for k, (j, length) in enumerate(zip(chain, cfg.segments, strict=True)):
        pos = (0.0, 0.0, height) if k == 0 else (cfg.segments[k - 1], 0.0, 0.0)
        body.append(f'<body name="link_{j.name}" pos="{_f(*pos)}">')
        body.append(_joint(j, planar_axis))
        body.append(_servo_geom(j, (0.0, 0.0, 0.0)))
        last = k == len(chain) - 1
        if not last:
            body.append(_link(length))
        else:
            inner = max(length - JAW_LENGTH, 0.2 * length) if grip is not None else length
            body.append(_link(inner if grip is not None else length))
            if roll is not None:
                body.append('<body name="roll" pos="0.02 0 0">')
                body.append(_joint(roll, (1.0, 0.0, 0.0)))
                body.append(_servo_geom(roll, (0.01, 0.0, 0.0)))
                close.append("</body>")
                inner -= 0.02
            if grip is not None:
                body.extend(_gripper(grip, inner, opts))
            if opts.payload_kg > 0:
                off = length - (0.02 if roll is not None else 0.0)
                body.append(f'<geom name="payload" type="sphere" size="0.015" pos="{off:.6g} 0 0" '
                            f'mass="{opts.payload_kg:.6g}" rgba="0.8 0.2 0.2 1"/>')
        close.append("</body>")
    return _document(cfg, "\n".join(body + list(reversed(close))), opts)


def _document(cfg: ArmConfig, world: str, opts: SceneOptions) -> str:
    if opts.obstacle is not None:
        x, y, z, hx, hy, hz = opts.obstacle
        world += (f'\n<geom name="obstacle" type="box" pos="{_f(x, y, z)}" size="{_f(hx, hy, hz)}"'
                  f' contype="0" conaffinity="4" solref="0.004 1" rgba="0.9 0.3 0.1 1"/>')
    actuators = "\n".join(
        f'<general name="{j.name}" joint="{j.name}" gaintype="fixed" biastype="affine" '
        f'gainprm="0" biasprm="0 0 0" forcelimited="true" forcerange="-1 1"/>'
        for j in cfg.joints
    )
    return f"""<mujoco model="{cfg.name}">
<compiler angle="radian" autolimits="true"/>
<option timestep="{TIMESTEP}" gravity="0 0 {-GRAVITY}" integrator="implicitfast">
<flag filterparent="disable"/></option>
<default><geom contype="0" conaffinity="0" density="0"/></default>
<worldbody>
<geom name="base" type="cylinder" size="0.04 0.01" pos="0 0 -0.01" mass="0.5"/>
{world}
</worldbody>
<actuator>
{actuators}
</actuator>
</mujoco>
"""


def _gripper(grip: JointConfig, pivot: float, opts: SceneOptions) -> list[str]:
    """A fixed jaw along the link and a moving jaw hinged at ``pivot``; at the config's closed
    angle the jaws meet, opening turns the moving one up. Only the moving jaw and the object
    collide (contype 2 / conaffinity 2)."""
    assert grip.open_rad is not None and grip.closed_rad is not None
    sign = 1.0 if grip.open_rad > grip.closed_rad else -1.0
    out = [
        _servo_geom(grip, (pivot - 0.02, 0.0, -0.02)),
        f'<geom name="fixed_jaw" type="box" size="{JAW_LENGTH / 2:.6g} 0.01 {JAW_RADIUS:.6g}" '
        f'pos="{pivot + JAW_LENGTH / 2:.6g} 0 {-JAW_RADIUS:.6g}" mass="0.01"/>',
        f'<body name="moving_jaw" pos="{pivot:.6g} 0 {JAW_RADIUS:.6g}">',
        _joint(grip, (0.0, -sign, 0.0), ref=grip.closed_rad),
        f'<geom name="jaw" type="capsule" fromto="0 0 0 {JAW_LENGTH:.6g} 0 0" '
        f'size="{JAW_RADIUS:.6g}" mass="0.01" contype="2" conaffinity="0" '
        f'solref="0.004 1" friction="1 0.005 0.0001"/>',
        "</body>",
    ]
    if opts.object_mm > 0:
        r = opts.object_mm / 2000.0
        out.append(
            f'<geom name="object" type="cylinder" size="{r:.6g} 0.015" '
            f'pos="{pivot + OBJECT_AT:.6g} 0 {r:.6g}" euler="{math.pi / 2:.6g} 0 0" '
            f'contype="0" conaffinity="2" solref="0.004 1" rgba="0.2 0.5 0.9 1"/>'
        )
    return out
