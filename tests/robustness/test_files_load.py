"""Reading recordings (issue 19): a bounded regular file on every path, one short line for any
bad input, numbers in a strict grammar, and replays timed only where the limits need it.

Special files are tried in a subprocess with a time bound and a memory cap (one that reads
``/dev/zero`` must fail the test, not the machine); the rest in-process within a time bound.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import resource
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.arm.core import Arm
from armctl.clock import VirtualClock
from armctl.errors import ConfigError
from armctl.record import replay
from armctl.record import take as record
from tests.support.robust import assert_clean, invoke, time_bound
from tests.support.teleop import demo_text, follower_goals, so101

ROOT = Path(__file__).resolve().parents[2]
NAMES = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")
HEADER = "t_s," + ",".join(f"{n}_deg" for n in NAMES)
GOOD_LEROBOT = {"shoulder": {"id": 1, "drive_mode": 0, "homing_offset": 0, "range_min": 1100,
                             "range_max": 3000},
                "elbow": {"id": 2, "drive_mode": 0, "homing_offset": 0, "range_min": 400,
                          "range_max": 3700}}
#: what an error line may weigh: a sentence, a path, a hint
SHORT = 400


@pytest.fixture(autouse=True)
def _bounded() -> Iterator[None]:
    """Every test here within a time bound: a replay timed into hours fails, never hangs (a
    CLI call inside has its own, shorter bound)."""
    with time_bound(180):
        yield


def calibrated(tmp_path: Path) -> Path:
    p = tmp_path / "arm.toml"
    p.write_text(demo_text())
    return p


def take(tmp_path: Path, text: str, name: str = "take.csv") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


# -- special files, on every path -------------------------------------------------------------

DEVICES = ["/dev/zero", "/dev/urandom", "/dev/full"]


def _paths(tmp_path: Path, target: Path) -> dict[str, list[str]]:
    """Each command that reads a file the user names, reading ``target``."""
    cfg = calibrated(tmp_path)
    return {
        "replay": ["--config", str(cfg), "replay", str(target)],
        "export": ["export-lerobot", str(target), str(tmp_path / "dataset")],
        "config": ["--config", str(target), "pose"],
        "calibration-import": ["--config", str(cfg), "calibrate", "--import-lerobot",
                               str(target), "--yes", "--output", str(tmp_path / "out.toml")],
    }


def _capped() -> None:
    # a reader that never stops fails on this cap (a MemoryError), not the machine
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, resource.getrlimit(resource.RLIMIT_AS)[1]))


def run_capped(args: list[str], timeout: float = 60) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONDONTWRITEBYTECODE": "1",
           "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "armctl", *args], capture_output=True,
                          text=True, timeout=timeout, env=env, preexec_fn=_capped)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("path", ["replay", "export", "config", "calibration-import"])
def test_a_symlink_to_a_device_is_refused_on_every_path(tmp_path: Path, path: str,
                                                        device: str) -> None:
    link = tmp_path / "take.csv"
    link.symlink_to(device)
    res = run_capped(_paths(tmp_path, link)[path])
    assert "Traceback" not in res.stderr, res.stderr[-2000:]
    assert res.returncode in (3, 7), (res.returncode, res.stderr[-2000:])
    line = res.stderr.strip().splitlines()[-1]
    assert line.startswith("armctl: error:") and "character device" in line, line
    assert len(line) < SHORT
    assert not (tmp_path / "dataset").exists() and not (tmp_path / "out.toml").exists()


@pytest.mark.parametrize("path", ["replay", "export", "config", "calibration-import"])
def test_a_fifo_is_refused_on_every_path_without_blocking(tmp_path: Path, path: str) -> None:
    fifo = tmp_path / "take.csv"
    os.mkfifo(fifo)
    line = assert_clean(invoke(*_paths(tmp_path, fifo)[path], timeout=30))
    assert "FIFO" in line and len(line) < SHORT, line


@pytest.mark.parametrize("path", ["replay", "export"])
def test_a_recording_larger_than_the_limit_is_refused_unread(tmp_path: Path, path: str) -> None:
    big = tmp_path / "take.csv"
    with big.open("wb") as fh:
        fh.write((HEADER + "\n").encode())
        fh.truncate(record.FILE_LIMIT + 1)  # sparse: no disk used
    line = assert_clean(invoke(*_paths(tmp_path, big)[path], timeout=30), code=3)
    assert "larger than" in line and len(line) < SHORT, line


# -- CSV that the csv module refuses, and huge lines -----------------------------------------


BAD_CSV = {
    "field-over-128k": HEADER + "\n0," + "1" * 200_000 + ",0,0,0,0,0\n",
    "quoted-field-over-128k": HEADER + '\n0,"' + "1\n" * 70_000 + '",0,0,0,0,0\n',
    "million-column-header": "t_s," + ",".join(f"j{i}_deg" for i in range(1_000_000)) + "\n",
    "wide-header": "t_s," + ",".join(f"j{i}_deg" for i in range(1000)) + "\n0" + ",1" * 1000,
    "long-column-name": "t_s," + "x" * 5000 + "\n0,1\n",
    "wide-row": HEADER + "\n0" + ",1" * 20_000 + "\n",
    "million-columns-with-a-row": "t_s," + ",".join(f"j{i}_deg" for i in range(1_000_000))
    + "\n0" + ",1" * 1_000_000 + "\n",
}


@pytest.mark.parametrize("path", ["replay", "export"])
@pytest.mark.parametrize("case", list(BAD_CSV))
def test_bad_csv_is_one_short_line_exit_3(tmp_path: Path, path: str, case: str) -> None:
    f = take(tmp_path, BAD_CSV[case])
    res = invoke(*_paths(tmp_path, f)[path], timeout=60)
    line = assert_clean(res, code=3)
    assert len(line) < SHORT and len(res.stderr) < 2 * SHORT, line[:1000]


def test_a_recording_of_another_arm_names_a_few_of_its_joints(tmp_path: Path) -> None:
    # the hint listed every column name: a megabyte for a wide enough header
    f = take(tmp_path, "t_s," + ",".join(f"{'j' * 30}{i}_deg" for i in range(200))
             + "\n0" + ",1" * 200 + "\n0.1" + ",2" * 200 + "\n")
    line = assert_clean(invoke(*_paths(tmp_path, f)["replay"]), code=3)
    assert "shoulder_pan" in line and "(200 in all)" in line and len(line) < SHORT, line


def test_huge_numbers_are_not_echoed_in_full(tmp_path: Path) -> None:
    cfg = calibrated(tmp_path)
    rows = [HEADER, "0,0,0,0,0,0,10", "0.5,1e308,0,0,0,0,10", "1e308,0,0,0,0,0,10",
            "1,0,0,0,0,0,10"]
    line = assert_clean(invoke("--config", str(cfg), "replay", str(take(tmp_path,
                                                                        "\n".join(rows)))))
    assert not re.search(r"\d{20}", line) and len(line) < SHORT, line
    assert "not later" in line  # t = 1e308 then 1
    rows = [HEADER, "0,0,0,0,0,0,10", "0.5,1e300,0,0,0,0,10"]
    line = assert_clean(invoke("--config", str(cfg), "replay", str(take(tmp_path,
                                                                        "\n".join(rows)))),
                        code=4)
    assert "shoulder_pan" in line and "1e+300" in line and not re.search(r"\d{20}", line)


# -- numbers ---------------------------------------------------------------------------------

NOT_NUMBERS = ["0.04_00", "1_000", "\u0661\u0662", "\u0660\u066b\u0665", "\uff11",
               "0x10", "1,5", "1.2.3", "e5", "--1", "½", "1e", "", " "]


@pytest.mark.parametrize("value", NOT_NUMBERS)
def test_a_value_outside_the_decimal_grammar_is_refused(tmp_path: Path, value: str) -> None:
    p = take(tmp_path, f't_s,a_deg\n0,1\n0.1,"{value}"\n')
    with pytest.raises(ConfigError, match="sample 2 has a value that is not a number") as exc:
        record.load(p)
    assert len(str(exc.value)) < SHORT


@pytest.mark.parametrize(("value", "want"), [("1e5", 1e5), (" 2 ", 2.0), ("+.5", 0.5),
                                             ("5.", 5.0), ("-3E-2", -0.03), ("007", 7.0)])
def test_plain_decimals_are_read(tmp_path: Path, value: str, want: float) -> None:
    rec = record.load(take(tmp_path, f"t_s,a_deg\n0,1\n0.1,{value}\n"))
    assert math.degrees(rec.angles[1, 0]) == pytest.approx(want)


@pytest.mark.parametrize("value", ["nan", "inf", "-Infinity", "1e999"])
def test_a_value_that_is_not_finite_is_refused_as_such(tmp_path: Path, value: str) -> None:
    with pytest.raises(ConfigError, match="not a finite number"):
        record.load(take(tmp_path, f"t_s,a_deg\n0,1\n0.1,{value}\n"))


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet="0123456789.eE+-_ \u0661\u066b\uff11xn", min_size=1, max_size=8))
def test_the_grammar_is_float_restricted_to_ascii_digits(value: str) -> None:
    # the reference, said differently from the code: what float() reads, made only of ASCII
    # digits, sign, point, exponent and blanks, and finite
    try:
        ref: float | None = float(value)
    except ValueError:
        ref = None
    ok = ref is not None and math.isfinite(ref) and set(value) <= set("0123456789.eE+- ")
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "t.csv"
        p.write_text(f't_s,a_deg\n0,1\n0.1,"{value}"\n', encoding="utf-8")
        try:
            got: float | None = math.degrees(float(record.load(p).angles[1, 0]))
        except ConfigError:
            got = None
    assert (got is not None) == ok, (value, got)
    if ok:
        assert ref is not None and got == pytest.approx(ref)


# -- replay timing ---------------------------------------------------------------------------


def arm() -> Arm:
    return Arm.from_config(so101(), clock=VirtualClock())


def step_take() -> tuple[np.ndarray, np.ndarray]:
    """2 s at 50 Hz, still but for one 60 deg step of the shoulder between two samples."""
    t = np.arange(0.0, 2.0, 0.02)
    deg = np.zeros((len(t), 6))
    deg[:, 5] = 20
    deg[len(t) // 2:, 0] = 60
    return t, deg


def assert_within_limits(a: Arm) -> None:
    """The goals on the wire: speed and acceleration by finite differences, within the
    joints' limits (a tick of rounding allowed)."""
    goals = follower_goals(a)
    q = np.array([g for _, g in goals])
    tick = a.joints.tick_step()
    dt = a.dt
    assert np.all(np.abs(np.diff(q, axis=0)) <= a.vmax * dt * 1.001 + tick)
    assert np.all(np.abs(np.diff(q, 2, axis=0)) <= a.amax * dt * dt * 1.001 + 2 * tick)


