"""The live view draws a URDF's visuals (meshes, boxes, cylinders, spheres) posed by the arm's own
chain; a missing or unreadable mesh, or one past the budget, is one line and the chain is drawn as
ever; kinematics never need a mesh.

The URDF is the official SO-101's joint numbers (``tests.kinematics.urdf_support``) with visuals
this file adds, and tiny meshes it writes with trimesh. Where each drawn node ends up is checked
against pinocchio's own reading of the same URDF's visuals (``buildGeomFromUrdf``: its placements,
scales and resolved files), not against armctl's kinematics."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armctl.arm.core import Arm
from armctl.kinematics import urdf
from armctl.view.meshes import DEFAULT_RGB, LinkFrames, load_visuals, resolve, wxyz
from tests.kinematics.urdf_support import MOUNT, SO101_OFFICIAL, urdf_text
from tests.support.view import SO101, needs_viser, place

trimesh = pytest.importorskip("trimesh")
pin = pytest.importorskip("pinocchio")

RGBA = "0.9 0.5 0.1 1"


def _quat_matrix(wxyz_: Any) -> np.ndarray:
    w, x, y, z = (float(v) for v in wxyz_)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _pose(node: Any) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = _quat_matrix(node.wxyz)
    t[:3, 3] = np.asarray(node.position, dtype=float)
    return t


def _visual(geometry: str, xyz: str = "0.01 -0.02 0.03", rpy: str = "0.3 -0.2 1.1",
            material: str = "") -> str:
    return (f'<visual><origin xyz="{xyz}" rpy="{rpy}"/><geometry>{geometry}</geometry>'
            f"{material}</visual>")


def write_arm(tmp: Path, *, missing: bool = False, bad: bool = False) -> Path:
    """The official-numbers SO-101 with visuals on every link, meshes in three forms (relative,
    package://, file://), primitives, a named and an inline material; the config beside it."""
    pkg = tmp / "ws" / "so101_pkg"
    (pkg / "meshes").mkdir(parents=True)
    desc = tmp / "ws" / "so101_pkg" / "urdf"
    desc.mkdir()
    trimesh.creation.box(extents=(20.0, 30.0, 40.0)).export(pkg / "meshes" / "block.stl")
    trimesh.creation.icosphere(subdivisions=1, radius=0.01).export(pkg / "meshes" / "ball.obj")
    (tmp / "abs").mkdir()
    trimesh.creation.cylinder(radius=0.01, height=0.05, sections=8).export(
        tmp / "abs" / "rod.stl")
    vis = {
        "mount": _visual('<box size="0.1 0.1 0.01"/>', "0 0 0.005", "0 0 0"),
        "base": _visual('<mesh filename="../meshes/block.stl" scale="0.001 0.001 0.001"/>',
                        material='<material name="printed"/>'),
        "shoulder": _visual('<mesh filename="package://so101_pkg/meshes/ball.obj"/>',
                            material=f'<material name="orange"><color rgba="{RGBA}"/></material>'),
        "upper_arm": _visual(f'<mesh filename="file://{tmp / "abs" / "rod.stl"}" '
                             'scale="1 2 -1"/>', material='<material name="orange"/>')
        + _visual('<cylinder radius="0.012" length="0.1"/>', "-0.05 0 0", "0 1.5707963 0"),
        "lower_arm": _visual('<mesh filename="../meshes/block.stl" scale="0.002 0.001 0.001"/>'),
        "wrist": _visual('<sphere radius="0.015"/>'),
        "gripper": _visual('<mesh filename="../meshes/block.stl" scale="0.001 0.001 0.001"/>',
                           "0.0 0.0 -0.03", "1 0 0"),
        "moving_jaw_so101_v1": _visual('<mesh filename="package://so101_pkg/meshes/ball.obj" '
                                       'scale="2 2 2"/>', "0 -0.03 0.019", "0 0 0"),
    }
    if missing:
        vis["wrist"] += _visual('<mesh filename="../meshes/gone.stl"/>')
        vis["gripper"] += _visual('<mesh filename="package://so101_pkg/meshes/lost.dae"/>')
    if bad:
        (pkg / "meshes" / "broken.stl").write_text("solid nothing\nthis is not a mesh\n")
        vis["wrist"] += _visual('<mesh filename="../meshes/broken.stl"/>')
    text = urdf_text([MOUNT, *SO101_OFFICIAL], "so101_meshes")
    for link, v in vis.items():
        text = text.replace(f'<link name="{link}"/>', f'<link name="{link}">{v}</link>')
    text = text.replace("<robot name=\"so101_meshes\">", '<robot name="so101_meshes">'
                        '<material name="printed"><color rgba="1.0 0.82 0.12 1.0"/></material>')
    path = desc / "so101.urdf"
    path.write_text(text)
    cfg = desc / "so101.toml"
    cfg.write_text(Path(SO101).read_text().replace('urdf = "armctl:so101.urdf"',
                                                   'urdf = "so101.urdf"'))
    return cfg


class PinVisuals:
    """pinocchio's model and visual geometry of a URDF: each visual's placement in the root
    frame, by (link, k-th visual of that link)."""

    def __init__(self, path: Path, package_dir: Path) -> None:
        self.model = pin.buildModelFromUrdf(str(path))
        self.geom = pin.buildGeomFromUrdf(self.model, str(path), pin.GeometryType.VISUAL,
                                          package_dirs=[str(path.parent), str(package_dir)])
        self.data = self.model.createData()
        self.gdata = pin.GeometryData(self.geom)

    def placements(self, q_by_name: dict[str, float]) -> dict[tuple[str, int], Any]:
        q = pin.neutral(self.model)
        for n, v in q_by_name.items():
            jid = self.model.getJointId(n)
            if jid < self.model.njoints:
                q[self.model.idx_qs[jid]] = v
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.gdata)
        out: dict[tuple[str, int], Any] = {}
        count: dict[str, int] = {}
        for i, g in enumerate(self.geom.geometryObjects):
            link = self.model.frames[g.parentFrame].name
            k = count.get(link, 0)
            count[link] = k + 1
            out[(link, k)] = (np.array(self.gdata.oMg[i].homogeneous), g)
        return out


