"""URDFs the kinematics tests write themselves, and pinocchio's forward kinematics of them.

The official SO-101 numbers below are TheRobotStudio/SO-ARM100,
Simulation/SO101/so101_new_calib.urdf at commit 0c8e2892f2196d97376ee2a4c0844d4b08e137b1: each
joint's origin (xyz, rpy), axis and limits, exactly as written there (1.5708 and 3.14159
included). The test adds one fixed root frame of its own, "mount" (on the pan axis, x forward),
computed here from the same numbers, not taken from armctl's description.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

# name, type, parent, child, xyz, rpy, axis, (lower, upper)
SO101_OFFICIAL: list[tuple[Any, ...]] = [
    ("shoulder_pan", "revolute", "base", "shoulder", (0.0207909, -0.0230745, 0.0948817),
     (-3.14159, 6.03684e-16, 1.5708), (0, 0, 1), (-1.91986, 1.91986)),
    ("shoulder_lift", "revolute", "shoulder", "upper_arm", (-0.0303992, -0.0182778, -0.0542),
     (-1.5708, -1.5708, 0), (0, 0, 1), (-1.74533, 1.74533)),
    ("elbow_flex", "revolute", "upper_arm", "lower_arm", (-0.11257, -0.028, 2.46331e-16),
     (-1.22818e-15, 5.75928e-16, 1.5708), (0, 0, 1), (-1.69, 1.69)),
    ("wrist_flex", "revolute", "lower_arm", "wrist", (-0.1349, 0.0052, 1.65232e-16),
     (3.2474e-15, 2.86219e-15, -1.5708), (0, 0, 1), (-1.65806, 1.65806)),
    ("wrist_roll", "revolute", "wrist", "gripper", (0, -0.0611, 0.0181),
     (1.5708, -9.38083e-08, 3.14159), (0, 0, 1), (-2.74385, 2.84121)),
    ("gripperframe_frame", "fixed", "gripper", "gripperframe",
     (-0.0079, -0.000218121, -0.0981274), (1.5708, 1.22465e-16, 1.5708), None, None),
    ("gripper", "revolute", "gripper", "moving_jaw_so101_v1", (0.0202, 0.0188, -0.0234),
     (1.5708, -5.14108e-17, -1.38655e-14), (0, 0, 1), (-0.174533, 1.74533)),
]
# the pan axis in the official base frame, and the base's -y (where the arm reaches at pan 0)
# turned onto x: the "mount" frame, z = 0 of the base link
MOUNT = ("mount_base", "fixed", "mount", "base", (-0.0230745, -0.0207909, 0.0),
         (0.0, 0.0, math.pi / 2), None, None)


def urdf_text(joints: list[tuple[Any, ...]], name: str = "test") -> str:
    links = []
    for j in joints:
        for ln in (j[2], j[3]):
            if ln not in links:
                links.append(ln)
    out = [f'<?xml version="1.0"?>\n<robot name="{name}">']
    out += [f'  <link name="{ln}"/>' for ln in links]
    for jn, kind, parent, child, xyz, rpy, axis, lim in joints:
        out.append(f'  <joint name="{jn}" type="{kind}">')
        out.append(f'    <origin xyz="{" ".join(repr(float(v)) for v in xyz)}" '
                   f'rpy="{" ".join(repr(float(v)) for v in rpy)}"/>')
        out.append(f'    <parent link="{parent}"/><child link="{child}"/>')
        if axis is not None:
            out.append(f'    <axis xyz="{" ".join(repr(float(v)) for v in axis)}"/>')
        if lim is not None:
            out.append(f'    <limit effort="10" velocity="10" lower="{lim[0]!r}" '
                       f'upper="{lim[1]!r}"/>')
        out.append("  </joint>")
    out.append("</robot>\n")
    return "\n".join(out)


def write_official(tmp: Path, mount: bool = True) -> Path:
    p = tmp / "so101_official_numbers.urdf"
    p.write_text(urdf_text(([MOUNT] if mount else []) + SO101_OFFICIAL, "so101_official"))
    return p


class PinFK:
    """pinocchio's forward kinematics of a URDF file: every link frame by name."""

    def __init__(self, path: Path) -> None:
        import pinocchio as pin

        self.pin = pin
        self.model = pin.buildModelFromUrdf(str(path))
        self.data = self.model.createData()

    def q_of(self, names: tuple[str, ...] | list[str], q: Any) -> np.ndarray:
        full = np.zeros(self.model.nq)
        for n, v in zip(names, np.asarray(q, dtype=float), strict=True):
            jid = self.model.getJointId(n)
            full[self.model.idx_qs[jid]] = v
        return full

    def frame(self, names: tuple[str, ...] | list[str], q: Any, link: str) -> np.ndarray:
        self.pin.framesForwardKinematics(self.model, self.data, self.q_of(names, q))
        return np.array(self.data.oMf[self._fid(link)].translation)

    def _fid(self, link: str) -> int:
        """A link's frame (a joint may share its name: the SO-101's "gripper")."""
        return int(self.model.getFrameId(link, self.pin.FrameType.BODY))

    def frames(self, names: tuple[str, ...] | list[str], q: Any,
               links: tuple[str, ...]) -> np.ndarray:
        self.pin.framesForwardKinematics(self.model, self.data, self.q_of(names, q))
        return np.array([self.data.oMf[self._fid(ln)].translation for ln in links])


def random_chain(rng: np.random.Generator, n_moving: int) -> list[tuple[Any, ...]]:
    """A random serial chain: offsets, tilted axes, prismatic and fixed joints, a fixed tip."""
    joints: list[tuple[Any, ...]] = []
    link = "root"
    k = 0
    while sum(1 for j in joints if j[1] != "fixed") < n_moving:
        r = rng.random()
        kind = "fixed" if r < 0.2 else "prismatic" if r < 0.4 else "revolute"
        child = f"l{k}"
        xyz = tuple(rng.uniform(-0.15, 0.15, 3))
        rpy = tuple(rng.uniform(-math.pi, math.pi, 3))
        axis = tuple(rng.normal(size=3)) if kind != "fixed" else None
        lim = None
        if kind == "revolute":
            lim = (-float(rng.uniform(0.5, 3.0)), float(rng.uniform(0.5, 3.0)))
        elif kind == "prismatic":
            lim = (-0.1, 0.1)
        joints.append((f"j{k}", kind, link, child, xyz, rpy, axis, lim))
        link = child
        k += 1
    joints.append(("tip_joint", "fixed", link, "tip", tuple(rng.uniform(-0.1, 0.1, 3)),
                   tuple(rng.uniform(-1, 1, 3)), None, None))
    return joints
