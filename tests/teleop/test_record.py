"""Recordings: the CSV round trip, and replays on the simulated bus checked from the wire."""

from __future__ import annotations

import csv
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.arm.core import Arm
from armctl.clock import VirtualClock
from armctl.errors import ConfigError, JointLimitError
from armctl.record import recorder, replay
from armctl.record import take as record
from tests.support.teleop import follower_goals, so101

NAMES = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")


def write(path: Path, times: np.ndarray, deg: np.ndarray) -> None:
    rec = recorder.Recorder(path, record.columns(NAMES))
    for t, row in zip(times, deg, strict=True):
        rec.add(float(t), row.tolist())
    rec.commit()


def smooth_recording(seconds: float = 3.0, hz: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, seconds, 1.0 / hz)
    deg = np.stack([15 * np.sin(2 * np.pi * t / 3 + k) for k in range(6)], axis=1)
    deg[:, 5] += 40
    return t, deg


@settings(max_examples=40)
@given(st.lists(st.lists(st.floats(-150, 150), min_size=6, max_size=6), min_size=1,
                max_size=30))
def test_round_trip_through_the_file(rows: list[list[float]]) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "take.csv"
        deg = np.array(rows)
        times = np.arange(len(rows)) * 0.02
        write(path, times, deg)
        header = next(csv.reader(path.open()))
        assert header == ["t_s", *(f"{n}_deg" for n in NAMES)]
        rec = record.load(path)
        assert rec.names == NAMES
        assert np.allclose(rec.times, times, atol=1e-4)
        assert np.allclose(np.degrees(rec.angles), deg, atol=6e-4)
        assert [p.name for p in Path(d).iterdir()] == ["take.csv"]  # no temp file left


def test_a_spreadsheet_saved_file_still_loads(tmp_path: Path) -> None:
    p = tmp_path / "excel.csv"
    p.write_bytes(b"\xef\xbb\xbft_s,a_deg\r\n0,1\r\n0.02,2\r\n\r\n")  # BOM, CRLF, blank line
    rec = record.load(p)
    assert rec.names == ("a",) and np.allclose(np.degrees(rec.angles[:, 0]), [1, 2])


def test_recording_where_it_cannot_write_is_one_error() -> None:
    # /proc takes no new file, for root too (the tests may run as root): refused at once
    with pytest.raises(ConfigError, match="cannot record there: No such file"):
        recorder.Recorder(Path("/proc/self/take.csv"), ["a_deg"])


def test_an_aborted_recording_leaves_no_file(tmp_path: Path) -> None:
    rec = recorder.Recorder(tmp_path / "take.csv", record.columns(NAMES))
    rec.add(0.0, [0.0] * 6)
    rec.abort()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("", "empty"),
        ("time,a_deg\n0,1\n", "first column"),
        ("t_s,a_deg\n", "no samples"),
        ("t_s,a_deg\n0,1\n0,2\n", "not later"),
        ("t_s,a_deg\n0,x\n", "not a number"),
        ("t_s,a_deg\n0,nan\n", "finite"),
        ("t_s,a_deg\n0,1,2\n", "values"),
        ("t_s,a\n0,1\n", "JOINT_deg"),
    ],
)
def test_bad_files_are_refused(tmp_path: Path, text: str, words: str) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(ConfigError, match=words):
        record.load(p)


def arm() -> Arm:
    return Arm.from_config(so101(), clock=VirtualClock())


def test_replay_reproduces_the_path(tmp_path: Path) -> None:
    t, deg = smooth_recording()
    write(tmp_path / "take.csv", t, deg)
    rec = record.load(tmp_path / "take.csv")
    with arm() as a:
        rp = replay.plan_replay(a, rec)
        assert not rp.slowed  # within the limits: played at the recorded pace
        a.execute(rp.approach)
        a.bus.sim.clear_trace()
        t0 = a.clock.now()
        a.execute(rp.replay)
        goals = follower_goals(a)
        assert len(goals) >= len(t) - 2
        for tg, q in goals:
            tau = tg - t0
            if tau > t[-1]:
                break
            want = np.array([np.interp(tau, t, deg[:, j]) for j in range(6)])
            assert np.max(np.abs(np.degrees(q) - want)) < 0.3
        assert np.max(np.abs(np.degrees(a.read_vector()) - deg[-1])) < 1.0


def test_a_too_fast_recording_is_slowed_not_sped(tmp_path: Path) -> None:
    t, deg = smooth_recording(seconds=3.0)
    rec = record.Recording(t / 4, NAMES, np.radians(deg))  # four times the pace
    with arm() as a:
        rp = replay.plan_replay(a, rec)
        assert rp.slowed and rp.replay.path.duration > t[-1] / 4
        a.execute(rp.approach)
        a.bus.sim.clear_trace()
        a.execute(rp.replay)
        goals = follower_goals(a)
        dt = a.dt
        for (_, q0), (_, q1) in itertools.pairwise(goals):
            assert np.all(np.abs(q1 - q0) <= a.vmax * dt * 1.001 + a.joints.tick_step())
        # every recorded pose is still visited (the shape is kept, only the timing changes)
        qs = np.degrees(np.array([q for _, q in goals]))
        a0, b0 = qs[:-1], qs[1:]
        seg = b0 - a0
        for row in deg[::5]:
            # distance from the recorded pose to the polyline of the goals on the wire
            u = np.clip(np.sum((row - a0) * seg, axis=1) / np.maximum(
                np.sum(seg * seg, axis=1), 1e-12), 0.0, 1.0)
            d = np.linalg.norm(a0 + u[:, None] * seg - row, axis=1)
            assert d.min() < 0.3