def _drawn(layer: Any) -> dict[tuple[str, int], tuple[np.ndarray, Any]]:
    """Each drawn part's pose in the base frame (its link node composed with its own), by
    (link, k-th visual of that link)."""
    out: dict[tuple[str, int], tuple[np.ndarray, Any]] = {}
    count: dict[str, int] = {}
    for part, node in zip(layer.visuals.parts, layer.part_nodes, strict=True):
        k = count.get(part.link, 0)
        count[part.link] = k + 1
        out[(part.link, k)] = (_pose(layer.link_nodes[part.link]) @ _pose(node), (part, node))
    return out


@needs_viser
def test_meshes_follow_the_arm_at_the_descriptions_visual_placements(tmp_path: Path,
                                                                      capsys: Any) -> None:
    from armctl.view import start

    cfg = write_arm(tmp_path)
    arm = Arm.from_config(str(cfg), dry_run=True).open()
    session, server = start(arm, port=0)
    try:
        layer = server.meshes
        ref = PinVisuals(cfg.with_name("so101.urdf"), tmp_path / "ws")
        assert set(layer.link_nodes) == {"mount", "base", "shoulder", "upper_arm", "lower_arm",
                                         "wrist", "gripper", "moving_jaw_so101_v1"}
        kinds = sorted(p.kind for p in layer.visuals.parts)
        assert kinds == ["box", "cylinder", "mesh", "mesh", "mesh", "mesh", "mesh", "mesh",
                         "sphere"]
        # a move on the simulated wire (the planner's path, its goals written), then the view
        # reads the servos back, as it does ten times a second
        target = {"shoulder_pan": math.radians(35), "shoulder_lift": math.radians(-40),
                  "elbow_flex": math.radians(50), "wrist_flex": math.radians(-30),
                  "wrist_roll": math.radians(70), "gripper": math.radians(45)}
        assert session.plan_joints(target) is not None
        assert session.move()
        for _ in range(200):
            if not session.moving:
                break
            time.sleep(0.02)
        session.poll_once()
        q = session.snapshot().q
        assert q is not None
        by_name = {n: float(q[i]) for i, n in enumerate(arm.names)}
        for name, want in target.items():  # it went there: the servos were moved
            assert by_name[name] == pytest.approx(want, abs=math.radians(0.2))
        want = ref.placements(by_name)
        # the view draws on its own thread: on a loaded machine the last pose's frames can land
        # after the state read above, so wait (bounded) for the drawing to catch up with it
        deadline = time.monotonic() + 30.0
        while True:
            got = _drawn(layer)
            caught_up = set(got) == set(want) and all(
                np.allclose(pose, want[key][0], atol=1e-6) for key, (pose, _) in got.items())
            if caught_up or time.monotonic() > deadline:
                break
            time.sleep(0.05)
            session.poll_once()
        assert set(got) == set(want)
        for key, (pose, (part, node)) in got.items():
            ref_pose, g = want[key]
            np.testing.assert_allclose(pose, ref_pose, atol=1e-6, err_msg=str(key))
            if part.kind == "mesh":
                np.testing.assert_allclose(node.scale, g.meshScale, rtol=1e-12)
                assert Path(part.source).resolve() == Path(g.meshPath).resolve()
        # the colours: a named top-level material, an inline one reused by name, none
        colour = {k: v[1][0].color for k, v in got.items()}
        assert colour[("base", 0)] == (255, 209, 31)
        assert colour[("shoulder", 0)] == colour[("upper_arm", 0)] == (230, 128, 26)
        assert colour[("lower_arm", 0)] == DEFAULT_RGB  # no material
        assert capsys.readouterr().err == ""  # every file found: nothing to say
    finally:
        server.close()
        session.close()
        arm.close()