@pytest.mark.parametrize("speed", [1.0, 10.0])
def test_one_step_is_slowed_not_the_whole_take(speed: float) -> None:
    t, deg = step_take()
    with arm() as a:
        rp = replay.plan_replay(a, record.Recording(t, NAMES, np.radians(deg)), speed=speed)
        # the fastest 60 deg move within 60 deg/s and 240 deg/s^2 takes 1.25 s; the step may
        # cost twice that, the rest of the take keeps its pace (it was 40 s, 23 s at --speed 10)
        fastest = 1.25
        assert rp.slowed
        assert rp.replay.path.duration < t[-1] / speed + 2 * fastest
        a.execute(rp.approach)
        a.bus.sim.clear_trace()
        a.execute(rp.replay)
        assert_within_limits(a)
        final = np.degrees(a.read_vector())
        assert final[0] == pytest.approx(60, abs=0.5)


def test_a_recording_denser_than_the_control_rate_replays_at_its_own_pace() -> None:
    # 50,651 samples 10 us apart with encoder-like noise: each jiggle was stretched to the
    # speed limit, 2360 s of replay for a half-second take
    n = 50_651
    t = np.arange(n) * 1e-5
    rng = np.random.default_rng(1)
    deg = np.zeros((n, 6))
    deg[:, 5] = 20
    deg[:, 0] = np.linspace(0, 30, n) + rng.normal(0, 0.05, n)
    with arm() as a:
        rp = replay.plan_replay(a, record.Recording(t, NAMES, np.radians(deg)))
        # 30 deg at 60 deg/s is 0.5 s and the ramps: a few seconds at most
        assert rp.replay.path.duration < 5.0
        assert rp.replay.path.steps < 300
        a.execute(rp.approach)
        a.bus.sim.clear_trace()
        a.execute(rp.replay)
        assert_within_limits(a)
        assert np.degrees(a.read_vector())[0] == pytest.approx(30, abs=0.5)


