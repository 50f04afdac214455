"""The kinematic chain and URDF loading: forward kinematics against pinocchio's, on URDFs these
tests write (random chains: offsets, tilted axes, prismatic and fixed joints), and every kind of
bad URDF refused in one line naming the file and the element."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from armctl.errors import ConfigError, UnreachableError
from armctl.kinematics import urdf
from armctl.kinematics.serial import ChainArm
from tests.kinematics.urdf_support import PinFK, random_chain, urdf_text

pytest.importorskip("pinocchio")


@pytest.mark.parametrize("seed", range(12))
def test_fk_of_every_frame_agrees_with_pinocchio_on_random_chains(tmp_path: Path,
                                                                 seed: int) -> None:
    rng = np.random.default_rng(seed)
    joints = random_chain(rng, int(rng.integers(2, 8)))
    p = tmp_path / "chain.urdf"
    p.write_text(urdf_text(joints))
    chain = urdf.load(p).chain(None, "tip")
    kinds = {j.kind for j in chain.joints}
    assert "fixed" in kinds  # the tip joint at least
    ref = PinFK(p)
    lim = np.where(np.isfinite(chain.limits), chain.limits, 3.0 * np.sign(chain.limits))
    qs = rng.uniform(lim[:, 0], lim[:, 1], (40, chain.n))
    ours = chain.link_positions(qs)  # (N, links, 3), batch at once
    for q, frames in zip(qs, ours, strict=True):
        theirs = ref.frames(chain.names, q, chain.links)
        assert np.abs(frames - theirs).max() < 1e-9
    # the tip alone, and the model's frames, are the same numbers
    assert np.abs(chain.tip_positions(qs) - ours[:, -1]).max() < 1e-15
    arm = ChainArm(chain)
    assert np.abs(arm.fk_batch(qs) - ours[:, -1]).max() < 1e-15


def test_the_jacobian_is_the_derivative_of_the_tip(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    p = tmp_path / "chain.urdf"
    p.write_text(urdf_text(random_chain(rng, 6)))
    chain = urdf.load(p).chain(None, "tip")
    q = rng.uniform(-0.05, 0.05, chain.n)
    _, jac, _ = chain.jacobian(q[None, :])
    h = 1e-6
    for k in range(chain.n):
        dq = np.zeros(chain.n)
        dq[k] = h
        num = (chain.tip_positions(q + dq)[0] - chain.tip_positions(q - dq)[0]) / (2 * h)
        assert np.abs(num - jac[0, :, k]).max() < 1e-7


GOOD = urdf_text([
    ("a", "revolute", "base", "l1", (0, 0, 0.1), (0, 0, 0), (0, 0, 1), (-1, 1)),
    ("b", "fixed", "l1", "tip", (0.1, 0, 0), (0, 0, 0), None, None),
])


@pytest.mark.parametrize(("text", "words"), [
    ("<robot><link name='a'>", "not well-formed XML"),
    ("<robo/>", "root element is <robo>"),
    (GOOD.replace('type="revolute"', 'type="floating"'),
     "<joint name='a'>: joint type 'floating' is not one armctl drives"),
    (GOOD.replace('xyz="0.0 0.0 0.1"', 'xyz="0 zero 0.1"'),
     "<joint name='a'> <origin>: xyz='0 zero 0.1' must be 3 finite numbers"),
    (GOOD.replace('<parent link="l1"/>', '<parent link="nowhere"/>'),
     "<joint name='b'> names link 'nowhere', which is not defined"),
    (GOOD.replace(' lower="-1" upper="1"', ' lower="1" upper="-1"'),
     "<joint name='a'>: <limit lower=1 upper=-1>: lower is above upper"),
    (GOOD.replace('<axis xyz="0.0 0.0 1.0"/>', '<axis xyz="0 0 0"/>'),
     "<joint name='a'>: <axis xyz> is zero"),
])
def test_a_bad_urdf_is_one_line_naming_the_file_and_the_element(tmp_path: Path, text: str,
                                                                 words: str) -> None:
    p = tmp_path / "bad.urdf"
    p.write_text(text)
    with pytest.raises(ConfigError) as exc:
        urdf.load(p)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(str(p))
    assert words in msg


def test_a_tip_the_base_does_not_reach_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "two.urdf"
    p.write_text(GOOD)
    d = urdf.load(p)
    with pytest.raises(ConfigError, match="is not a link of the URDF"):
        d.chain(None, "gripperframe")
    with pytest.raises(ConfigError, match="does not reach tip_frame 'base'"):
        d.chain("tip", "base")
    chain = d.chain("l1", "tip")  # a sub-chain: no moving joint
    assert chain.n == 0 and np.allclose(chain.tip_positions(np.zeros((1, 0)))[0], [0.1, 0, 0])


def test_continuous_joints_are_unlimited_revolute_ones(tmp_path: Path) -> None:
    p = tmp_path / "c.urdf"
    p.write_text(GOOD.replace('type="revolute"', 'type="continuous"'))
    ch = urdf.load(p).chain(None, "tip")
    assert ch.joints[0].kind == "revolute" and ch.limits.tolist() == [[-math.inf, math.inf]]


def test_a_missing_or_huge_file_is_refused_without_reading_it(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="URDF file not found"):
        urdf.load(tmp_path / "nothing.urdf")
    big = tmp_path / "big.urdf"
    with big.open("wb") as f:
        f.truncate(urdf.MAX_BYTES + 1)
    with pytest.raises(ConfigError, match="more than"):
        urdf.load(big)


def test_the_single_posture_jacobian_is_the_batch_one(tmp_path: Path) -> None:
    rng = np.random.default_rng(21)
    p = tmp_path / "chain.urdf"
    p.write_text(urdf_text(random_chain(rng, 7)))
    chain = urdf.load(p).chain(None, "tip")
    for q in rng.uniform(-1.0, 1.0, (20, chain.n)):
        tip, jac, _ = chain.jacobian(q[None, :])
        tip1, jac1 = chain.jacobian1(q)
        assert np.abs(tip1 - tip[0]).max() < 1e-15 and np.abs(jac1 - jac[0]).max() < 1e-14


def test_the_shipped_so101_description_agrees_with_pinocchio_on_every_frame() -> None:
    from importlib import resources

    path = resources.files("armctl").joinpath("data/so101.urdf")
    chain = urdf.parse(path.read_text(encoding="utf-8"), str(path)).chain(None, "gripperframe")
    ref = PinFK(Path(str(path)))
    rng = np.random.default_rng(3)
    qs = rng.uniform(chain.limits[:, 0], chain.limits[:, 1], (100, chain.n))
    for q, frames in zip(qs, chain.link_positions(qs), strict=True):
        assert np.abs(frames - ref.frames(chain.names, q, chain.links)).max() < 1e-9


def _six(tmp_path: Path, seed: int) -> tuple[ChainArm, PinFK]:
    """A 6-joint chain with tilted axes, offsets and one prismatic joint: no closed form."""
    rng = np.random.default_rng(seed)
    joints = []
    link = "root"
    for k in range(6):
        kind = "prismatic" if k == 3 else "revolute"
        axis = tuple(rng.normal(size=3))
        lim = (-0.05, 0.05) if kind == "prismatic" else (-2.5, 2.5)
        xyz = tuple(rng.uniform(-0.08, 0.08, 3) + np.array([0.0, 0.0, 0.06]))
        joints.append((f"j{k}", kind, link, f"l{k}", xyz, tuple(rng.uniform(-1, 1, 3)), axis,
                       lim))
        link = f"l{k}"
    joints.append(("tipj", "fixed", link, "tip", (0.05, 0.0, 0.0), (0, 0, 0), None, None))
    p = tmp_path / f"six{seed}.urdf"
    p.write_text(urdf_text(joints))
    return ChainArm(urdf.load(p).chain(None, "tip")), PinFK(p)


@pytest.mark.parametrize("seed", [1, 2])
def test_the_numeric_solver_reaches_every_reachable_target_inside_the_limits(
        tmp_path: Path, seed: int) -> None:
    arm, ref = _six(tmp_path, seed)
    assert arm.structure is None  # no closed form: the numeric solver answers
    rng = np.random.default_rng(seed + 100)
    lim = arm.limits
    for _ in range(40):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        target = ref.frame(arm.names, q, "tip")
        cur = rng.uniform(lim[:, 0], lim[:, 1])  # unrelated: the seeds have to find it
        sol = arm.ik(target, cur)
        assert np.all(sol >= lim[:, 0]) and np.all(sol <= lim[:, 1])
        assert np.linalg.norm(ref.frame(arm.names, sol, "tip") - target) < 1e-9
    # deterministic: the same answer twice
    assert np.array_equal(arm.ik(target, cur), arm.ik(target, cur))
    # a target out of reach is one clear error, not a hang
    with pytest.raises(UnreachableError, match="no posture inside the joint limits"):
        arm.ik([5.0, 0.0, 0.0], cur)


def test_ik_batch_is_ik_per_row_and_flags_the_unreachable(tmp_path: Path) -> None:
    arm, _ = _six(tmp_path, 1)
    rng = np.random.default_rng(4)
    qs = rng.uniform(arm.limits[:, 0], arm.limits[:, 1], (5, arm.n))
    targets = np.concatenate((arm.fk_batch(qs), [[5.0, 0.0, 0.0]]))
    out, ok = arm.ik_batch(targets, qs[0])
    assert ok.tolist() == [True] * 5 + [False] and np.isnan(out[-1]).all()
    assert np.abs(arm.fk_batch(out[:5]) - targets[:5]).max() < 1e-9