@needs_viser
def test_a_stale_pose_greys_the_meshes_as_it_greys_the_chain(tmp_path: Path) -> None:
    import dataclasses

    from armctl.view import start
    from armctl.view.server import STALE

    cfg = write_arm(tmp_path)
    arm = Arm.from_config(str(cfg), dry_run=True).open()
    session, server = start(arm, port=0)
    try:
        own = [p.color for p in server.meshes.visuals.parts]
        assert [tuple(n.color) for n in server.meshes.part_nodes] == own
        live = session.snapshot()
        session.snapshot = lambda: dataclasses.replace(live, stale="no reading for 2 s")
        server.redraw()
        assert all(tuple(n.color) == STALE for n in server.meshes.part_nodes)
        session.snapshot = lambda: live
        server.redraw()
        assert [tuple(n.color) for n in server.meshes.part_nodes] == own
    finally:
        server.close()
        session.close()
        arm.close()


def test_frames_off_the_chain_and_above_its_base_are_the_descriptions(tmp_path: Path) -> None:
    """base_frame below the root (the mount is drawn from above it) and a jaw beside the chain,
    against pinocchio, with the root expressed in the base frame."""
    cfg = write_arm(tmp_path)
    path = cfg.with_name("so101.urdf")
    desc = urdf.load(path)
    chain = desc.chain("base", "gripperframe")
    names = (*chain.names, "gripper")
    frames = LinkFrames(chain, desc, names, chain.names, ("mount", "shoulder", "gripper",
                                                          "moving_jaw_so101_v1"))
    ref = PinVisuals(path, tmp_path / "ws")
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-1.5, 1.5, len(names))
        got = frames.frames(q)
        pin.framesForwardKinematics(ref.model, ref.data, _pin_q(ref, names, q))
        base = ref.data.oMf[ref.model.getFrameId("base", pin.FrameType.BODY)].homogeneous
        for link, t in got.items():
            want = ref.data.oMf[ref.model.getFrameId(link, pin.FrameType.BODY)].homogeneous
            np.testing.assert_allclose(t, np.linalg.inv(base) @ want, atol=1e-9, err_msg=link)


