"""The URDF's visuals for the live view: the mesh files found and loaded, every link's frame from
the arm's own forward kinematics.

Why the view's and not the kinematics': a mesh is only drawn. ``armctl.kinematics.urdf`` reads
the ``<visual>`` elements as data (filename as written, origin, scale, colour) and opens no file
but the URDF; here the filenames are resolved on disk and loaded with trimesh (STL, OBJ, and
COLLADA ``.dae`` through pycollada), the maintained loader viser's own URDF support uses. A mesh
file that is missing, unreadable or past the budget is left out, with one line saying which:
the view then draws the chain as it always does, and kinematics never see a mesh at all.

The poses are armctl's: every link on the chain (base_frame .. tip_frame) takes its frame from
the chain the arm plans with (``Chain.link_transforms``), and a link beside it (the SO-101's
moving jaw, driven by the gripper) from that chain's frame moved by the description's own joints,
at the arm's angle for a joint of that name. No second kinematics: the same ``Chain`` code.

Bounded: a mesh file is sized before it is read, the files read add up to at most
``MAX_MESH_BYTES``, and the triangles drawn (each use of a file counted) to at most
``MAX_TRIANGLES``; what would pass either is not loaded, and one line says so.
"""

# lazy imports: trimesh is the optional [view] extra (+547 ms CPU), needed only for a
# URDF's mesh files
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

import math
import re
import urllib.parse
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl.config.geometry import BUILTIN
from armctl.errors import ArmError
from armctl.kinematics import urdf as urdf_mod
from armctl.kinematics.chain import Chain, ChainJoint

if TYPE_CHECKING:
    from armctl.arm.core import Arm
    from armctl.kinematics.urdf import Description, Visual

#: the mesh files read, in bytes, at most (the official SO-101's 13 STL files are 16 MB)
MAX_MESH_BYTES = 128 * 1024 * 1024
#: the triangles drawn, at most, each use of a file counted (the SO-101: about 0.4 million)
MAX_TRIANGLES = 1_500_000
#: a colour for a visual whose URDF gives none
DEFAULT_RGB = (185, 190, 200)
#: how many file names one line lists before "and N more"
NAMES_SHOWN = 4


@dataclass(frozen=True)
class Part:
    """One visual, ready to draw: its link, its pose in the link's frame (``offset``, 4x4), its
    ``scale`` (a mesh's, applied in the visual's own frame), colour and opacity, and either a
    mesh (``vertices`` (V, 3), ``faces`` (F, 3)) or a primitive's dimensions."""

    link: str
    kind: str
    offset: np.ndarray
    color: tuple[int, int, int]
    opacity: float | None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    length: float = 0.0
    source: str = ""  # the file a mesh came from


@dataclass
class Visuals:
    """What the view draws of a URDF besides the chain: ``parts``, the frames that pose them
    (``frames``), and the lines to tell the user once (``notes``)."""

    parts: list[Part] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    frames: LinkFrames | None = None

    @property
    def links(self) -> tuple[str, ...]:
        """The links that have something drawn, in file order."""
        return tuple(dict.fromkeys(p.link for p in self.parts))

    @property
    def triangles(self) -> int:
        return sum(0 if p.faces is None else len(p.faces) for p in self.parts)