def test_the_dense_take_through_the_cli_ends_in_time(tmp_path: Path) -> None:
    n = 50_651
    t = np.arange(n) * 1e-5
    q = np.linspace(0, 30, n)
    lines = [HEADER] + [f"{ti:.5f},{qi:.3f},0,0,0,0,20" for ti, qi in zip(t, q, strict=True)]
    f = take(tmp_path, "\n".join(lines) + "\n")
    cfg = calibrated(tmp_path)
    res = run_capped(["--json", "--config", str(cfg), "--dry-run", "replay", str(f)],
                     timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    data = json.loads(res.stdout.strip().splitlines()[-1])
    assert data["replay_s"] < 5.0 and data["arrived"]


def test_a_smooth_take_within_the_limits_keeps_its_pace_exactly() -> None:
    t = np.arange(0.0, 3.0, 0.02)
    deg = np.stack([15 * np.sin(2 * np.pi * t / 3 + k) for k in range(6)], axis=1)
    deg[:, 5] += 40
    with arm() as a:
        rp = replay.plan_replay(a, record.Recording(t, NAMES, np.radians(deg)))
        assert not rp.slowed
        assert rp.replay.path.duration == pytest.approx(t[-1], abs=a.dt)
        # every recorded sample is on the path, at its own time (the cubic passes the knots)
        got = np.array([np.interp(t, rp.replay.path.times, rp.replay.path.angles[:, j])
                        for j in range(6)]).T
        assert np.max(np.abs(np.degrees(got) - deg)) < 0.05


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-90, 90), min_size=3, max_size=12),
       st.floats(0.005, 0.2))