def _pin_q(ref: PinVisuals, names: tuple[str, ...], q: np.ndarray) -> np.ndarray:
    full = pin.neutral(ref.model)
    for n, v in zip(names, q, strict=True):
        full[ref.model.idx_qs[ref.model.getJointId(n)]] = v
    return full


@needs_viser
def test_missing_meshes_are_one_line_once_and_the_chain_is_drawn(tmp_path: Path,
                                                                 capsys: Any) -> None:
    from armctl.view import start

    cfg = write_arm(tmp_path, missing=True)
    arm = Arm.from_config(str(cfg), dry_run=True).open()  # kinematics load without them
    session, server = start(arm, port=0)
    try:
        for deg in (10, 20, 30):  # the arm moves, the view redraws: nothing more is said
            place(arm, {"shoulder_pan": deg})
            session.poll_once()
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        assert "2 mesh file(s)" in err[0] and "not found" in err[0]
        assert "gone.stl" in err[0] and "lost.dae" in err[0]
        # the chain is drawn, and every mesh that is there
        assert len(server.links.points) == len(arm.kinematics.fk(
            np.zeros(arm.kinematics.n), all_joints=True)) - 1
        assert sum(p.kind == "mesh" for p in server.meshes.visuals.parts) == 6
    finally:
        server.close()
        session.close()
        arm.close()


def test_an_unreadable_mesh_is_one_line_naming_it_and_the_rest_drawn(tmp_path: Path) -> None:
    cfg = write_arm(tmp_path, bad=True)
    path = cfg.with_name("so101.urdf")
    out = load_visuals(urdf.load(path), path)
    bad = [n for n in out.notes if "broken.stl" in n]
    assert len(bad) == 1 and "cannot read" in bad[0], out.notes
    assert len(out.notes) == 1
    assert sum(p.kind == "mesh" for p in out.parts) == 6


def test_the_budget_refuses_meshes_past_it_in_one_line(tmp_path: Path) -> None:
    cfg = write_arm(tmp_path)
    path = cfg.with_name("so101.urdf")
    desc = urdf.load(path)
    full = load_visuals(desc, path)
    assert not full.notes
    per_use = [len(p.faces) for p in full.parts if p.faces is not None]
    # room for the first two mesh uses only: the rest are refused, in one line
    cut = load_visuals(desc, path, max_triangles=sum(per_use[:2]))
    assert cut.triangles == sum(per_use[:2])
    assert len(cut.notes) == 1 and "past the view's budget" in cut.notes[0], cut.notes
    assert f"{len(per_use) - 2} mesh use(s)" in cut.notes[0]
    # the bytes read: sized before reading, so a file past the budget is never opened
    small = load_visuals(desc, path, max_bytes=500)
    assert small.triangles == 0 and len(small.notes) == 1
    assert "MB of mesh files" in small.notes[0]
    # primitives cost nothing and are drawn whatever the budget
    assert sorted(p.kind for p in small.parts) == ["box", "cylinder", "sphere"]


def test_collada_and_obj_meshes_load_with_their_triangles(tmp_path: Path) -> None:
    box = trimesh.creation.box(extents=(0.01, 0.02, 0.03))
    box.export(tmp_path / "part.dae")
    box.export(tmp_path / "part.obj")
    text = urdf_text([MOUNT, *SO101_OFFICIAL]).replace(
        '<link name="wrist"/>', '<link name="wrist">' + _visual('<mesh filename="part.dae"/>')
        + _visual('<mesh filename="part.obj"/>') + "</link>")
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    out = load_visuals(urdf.load(path), path)
    assert out.notes == []
    assert [p.source for p in out.parts] == [str(tmp_path / "part.dae"), str(tmp_path / "part.obj")]
    for p in out.parts:
        assert p.faces is not None and p.vertices is not None and len(p.faces) == 12
        np.testing.assert_allclose(np.ptp(p.vertices, axis=0), (0.01, 0.02, 0.03), rtol=1e-6)