def test_replay_refuses_naming_the_first_bad_sample(tmp_path: Path) -> None:
    t, deg = smooth_recording()
    deg[40, 2] = 120.0  # elbow beyond 97
    deg[60, 0] = 150.0
    with arm() as a:
        rec = record.Recording(t, NAMES, np.radians(deg))
        with pytest.raises(JointLimitError, match=r"sample 41 \(t = 0.800 s\).*elbow_flex"):
            replay.plan_replay(a, rec)
        assert a.bus.sim.goal_writes() == []  # nothing sent


def test_replay_needs_every_joint(tmp_path: Path) -> None:
    p = tmp_path / "take.csv"
    p.write_text("t_s,shoulder_pan_deg\n0,1\n0.1,2\n")
    with arm() as a, pytest.raises(ConfigError, match=r"elbow|shoulder_lift"):
        replay.plan_replay(a, record.load(p))


def test_speed_factor_changes_the_pace(tmp_path: Path) -> None:
    t, deg = smooth_recording()
    rec = record.Recording(t, NAMES, np.radians(deg))
    with arm() as a:
        slow = replay.plan_replay(a, rec, speed=0.5)
        assert slow.replay.path.duration == pytest.approx(2 * t[-1], abs=0.05)
        with pytest.raises(Exception, match="speed"):
            replay.plan_replay(a, rec, speed=0.0)
    assert math.isfinite(slow.recorded_seconds)


def test_replay_refuses_a_sample_outside_the_workspace_naming_it() -> None:
    from armctl.errors import WorkspaceError

    # the hand lowered the arm into the table of an arm with a floor at z = 0
    t = np.arange(0.0, 3.0, 0.02)
    deg = np.zeros((len(t), 6))
    deg[:, 1] = 70 * np.sin(np.pi * t / 3)  # on the SO-101's URDF, positive lowers the arm
    with Arm.from_config(so101("[workspace]\nz_min_mm = 0\n"), clock=VirtualClock()) as a:
        below = [i for i, q in enumerate(np.radians(deg)) if a.tip(q)[2] < -1e-6]
        assert below  # the premise, by FK: some samples put the tip under the floor
        first = below[0]
        rec = record.Recording(t, NAMES, np.radians(deg))
        with pytest.raises(WorkspaceError,
                           match=rf"sample {first + 1} \(t = {t[first]:.3f} s\).*below the floor"):
            replay.plan_replay(a, rec)
        assert a.bus.sim.goal_writes() == []  # nothing sent


def test_a_step_cap_below_the_speed_limit_slows_the_replay_within_it() -> None:
    # max_step_deg 0.5 is below what 60 deg/s allows in a 50 Hz period (1.2 deg): the replay is
    # slowed to keep every step within the cap (it was refused whole, naming the wrong sample)
    t = np.arange(0.0, 3.0, 0.02)
    deg = np.zeros((len(t), 6))
    deg[:, 0] = 40 * np.sin(2 * np.pi * t / 1.5)
    cfg = so101(**{"max_step_deg = 4": "max_step_deg = 0.5"})
    with Arm.from_config(cfg, clock=VirtualClock()) as a:
        rp = replay.plan_replay(a, record.Recording(t, NAMES, np.radians(deg)))
        assert rp.slowed
        a.execute(rp.approach)
        a.bus.sim.clear_trace()
        a.execute(rp.replay)
        goals = follower_goals(a)
        cap = a.config.motion.max_step
        tick = a.joints.tick_step()
        for (_, q0), (_, q1) in itertools.pairwise(goals):
            assert np.all(np.abs(q1 - q0) <= cap + tick)
        assert max(math.degrees(q[0]) for _, q in goals) == pytest.approx(40, abs=0.5)


def test_a_step_above_the_cap_is_refused_naming_the_first_sample_there(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # the net under the re-timing: a step above the cap (here made by hand) is refused,
    # naming the recorded sample it moves to
    t, deg = smooth_recording()
    real = replay.retime

    def jumpy(*args: object, **kwargs: object) -> object:
        ts, out, slowed, knots = real(*args, **kwargs)  # type: ignore[arg-type]
        out = out.copy()
        out[60:, 2] += np.radians(6.0)  # one 6 deg jump of the elbow into sample 61
        return ts, out, slowed, knots

    monkeypatch.setattr(replay, "retime", jumpy)
    with arm() as a:
        rec = record.Recording(t, NAMES, np.radians(deg))
        with pytest.raises(Exception, match=r"sample 61 \(t = 1.200 s\).*elbow_flex.*cap"):
            replay.plan_replay(a, rec)
        assert a.bus.sim.goal_writes() == []


@pytest.mark.parametrize("t_end", [1e12, 1e300])
def test_a_recording_too_long_to_plan_is_refused_not_allocated(t_end: float) -> None:
    from armctl.errors import MotionError

    rec = record.Recording(np.array([0.0, t_end]), NAMES, np.zeros((2, 6)))
    with arm() as a, pytest.raises(MotionError, match=r"the replay would last .* control samples"):
        replay.plan_replay(a, rec)
    assert a.bus.sim.goal_writes() == []