class LinkFrames:
    """Every drawn link's frame in the chain's base frame, for the arm's full joint vector.

    A link on the chain is the chain's own frame; a link below one (a jaw) is that frame moved by
    the description's joints down to it; a link above or beside the base (base_frame is not the
    root) is reached from the root, then expressed in the base frame."""

    def __init__(self, chain: Chain, desc: Description, names: tuple[str, ...],
                 chain_names: tuple[str, ...], links: tuple[str, ...]) -> None:
        self.chain = chain
        self._names = names
        self._chain_idx = [names.index(n) for n in chain_names]
        index = {ln: i for i, ln in enumerate(chain.links)}
        # per link: (chain link index or -1 for "from the root", sub-chain, its joint indices)
        self._ways: dict[str, tuple[int, Chain, list[int]]] = {}
        up_from_root: Chain | None = None
        for link in links:
            path: list[ChainJoint] = []
            cur = link
            while cur not in index and cur in desc.joints:
                j = desc.joints[cur]
                path.append(j)
                cur = j.parent
            if cur in index:
                sub = Chain(path[::-1], cur)
                self._ways[link] = (index[cur], sub, self._indices(sub))
                continue
            sub = Chain(path[::-1], cur)  # cur is the root
            if up_from_root is None:
                up_from_root = desc.chain(desc.root, chain.base)
            self._ways[link] = (-1, sub, self._indices(sub))
        self._to_base = up_from_root

    def _indices(self, sub: Chain) -> list[int]:
        """For each moving joint of ``sub``: its index in the arm's joint vector, or -1 (a joint
        the arm does not drive stays at 0)."""
        return [self._names.index(n) if n in self._names else -1 for n in sub.names]

    @staticmethod
    def _angles(q: np.ndarray, idx: list[int]) -> np.ndarray:
        return np.array([q[i] if i >= 0 else 0.0 for i in idx], dtype=float)

    def frames(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """{link: 4x4 frame in the base frame} for the arm's full joint vector ``q``."""
        qq = np.asarray(q, dtype=float)
        on_chain = self.chain.link_transforms(qq[self._chain_idx])[0]
        root_to_base = None
        out: dict[str, np.ndarray] = {}
        for link, (k, sub, idx) in self._ways.items():
            t = sub.tip_transform(self._angles(qq, idx))[0] if sub.joints else np.eye(4)
            if k >= 0:
                out[link] = on_chain[k] @ t
                continue
            if root_to_base is None:
                assert self._to_base is not None
                up = self._to_base
                root_to_base = np.linalg.inv(up.tip_transform(
                    self._angles(qq, self._indices(up)))[0]) if up.joints else np.eye(4)
            out[link] = root_to_base @ t
        return out


def resolve(filename: str, urdf: Path) -> Path:
    """Where a URDF's mesh ``filename`` is on disk: relative to the URDF's folder, absolute,
    ``file://PATH``, or ``package://NAME/REST`` (NAME searched for among the URDF's folder and
    its parents: a folder called NAME, or a folder NAME inside one). ValueError: a form that
    names no local file (``http://``); the path returned may not exist."""
    here = urdf.parent
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        name, _, sub = rest.partition("/")
        if not name or not sub:
            raise ValueError(f"{filename!r}: package://NAME/PATH expected")
        first: Path | None = None
        for folder in (here, *here.parents):
            for cand in ((folder / sub) if folder.name == name else None, folder / name / sub):
                if cand is None:
                    continue
                if cand.is_file():
                    return cand
                first = first or cand
        return first if first is not None else here / name / sub
    if filename.startswith("file://"):
        p = Path(urllib.parse.unquote(urllib.parse.urlparse(filename).path))
        if not str(p) or str(p) == ".":
            raise ValueError(f"{filename!r}: no path")
        return p if p.is_absolute() else here / p
    if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*://", filename):
        raise ValueError(f"{filename!r}: only relative paths, file:// and package:// are read")
    p = Path(filename).expanduser()
    return p if p.is_absolute() else here / p


def _rgb(v: Visual) -> tuple[tuple[int, int, int], float | None]:
    if v.rgba is None:
        return DEFAULT_RGB, None
    r, g, b, a = v.rgba
    rgb = (round(r * 255), round(g * 255), round(b * 255))
    return rgb, (None if a >= 1.0 else max(a, 0.05))


def _names(paths: list[str]) -> str:
    shown = ", ".join(paths[:NAMES_SHOWN])
    more = len(paths) - NAMES_SHOWN
    return shown + (f" and {more} more" if more > 0 else "")


def _load_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float32, faces (F, 3) uint32) of one file; ValueError if unreadable."""
    import trimesh

    try:
        mesh = trimesh.load_mesh(str(path))
    except Exception as exc:  # a third-party parser of any file: any failure is one line
        reason = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise ValueError(reason) from None
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))))
    verts = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))))
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise ValueError("no triangles in it")
    if verts.ndim != 2 or verts.shape[1] != 3 or not np.isfinite(verts).all():
        raise ValueError("its vertices are not finite 3-D points")
    if int(faces.max()) >= len(verts) or int(faces.min()) < 0:
        raise ValueError("a face names a vertex it does not have")
    return verts.astype(np.float32), faces.astype(np.uint32)


def load_visuals(desc: Description, urdf: Path, *, max_bytes: int = MAX_MESH_BYTES,
                 max_triangles: int = MAX_TRIANGLES) -> Visuals:
    """The parts to draw for ``desc`` (read from ``urdf``), and the notes: missing files,
    files that do not parse, files past the budget, visuals the URDF parser skipped; each kind
    one line, whatever the number of files."""
    out = Visuals()
    if desc.visual_notes:
        out.notes.append(f"{len(desc.visual_notes)} <visual> element(s) of {urdf} not drawn: "
                         + "; ".join(desc.visual_notes[:2])
                         + (" ..." if len(desc.visual_notes) > 2 else ""))
    loaded: dict[Path, tuple[np.ndarray, np.ndarray]] = {}
    skipped: set[Path] = set()
    missing: list[str] = []
    unreadable: list[str] = []
    over: list[str] = []
    read_bytes = 0
    triangles = 0
    try:
        import trimesh  # noqa: F401  (viser's own dependency; checked once, not per file)
        have_trimesh = True
    except ImportError:
        have_trimesh = False
    for v in desc.visuals:
        color, opacity = _rgb(v)
        if v.kind != "mesh":
            out.parts.append(Part(v.link, v.kind, v.origin, color, opacity, size=v.size,
                                  radius=v.radius, length=v.length))
            continue
        try:
            path = resolve(v.filename, urdf)
        except ValueError as exc:
            unreadable.append(str(exc))
            continue
        if path in skipped:
            continue  # said once already
        if not have_trimesh:
            if not unreadable or not unreadable[-1].startswith("trimesh"):
                unreadable.append("trimesh is not installed (pip install 'armctl[view]')")
            continue
        if path not in loaded:
            try:
                size = path.stat().st_size
                if not path.is_file():
                    raise FileNotFoundError
            except OSError:
                missing.append(str(path))
                skipped.add(path)
                continue
            if read_bytes + size > max_bytes:
                over.append(str(path))
                skipped.add(path)
                continue
            read_bytes += size  # sized before it is read: the budget holds before parsing
            try:
                loaded[path] = _load_mesh(path)
            except ValueError as exc:
                unreadable.append(f"{path}: {exc}")
                skipped.add(path)
                continue
        verts, faces = loaded[path]
        if triangles + len(faces) > max_triangles:
            over.append(str(path))
            continue
        triangles += len(faces)
        out.parts.append(Part(v.link, "mesh", v.origin, color, opacity, scale=v.scale,
                              vertices=verts, faces=faces, source=str(path)))
    if missing:
        out.notes.append(f"{len(missing)} mesh file(s) of {urdf} not found, their links drawn "
                         f"as the chain only: {_names(missing)}")
    for u in unreadable:
        out.notes.append(f"mesh not drawn, cannot read it: {u}")
    if over:
        out.notes.append(
            f"{len(over)} mesh use(s) not drawn, past the view's budget of "
            f"{max_triangles:,} triangles / {max_bytes // (1024 * 1024)} MB of mesh files: "
            f"{_names(list(dict.fromkeys(over)))}")
    return out


def arm_visuals(arm: Arm, **budget: Any) -> Visuals:
    """The visuals of ``arm``'s URDF, posed by its chain; none for an arm without a URDF.

    The URDF is read again here (the config keeps only the chain); if it can no longer be read,
    that is one note and the chain is drawn as ever."""

    geo = getattr(arm.config, "geometry", None)
    chain = getattr(arm.kinematics, "chain", None)
    if geo is None or not isinstance(chain, Chain):
        return Visuals()
    ref = str(geo.urdf)
    try:
        if ref.startswith(BUILTIN):
            res = resources.files("armctl").joinpath(f"data/{ref[len(BUILTIN):]}")
            desc = urdf_mod.parse(res.read_text(encoding="utf-8"), ref)
            where = Path(str(res))
        else:
            desc = urdf_mod.load(geo.urdf)
            where = Path(geo.urdf)
        out = load_visuals(desc, where, **budget)
        if out.parts:
            out.frames = LinkFrames(chain, desc, tuple(arm.names), tuple(arm.model.chain_names),
                                    out.links)
    except (ArmError, OSError, ValueError) as exc:
        return Visuals(notes=[f"the URDF's visuals are not drawn: {str(exc).splitlines()[0]}"])
    return out


def wxyz(t: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a 4x4 transform's rotation, as viser poses nodes."""
    m = np.asarray(t, dtype=float)[:3, :3]
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = ((m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s)
    arr = np.array(q)
    return arr / np.linalg.norm(arr)


def node_name(k: int, link: str) -> str:
    """A scene node's name for link number ``k`` (a link name may hold any character)."""
    return f"/arm/meshes/{k:02d}_{re.sub(r'[^A-Za-z0-9_-]', '_', link)}"


__all__ = ["DEFAULT_RGB", "MAX_MESH_BYTES", "MAX_TRIANGLES", "LinkFrames", "Part", "Visuals",
           "arm_visuals", "load_visuals", "node_name", "resolve", "wxyz"]