def test_any_take_replays_within_the_limits_and_its_samples_bounds(
    poses: list[float], h: float
) -> None:
    # the monotone cubic never leaves the span of two neighbouring samples (each checked
    # against the ranges), and the sampled path keeps every joint within speed and acceleration
    t = np.arange(len(poses)) * h
    deg = np.zeros((len(poses), 6))
    deg[:, 5] = 20
    deg[:, 1] = poses
    with arm() as a:
        rp = replay.plan_replay(a, record.Recording(t, NAMES, np.radians(deg)))
        path = np.degrees(rp.replay.path.angles[:, 1])
        assert path.min() >= min(poses) - 1e-6 and path.max() <= max(poses) + 1e-6
        over = replay.motion.overshoot(rp.replay.path.times, rp.replay.path.angles,
                                       a.vmax, a.amax)
        assert float(over.max()) <= 1.0 + 1e-6


def test_pchip_passes_its_knots_and_never_overshoots() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        t = np.cumsum(rng.uniform(0.01, 1.0, 8))
        q = rng.normal(0, 1, (8, 2))
        d = replay.pchip_slopes(t, q)
        ts = np.linspace(t[0], t[-1], 400)
        out = replay.hermite(t, q, d, ts)
        assert np.allclose(replay.hermite(t, q, d, t), q)
        for (a, b), j in itertools.product(itertools.pairwise(range(8)), range(2)):
            inside = (ts >= t[a]) & (ts <= t[b])
            lo, hi = sorted((q[a, j], q[b, j]))
            assert np.all(out[inside, j] >= lo - 1e-9) and np.all(out[inside, j] <= hi + 1e-9)