def test_kinematics_load_whatever_the_visuals_say(tmp_path: Path) -> None:
    """Missing files, an unreadable visual, an unknown geometry: the description loads, its chain
    is the same as without any visual, and the skipped visuals are notes, not errors."""
    plain = urdf.parse(urdf_text([MOUNT, *SO101_OFFICIAL]), "plain")
    text = urdf_text([MOUNT, *SO101_OFFICIAL]).replace(
        '<link name="wrist"/>',
        '<link name="wrist">' + _visual('<mesh filename="nowhere/x.stl"/>')
        + _visual('<mesh filename="x.stl" scale="1 zero 1"/>')
        + _visual('<capsule radius="1" length="2"/>')
        + '<visual><origin xyz="nan 0 0"/><geometry><sphere radius="1"/></geometry></visual>'
        + "</link>")
    desc = urdf.parse(text, "visuals")
    assert len(desc.visuals) == 1 and desc.visuals[0].filename == "nowhere/x.stl"
    assert len(desc.visual_notes) == 3
    assert all("wrist" in n for n in desc.visual_notes)
    a, b = plain.chain("mount", "gripperframe"), desc.chain("mount", "gripperframe")
    q = np.random.default_rng(0).uniform(-1, 1, (10, a.n))
    np.testing.assert_array_equal(a.link_transforms(q), b.link_transforms(q))


def test_mesh_filenames_resolve_relative_package_and_file(tmp_path: Path) -> None:
    root = tmp_path / "ws" / "src" / "my_arm"
    (root / "urdf").mkdir(parents=True)
    (root / "meshes").mkdir()
    (root / "meshes" / "a.stl").write_text("x")
    u = root / "urdf" / "arm.urdf"
    assert resolve("../meshes/a.stl", u) == root / "urdf" / ".." / "meshes" / "a.stl"
    assert resolve("package://my_arm/meshes/a.stl", u) == root / "meshes" / "a.stl"
    # the package as a folder inside a parent (a workspace's src/)
    other = tmp_path / "ws" / "desc" / "arm.urdf"
    other.parent.mkdir()
    assert resolve("package://my_arm/meshes/a.stl", other) != root / "meshes" / "a.stl"
    (tmp_path / "ws" / "my_arm").symlink_to(root)
    assert resolve("package://my_arm/meshes/a.stl", other).resolve() == (
        root / "meshes" / "a.stl")
    assert resolve(f"file://{root}/meshes/a.stl", u) == root / "meshes" / "a.stl"
    assert resolve("/abs/b.stl", u) == Path("/abs/b.stl")
    with pytest.raises(ValueError, match="only relative paths"):
        resolve("http://example.com/a.stl", u)


def test_a_config_without_urdf_visuals_draws_no_meshes_and_says_nothing() -> None:
    from armctl.view.meshes import arm_visuals

    for config in (None, SO101):  # the demo arm (segments), the shipped SO-101 (no meshes)
        arm = Arm.from_config(config, dry_run=True).open()
        try:
            v = arm_visuals(arm)
            assert v.parts == [] and v.notes == [] and v.frames is None
        finally:
            arm.close()


def test_the_quaternion_is_the_rotation() -> None:
    from armctl.kinematics.chain import rpy_matrix

    rng = np.random.default_rng(5)
    for rpy in [*rng.uniform(-math.pi, math.pi, (200, 3)), (math.pi, 0, 0), (0, math.pi, 0),
                (0, 0, math.pi), (math.pi, math.pi / 2, 0)]:
        t = np.eye(4)
        t[:3, :3] = rpy_matrix(*rpy)
        np.testing.assert_allclose(_quat_matrix(wxyz(t)), t[:3, :3], atol=1e-12)
