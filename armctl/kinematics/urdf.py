"""Load a kinematic ``Chain`` from a URDF file: the joints between a base frame and a tip frame.

Parsed with the standard library's XML (``xml.etree.ElementTree``), deliberately: kinematics need
only ``<link>`` names and each ``<joint>``'s type, parent, child, origin, axis and limit, a small,
stable part of the format. The URDF libraries (urdfpy, yourdfpy) pull in trimesh/networkx and
resolve meshes on load, which a description whose meshes are absent (the common case: a config
that keeps only the ``.urdf``) must not need, and they would be a dependency on every install
for a few dozen lines of parsing. Python's expat refuses entity-expansion bombs (expat >= 2.4),
and the file is size-checked before it is read, so a hostile or mistaken file stays bounded.

Every problem is one ``ConfigError`` line naming the file and the element: malformed XML, a
missing or unparsable attribute, an unsupported joint type (``floating``, ``planar``), a tip frame
the base does not reach. Meshes are never opened.

``<visual>`` elements are read too, as data only (a mesh's filename as written, the visual's
origin, the mesh scale, a primitive's size, the material's colour), for the live view to draw:
leniently, since kinematics never need them. A visual this parser cannot read is skipped with a
note in ``Description.visual_notes``, never an error: a description that loads for kinematics
keeps loading whatever its visuals say. Resolving and loading the files is the view's
(``armctl.view.meshes``): kinematics open no file but the URDF.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from armctl.errors import ConfigError, KinematicsError
from armctl.kinematics._common import FloatArray
from armctl.kinematics.chain import Chain, ChainJoint, JointKind, origin_matrix

#: the largest URDF read (bytes): real arm descriptions are tens of kB
MAX_BYTES = 16 * 1024 * 1024

VisualKind = Literal["mesh", "box", "cylinder", "sphere"]


@dataclass(frozen=True)
class Visual:
    """One ``<visual>`` of a link, as data: what to draw, where in the link's frame (``origin``,
    4x4) and in which colour (``rgba`` 0..1, None: the URDF gives none). A mesh keeps its
    ``filename`` exactly as written (relative, ``package://`` or ``file://``) and its ``scale``;
    a box its ``size``, a cylinder its ``radius`` and ``length`` (along the visual's z), a
    sphere its ``radius``."""

    link: str
    kind: VisualKind
    origin: FloatArray
    filename: str = ""
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    length: float = 0.0
    rgba: tuple[float, float, float, float] | None = None


@dataclass(frozen=True)
class Description:
    """A parsed URDF: its robot name, links, joints (by child link) and root link."""

    name: str
    links: tuple[str, ...]
    joints: dict[str, ChainJoint]  # by child link
    root: str
    path: str
    #: every link's ``<visual>`` elements, in file order (only drawn, never used by kinematics)
    visuals: tuple[Visual, ...] = field(default=())
    #: one line per visual that was skipped, and why
    visual_notes: tuple[str, ...] = field(default=())

    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints.values())

    def chain(self, base: str | None = None, tip: str | None = None) -> Chain:
        """The chain from ``base`` (default the root link) to ``tip`` (a link name)."""
        base = self.root if base is None else base
        if base not in self.links:
            raise ConfigError(f"base_frame {base!r} is not a link of the URDF", path=self.path,
                              hint=f"links are: {', '.join(self.links)}")
        if tip is None or tip not in self.links:
            raise ConfigError(f"tip_frame {tip!r} is not a link of the URDF", path=self.path,
                              hint=f"links are: {', '.join(self.links)}")
        path: list[ChainJoint] = []
        link = tip
        while link != base:
            j = self.joints.get(link)
            if j is None:
                raise ConfigError(
                    f"the chain from base_frame {base!r} does not reach tip_frame {tip!r} "
                    f"(link {link!r} has no parent joint on the way)", path=self.path,
                    hint="tip_frame must hang below base_frame in the URDF's tree")
            path.append(j)
            link = j.parent
        try:
            return Chain(path[::-1], base)
        except KinematicsError as exc:  # pragma: no cover - the walk above builds a chain
            raise ConfigError(str(exc), path=self.path) from None


def _floats(el: ET.Element, attr: str, count: int, default: str, where: str, path: str
            ) -> tuple[float, ...]:
    text = el.get(attr, default)
    try:
        vals = tuple(float(v) for v in text.split())
    except ValueError:
        vals = ()
    if len(vals) != count or not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"{where}: {attr}={text!r} must be {count} finite numbers", path=path)
    return vals


def _limit(el: ET.Element | None, attr: str, default: float, where: str, path: str) -> float:
    if el is None or el.get(attr) is None:
        return default
    try:
        v = float(el.get(attr, ""))
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise ConfigError(f"{where}: <limit {attr}={el.get(attr)!r}> must be a finite number",
                          path=path)
    return v


def parse(text: str, path: str = "<urdf>") -> Description:
    """A ``Description`` from URDF text (``path`` names the file in errors)."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ConfigError(f"not well-formed XML: {exc}", path=path,
                          hint="fix the URDF, or point [geometry] urdf at another") from None
    if root.tag != "robot":
        raise ConfigError(f"the root element is <{root.tag}>, not <robot>", path=path)
    links: list[str] = []
    for el in root.findall("link"):
        name = el.get("name")
        if not name:
            raise ConfigError("a <link> has no name", path=path)
        if name in links:
            raise ConfigError(f"<link name={name!r}> is defined twice", path=path)
        links.append(name)
    joints: dict[str, ChainJoint] = {}
    seen: set[str] = set()
    for el in root.findall("joint"):
        jname = el.get("name")
        where = f"<joint name={jname!r}>"
        if not jname:
            raise ConfigError("a <joint> has no name", path=path)
        if jname in seen:
            raise ConfigError(f"{where} is defined twice", path=path)
        seen.add(jname)
        jtype = el.get("type", "")
        parent_el, child_el = el.find("parent"), el.find("child")
        parent = None if parent_el is None else parent_el.get("link")
        child = None if child_el is None else child_el.get("link")
        if not parent or not child:
            raise ConfigError(f"{where} needs <parent link=...> and <child link=...>", path=path)
        for end in (parent, child):
            if end not in links:
                raise ConfigError(f"{where} names link {end!r}, which is not defined", path=path)
        if child in joints:
            raise ConfigError(f"{where}: link {child!r} already has a parent joint "
                              f"({joints[child].name!r}); a URDF is a tree", path=path)
        org = el.find("origin")
        xyz: tuple[float, ...] = (0.0, 0.0, 0.0)
        rpy: tuple[float, ...] = (0.0, 0.0, 0.0)
        if org is not None:
            xyz = _floats(org, "xyz", 3, "0 0 0", f"{where} <origin>", path)
            rpy = _floats(org, "rpy", 3, "0 0 0", f"{where} <origin>", path)
        axis_el = el.find("axis")
        axis = (1.0, 0.0, 0.0)  # URDF's default
        if axis_el is not None:
            axis = _floats(axis_el, "xyz", 3, "1 0 0", f"{where} <axis>", path)  # type: ignore[assignment]
        lim_el = el.find("limit")
        kind: JointKind
        if jtype in ("revolute", "prismatic"):
            kind = jtype  # type: ignore[assignment]
            if lim_el is None:
                raise ConfigError(f"{where}: a {jtype} joint needs a <limit>", path=path)
            lo = _limit(lim_el, "lower", 0.0, where, path)
            hi = _limit(lim_el, "upper", 0.0, where, path)
        elif jtype == "continuous":
            kind, lo, hi = "revolute", -math.inf, math.inf
        elif jtype == "fixed":
            kind, lo, hi = "fixed", -math.inf, math.inf
        else:
            raise ConfigError(f"{where}: joint type {jtype!r} is not one armctl drives",
                              path=path, hint="use revolute, continuous, prismatic or fixed")
        if kind != "fixed" and math.hypot(*axis) < 1e-12:
            raise ConfigError(f"{where}: <axis xyz> is zero", path=path)
        if lo > hi:
            raise ConfigError(f"{where}: <limit lower={lo:g} upper={hi:g}>: lower is above "
                              "upper", path=path)
        try:
            joints[child] = ChainJoint(jname, kind, parent, child, origin_matrix(xyz, rpy),
                                       (axis[0], axis[1], axis[2]), lo, hi)
        except KinematicsError as exc:
            raise ConfigError(str(exc), path=path) from None
    roots = [ln for ln in links if ln not in joints]
    if len(roots) != 1:
        raise ConfigError(f"the URDF has {len(roots)} root links ({', '.join(roots) or 'none'}); "
                          "a robot has one", path=path)
    # a loop would leave no root for some links; check every link reaches the root
    for ln in links:
        hops = 0
        cur = ln
        while cur in joints:
            cur = joints[cur].parent
            hops += 1
            if hops > len(links):
                raise ConfigError(f"link {ln!r} is in a loop of joints", path=path)
    visuals, notes = _visuals(root)
    return Description(root.get("name", ""), tuple(links), joints, roots[0], path,
                       visuals, notes)


def _rgba(el: ET.Element | None) -> tuple[float, float, float, float] | None:
    """A ``<material>``'s ``<color rgba>``, or None (absent, or not four numbers in 0..1)."""
    col = None if el is None else el.find("color")
    if col is None:
        return None
    try:
        vals = tuple(float(v) for v in col.get("rgba", "").split())
    except ValueError:
        return None
    if len(vals) != 4 or not all(0.0 <= v <= 1.0 for v in vals):
        return None
    return (vals[0], vals[1], vals[2], vals[3])


def _vec(el: ET.Element | None, attr: str, where: str, default: str = "0 0 0",
         ok: Callable[[float], bool] = math.isfinite) -> tuple[float, float, float]:
    """Three numbers from ``attr`` (``default`` if absent), each passing ``ok``; else ValueError."""
    text = default if el is None else el.get(attr, default)
    try:
        vals = tuple(float(v) for v in text.split())
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(math.isfinite(v) and ok(v) for v in vals):
        raise ValueError(f"{where} {attr}={text!r} must be 3 numbers")
    return (vals[0], vals[1], vals[2])


def _positive(el: ET.Element, attr: str) -> float:
    try:
        v = float(el.get(attr, ""))
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{attr}={el.get(attr)!r} must be a positive number")
    return v


def _visual(link: str, vis: ET.Element, materials: dict[str, tuple[float, float, float, float]]
            ) -> Visual | None:
    """One ``<visual>`` (None: it draws nothing, e.g. no ``<geometry>``); ValueError: unreadable."""
    org = vis.find("origin")
    xyz = _vec(org, "xyz", "<origin>")
    rpy = _vec(org, "rpy", "<origin>")
    mat = vis.find("material")
    rgba = _rgba(mat)
    if mat is not None and mat.get("name"):
        name = mat.get("name", "")
        if rgba is not None:
            materials.setdefault(name, rgba)  # a named inline colour may be reused later
        else:
            rgba = materials.get(name)
    geo = vis.find("geometry")
    shape = None if geo is None else next(iter(geo), None)
    if shape is None:
        return None
    origin = origin_matrix(xyz, rpy)
    if shape.tag == "mesh":
        filename = shape.get("filename", "").strip()
        if not filename:
            raise ValueError("<mesh> has no filename")
        scale = _vec(shape, "scale", "<mesh>", "1 1 1", lambda v: v != 0.0)
        return Visual(link, "mesh", origin, filename=filename, scale=scale, rgba=rgba)
    if shape.tag == "box":
        size = _vec(shape, "size", "<box>", "", lambda v: v > 0.0)
        return Visual(link, "box", origin, size=size, rgba=rgba)
    if shape.tag == "cylinder":
        return Visual(link, "cylinder", origin, radius=_positive(shape, "radius"),
                      length=_positive(shape, "length"), rgba=rgba)
    if shape.tag == "sphere":
        return Visual(link, "sphere", origin, radius=_positive(shape, "radius"), rgba=rgba)
    raise ValueError(f"<{shape.tag}> is not a URDF geometry armctl draws")


def _visuals(root: ET.Element) -> tuple[tuple[Visual, ...], tuple[str, ...]]:
    """Every link's visuals, and a note for each one skipped (never an error: see the top)."""
    materials: dict[str, tuple[float, float, float, float]] = {}
    for mat in root.findall("material"):
        rgba = _rgba(mat)
        if mat.get("name") and rgba is not None:
            materials[mat.get("name", "")] = rgba
    out: list[Visual] = []
    notes: list[str] = []
    for link in root.findall("link"):
        name = link.get("name", "")
        for k, vis in enumerate(link.findall("visual")):
            try:
                v = _visual(name, vis, materials)
            except ValueError as exc:
                notes.append(f"<link name={name!r}> visual {k + 1}: {exc}")
                continue
            if v is not None:
                out.append(v)
    return tuple(out), tuple(notes)


def load(path: str | Path) -> Description:
    """Read and parse a URDF file; meshes are not opened."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_BYTES:
            raise ConfigError(f"the URDF is {size} bytes, more than {MAX_BYTES} bytes",
                              path=str(p))
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("URDF file not found", path=str(p),
                          hint="[geometry] urdf is relative to the config file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the URDF: {exc}", path=str(p)) from None
    return parse(text, str(p))


__all__ = ["MAX_BYTES", "Description", "Visual", "VisualKind", "load", "parse"]
