"""The URDF's visuals as viser scene nodes, posed live by the arm's own chain.

One frame node per drawn link (``/arm/meshes/NN_link``), its visuals as children at their URDF
origins (a mesh with its scale): a new posture moves only the link frames, a few numbers per
link, while the triangles go to each browser once. What is loaded, and how it is bounded, is
``armctl.view.meshes``; this module only adds and moves nodes.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl.view.meshes import Part, Visuals, arm_visuals, node_name, wxyz

if TYPE_CHECKING:
    from armctl.arm.core import Arm


def _say(line: str) -> None:
    print(f"armctl: view: {line}", file=sys.stderr)


class MeshLayer:
    """The nodes of ``visuals`` in ``scene``; ``pose(q)`` moves them to the arm's posture."""

    #: the colour of every part while the reading drawn is stale (the server's STALE)
    stale_colour: tuple[int, int, int] = (160, 160, 160)

    def __init__(self, scene: Any, visuals: Visuals) -> None:
        self.visuals = visuals
        #: link -> its frame node; the parts' nodes, in ``visuals.parts`` order
        self.link_nodes: dict[str, Any] = {}
        self.part_nodes: list[Any] = []
        self._posed: dict[str, np.ndarray] = {}
        parents = {link: node_name(k, link) for k, link in enumerate(visuals.links)}
        for link, name in parents.items():
            self.link_nodes[link] = scene.add_frame(name, show_axes=False)
        for i, part in enumerate(visuals.parts):
            self.part_nodes.append(_add(scene, f"{parents[part.link]}/{i:03d}", part))

    @classmethod
    def build(cls, scene: Any, arm: Arm, say: Callable[[str], None] = _say,
              **budget: Any) -> MeshLayer:
        """The layer of ``arm``'s URDF visuals (none without a URDF); each note said once."""
        visuals = arm_visuals(arm, **budget)
        for note in visuals.notes:
            say(note)
        return cls(scene, visuals)

    def pose(self, q: np.ndarray) -> None:
        """Every drawn link to its frame at the arm's joint vector ``q`` (only the links that
        moved are sent: a wrist roll moves two frames, not seven)."""
        frames = self.visuals.frames
        if frames is None:
            return
        for link, t in frames.frames(q).items():
            last = self._posed.get(link)
            if last is not None and np.array_equal(last, t):
                continue
            self._posed[link] = t
            node = self.link_nodes[link]
            node.position = np.asarray(t[:3, 3], dtype=float)
            node.wxyz = wxyz(t)

    def set_stale(self, stale: bool) -> None:
        """Every part grey (``colour``) while the pose drawn is not live, as the chain is: a
        mesh in its own colours must not pass for where the arm is now."""
        for part, node in zip(self.visuals.parts, self.part_nodes, strict=True):
            node.color = self.stale_colour if stale else part.color


def _add(scene: Any, name: str, part: Part) -> Any:
    pose = {"position": np.asarray(part.offset[:3, 3], dtype=float), "wxyz": wxyz(part.offset)}
    look = {"color": part.color, "opacity": part.opacity}
    if part.kind == "mesh":
        mirrored = any(s < 0 for s in part.scale)  # a mirrored mesh's faces turn inside out
        return scene.add_mesh_simple(name, part.vertices, part.faces, scale=part.scale,
                                     side="double" if mirrored else "front", **look, **pose)
    if part.kind == "box":
        return scene.add_box(name, dimensions=part.size, **look, **pose)
    if part.kind == "cylinder":  # both URDF's and viser's stand along their local z
        return scene.add_cylinder(name, radius=part.radius, height=part.length, **look, **pose)
    return scene.add_icosphere(name, radius=part.radius, **look, **pose)


__all__ = ["MeshLayer"]
