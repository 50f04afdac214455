"""``armctl record DATASET_DIR``: teleop between two emulated SO-101s (the dry run) with a
simulated camera, read back by the independent v3.0 reader (``tests/record/v30.py``); append,
re-record, next and stop keys, Ctrl-C mid-episode, a camera that stops, bad input. And the
session on its own, fed known ticks, against LeRobot's formulas."""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from armctl.config import loader as config
from armctl.record import camera as cam
from armctl.record import session as sess
from armctl.record.camera_episode import Camera
from armctl.record.dataset import DatasetWriter, VideoSpec
from armctl.record.lerobot import spec_for
from armctl.record.units import unit_map
from tests.record.lerobot_formulas import lr_normalize
from tests.record.v30 import check
from tests.support.calibration import ROOT

pytest.importorskip("pyarrow", reason="needs the lerobot extra: pip install -e '.[lerobot]'")
pytest.importorskip("av", reason="needs the lerobot extra: pip install -e '.[lerobot]'")

runner = CliRunner()
REPO = Path(__file__).resolve().parents[2]
CAMERA = "front=sim:64x48@30"


def record(*args: str) -> Any:
    return runner.invoke(app, ["record", *args], catch_exceptions=False)


def run_dry(root: Path, *extra: str) -> Any:
    return record(str(root), "--dry-run", "--robot-type", "so101_follower", "--reset-s", "0.2",
                  *extra)


def test_teleop_with_a_camera_is_a_dataset_lerobot_reads(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    r = run_dry(root, "--episodes", "2", "--episode-s", "1.5", "--camera", CAMERA,
                "--task", "wave")
    assert r.exit_code == 0, r.output
    read = check(root)
    assert read.info["total_episodes"] == 2 and read.tasks == {0: "wave"}
    lengths = [e["length"] for e in read.episodes]
    # 1.5 s at 30 fps, the first reading to the last: 45 frames, fewer when a busy machine
    # delays the last read-backs (the session ends on the clock, not on a frame count)
    assert all(25 <= n <= 46 for n in lengths), lengths
    assert read.video_frames == {("observation.images.front", 0): lengths[0],
                                 ("observation.images.front", 1): lengths[1]}
    names = read.info["features"]["action"]["names"]
    assert names[-1] == "gripper.pos" and names[0] == "shoulder_pan.pos"
    assert json.loads((root / "meta" / "armctl.json").read_text())["units"] == "degrees"
    for key in ("observation.state", "action"):  # LeRobot's SO-101 default: use_degrees
        v = read.data[key]
        assert (np.abs(v[:, :5]) <= 180).all()
        assert (v[:, 5] >= 0).all() and (v[:, 5] <= 100).all()
        assert np.ptp(v[:, 0]) > 1  # the scripted hand moved the leader, the follower followed
    assert "2 episode(s) added" in r.output and "camera front:" in r.output
    # appended: indices go on, the camera's files too
    r = run_dry(root, "--episodes", "1", "--episode-s", "0.8", "--camera", CAMERA)
    assert r.exit_code == 0, r.output
    read = check(root)
    assert read.info["total_episodes"] == 3
    assert read.episodes[2]["videos/observation.images.front/file_index"] == 2
    assert read.episodes[2]["data/file_index"] == 1  # a run starts new files, as LeRobot


@pytest.mark.parametrize(("args", "said"), [
    (["--fps", "25"], "at 30 fps, this recording at 25"),
    (["--units", "range"], "units 'degrees'"),
    ([], "has a feature 'observation.images.front' this recording does not"),
    (["--camera", "front=sim:96x64@30"], "observation.images.front shape"),
])
def test_a_mismatched_dataset_is_refused_and_left_as_it_was(tmp_path: Path, args: list[str],
                                                            said: str) -> None:
    root = tmp_path / "ds"
    assert run_dry(root, "--episode-s", "0.5", "--camera", CAMERA).exit_code == 0
    before = {p: p.read_bytes() for p in root.rglob("*") if p.is_file()}
    base = [] if "--camera" in args or not args else ["--camera", CAMERA]
    r = run_dry(root, "--episode-s", "0.5", *base, *args)
    assert r.exit_code == 3, r.output
    assert said in r.output and "Traceback" not in r.output
    assert {p: p.read_bytes() for p in root.rglob("*") if p.is_file()} == before
    assert not [p for p in tmp_path.iterdir() if ".staging-" in p.name]


@pytest.mark.parametrize(("camera", "code", "said"), [
    ("front=/dev/no-such-video", 6, "is not a V4L2 capture device"),
    ("front", 2, "is not NAME=DEVICE"),
    ("front=sim:63x48@30", 2, "not a usable frame size"),
    ("front=sim:64x48@0", 2, "--camera front: 0 fps is not a frame rate (1..240)"),
])
def test_a_bad_camera_is_one_line_and_nothing_is_written(tmp_path: Path, camera: str,
                                                         code: int, said: str) -> None:
    root = tmp_path / "ds"
    r = run_dry(root, "--camera", camera)
    assert r.exit_code == code, r.output
    assert said in r.output and "Traceback" not in r.output
    errors = [ln for ln in r.output.splitlines() if ln.startswith("armctl: error")]
    assert len(errors) == 1
    assert not root.exists() and not [p for p in tmp_path.iterdir() if ".staging-" in p.name]


class Keys:
    """The keyboard, in the test: ``events`` pushed when the n-th episode starts recording."""

    def __init__(self, script: dict[int, list[tuple[float, str]]]) -> None:
        self.script = script

    def reader(self, events: queue.Queue[str]) -> Any:
        script = self.script
        starts = {"n": -1}

        class Reader:
            def __enter__(self) -> Reader:
                return self

            def __exit__(self, *a: object) -> None:
                pass

        orig = sess.Session._episode

        def episode(self: sess.Session, run: Any) -> Any:
            starts["n"] += 1
            for delay, ev in script.get(starts["n"], []):
                threading.Timer(delay, events.put, (ev,)).start()
            return orig(self, run)

        sess.Session._episode = episode  # type: ignore[method-assign]
        return Reader()


@pytest.fixture
def keys(monkeypatch: pytest.MonkeyPatch) -> Any:
    orig = sess.Session._episode

    def install(script: dict[int, list[tuple[float, str]]]) -> None:
        k = Keys(script)
        monkeypatch.setattr(sess, "KeyReader", k.reader)

    yield install
    sess.Session._episode = orig  # type: ignore[method-assign]


def test_re_record_next_and_stop_keys(tmp_path: Path, keys: Any) -> None:
    # the first take is thrown away at 2 s (after the approach move), the second ended early
    # by "next" at 2 s, then "stop" in the third: three kept of the five asked for
    keys({0: [(2.0, sess.RERECORD)], 1: [(2.0, sess.NEXT)], 3: [(2.0, sess.STOP)]})
    root = tmp_path / "ds"
    r = run_dry(root, "--episodes", "5", "--episode-s", "6", "--camera", CAMERA)
    assert r.exit_code == 0, r.output
    read = check(root)
    assert read.info["total_episodes"] == 3, r.output
    assert "1 re-recorded" in r.output
    assert read.episodes[0]["length"] < 6 * 30 - 5  # ended by the key, not the clock
    assert read.episodes[1]["length"] >= 6 * 30 - 30  # the clock (late read-backs: fewer)
    assert read.episodes[2]["length"] < 6 * 30 - 5  # stop keeps the episode, then stops


def test_ctrl_c_mid_episode_keeps_the_finished_ones(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    p = subprocess.Popen([sys.executable, "-m", "armctl", "record", str(root), "--dry-run",
                          "--episodes", "3", "--episode-s", "5", "--reset-s", "0.2",
                          "--camera", CAMERA], stderr=subprocess.PIPE, text=True, env=env)
    assert p.stderr is not None
    deadline = time.monotonic() + 120
    for line in p.stderr:
        if "episode 1 (2 of 3)" in line:
            break
        assert time.monotonic() < deadline
    time.sleep(2.0)  # inside the second episode (its approach move, then 5 s)
    p.send_signal(signal.SIGINT)
    rest = p.stderr.read()
    assert p.wait(60) == 130, rest
    read = check(root)
    assert read.info["total_episodes"] in (1, 2), rest  # the one in progress is lost
    assert "interrupted" not in rest or "Traceback" not in rest
    assert not [q for q in tmp_path.iterdir() if ".staging-" in q.name]
    assert not list(root.rglob("*.tmp"))


class StoppingCamera(cam.SimCamera):
    """Stops delivering once the dataset has its first episode (mid-second-episode)."""

    root: Path

    def frames(self) -> Any:
        for t, f in super().frames():
            if (self.root / "meta" / "info.json").exists():
                time.sleep(0.5)  # the second episode is under way
                self._closed.wait()
                return
            yield t, f


def test_a_camera_that_stops_ends_the_session_naming_it(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    root = tmp_path / "ds"

    def source(arg: Any, clock: Any, *rest: Any) -> Any:
        s = StoppingCamera(arg, clock)
        s.root = root
        return s

    monkeypatch.setattr(cam, "make_source", source)
    r = run_dry(root, "--episodes", "3", "--episode-s", "1.5", "--camera", CAMERA)
    assert r.exit_code == 6, r.output
    assert "camera front (sim) stopped delivering" in r.output
    assert "Traceback" not in r.output
    read = check(root)
    assert read.info["total_episodes"] == 1


# ------------------------------------------------------------------ the session, known ticks
def test_session_values_are_lerobots_for_the_ticks_read(tmp_path: Path) -> None:
    """Readings at uneven times, a known tick each: frame k holds the reading nearest to
    k / fps, normalised exactly as LeRobot's motors_bus would; the action is the goal sent."""
    text = (ROOT / "config" / "so101.toml").read_text().replace(
        "needs_calibration = true", "needs_calibration = false")
    cfg = config.loads(text)
    um = unit_map(cfg, "so101_follower", "degrees")
    arg = cam.parse_camera("front=sim:64x48@60")
    clock = time.monotonic
    encoder, codec = cam.pick_encoder()
    spec = spec_for(cfg, um, 30, {arg.key: VideoSpec(48, 64, codec, "yuv420p", {})})
    writer = DatasetWriter(tmp_path / "ds", spec)
    camera = Camera(arg, cam.SimCamera(arg, clock), 30, encoder)
    rng = np.random.default_rng(5)
    from armctl.calibration.lerobot_export import lerobot_calibration

    cal = lerobot_calibration(cfg)
    lo = np.array([cal[j.name]["range_min"] for j in cfg.joints])
    hi = np.array([cal[j.name]["range_max"] for j in cfg.joints])
    sent: list[tuple[float, np.ndarray, np.ndarray]] = []

    def run(stop: threading.Event, on_sample: Any, seconds: float) -> None:
        t0 = clock()
        while clock() - t0 < seconds and not stop.is_set():
            p = rng.integers(lo, hi + 1).astype(float)
            g = rng.integers(lo, hi + 1).astype(float)
            now = clock()
            sent.append((now, p, g))
            on_sample(now, p, g)
            time.sleep(rng.uniform(0.01, 0.03))

    s = sess.Session(writer, cfg, um, sess.SessionSettings(1, 1.0, 0.0, "t", 30), clock=clock,
                     cameras=[camera])
    with sess.cameras_running([camera]):
        s.run(run, lambda sec, stop: None)
    writer.close()
    read = check(tmp_path / "ds")
    times = np.array([t for t, _, _ in sent]) - sent[0][0]
    n = read.info["total_frames"]
    for k in range(n):
        i = int(np.argmin(np.abs(times - k / 30)))
        for j, joint in enumerate(cfg.joints):
            c = cal[joint.name]
            mode = "range_0_100" if joint.role == "gripper" else "degrees"
            for key, ticks in (("observation.state", sent[i][1]), ("action", sent[i][2])):
                want = np.float32(lr_normalize(int(ticks[j]), mode, c["range_min"],
                                               c["range_max"], bool(c["drive_mode"]), 4095))
                assert read.data[key][k, j] == want, (k, joint.name, key)
    assert json.loads((tmp_path / "ds" / "meta" / "armctl.json").read_text())["units"] == \
        "degrees"
    assert s.result.cameras["front"]["frames"] == n


# ------------------------------------------------------------------------------- replay
def so101_config(tmp_path: Path) -> Path:
    text = (ROOT / "config" / "so101.toml").read_text()
    text = text.replace('backend = "feetech"', 'backend = "sim"\nfamily = "feetech"')
    p = tmp_path / "so101.toml"
    p.write_text(text.replace("needs_calibration = true", "needs_calibration = false"))
    return p


def record_rest_episode(tmp_path: Path) -> tuple[Path, Path]:
    """A one-second dry-run episode of the shipped SO-101 in LeRobot's degrees: the config and
    the dataset. The dry run starts at the rest pose, where elbow_flex = "max" = 95.8 deg is
    the goal tick 3138, which reads 95.8008 deg: past the usable range by under half a tick."""
    cfg_path = so101_config(tmp_path)
    root = tmp_path / "ds"
    r = runner.invoke(app, ["--config", str(cfg_path), "record", str(root), "--dry-run",
                            "--episode-s", "1", "--robot-type", "so101_follower",
                            "--units", "degrees"])
    assert r.exit_code == 0, r.output
    return cfg_path, root


def edit_action(root: Path, frame: int, joint: int, change: Any) -> None:
    """Rewrite one action value of episode 0's parquet file: ``change(old) -> new``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = next((root / "data").glob("*/*.parquet"))
    t = pq.read_table(p)
    action = np.asarray(t.column("action").combine_chunks().flatten().to_numpy()).reshape(-1, 6)
    action = action.copy()
    action[frame, joint] = change(float(action[frame, joint]))
    col = pa.FixedSizeListArray.from_arrays(pa.array(action.reshape(-1)), 6)
    pq.write_table(t.set_column(t.column_names.index("action"), "action",
                                col.cast(t.schema.field("action").type)), p)


def test_replay_of_an_episode_maps_back_through_the_same_formulas(tmp_path: Path) -> None:
    from armctl.plan.model import joint_map

    cfg_path, root = record_rest_episode(tmp_path)
    read = check(root)
    cfg = config.load(cfg_path)
    um = unit_map(cfg, "so101_follower", "degrees")
    jm = joint_map(cfg.joints)
    first = jm.to_angles(um.to_ticks(read.data["action"][:1]))[0]
    past = first - jm.upper
    # the case a replay must take: a pose armctl commanded, read back a hair past the edge
    assert ((past > 0) & (past <= jm.tick_step() / 2)).any(), np.degrees(past)
    want = np.degrees(jm.to_angles(um.to_ticks(read.data["action"][-1:])))[0]
    r = runner.invoke(app, ["--json", "--config", str(cfg_path), "replay", str(root),
                            "--episode", "0"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout.strip().splitlines()[-1])
    assert data["arrived"] and data["samples"] == read.info["total_frames"]
    got = np.array([data["final_deg"][j.name] for j in cfg.joints])
    assert np.abs(got - want).max() < 0.1, (got, want)
    # a value outside LeRobot's bounds is refused, not clipped; nothing moves
    edit_action(root, 3, 5, lambda v: 100.5)  # the gripper is RANGE_0_100
    r = runner.invoke(app, ["--config", str(cfg_path), "replay", str(root), "--episode", "0"])
    assert r.exit_code == 3, r.output
    assert "gripper.pos is 100.5 at frame 3, outside 0..100" in r.output
    assert "Traceback" not in r.output


def test_a_replayed_sample_past_the_range_by_more_than_half_a_tick_is_refused(
        tmp_path: Path) -> None:
    """The half tick a replay lets pass is the rounding of a goal to a tick, no more: the rest
    pose's elbow_flex two ticks further out (LeRobot's degrees: 360/4095 a tick) is refused,
    naming the sample, exit code 4, as any sample out of range."""
    cfg_path, root = record_rest_episode(tmp_path)
    edit_action(root, 0, 2, lambda v: v + 2 * 360 / 4095)
    r = runner.invoke(app, ["--config", str(cfg_path), "replay", str(root), "--episode", "0"])
    assert r.exit_code == 4, r.output
    assert "sample 1 (t = 0.000 s): joint 'elbow_flex' at 96" in r.output
    assert "outside its range -95.8..95.8 deg; nothing was sent" in r.output
    assert "Traceback" not in r.output


# ---------------------------------------------------------------------------- cameras
def test_cameras_lists_devices_or_says_there_are_none() -> None:
    r = runner.invoke(app, ["--json", "cameras"])
    assert r.exit_code == 0, r.output
    devices = json.loads(r.stdout)["cameras"]
    assert isinstance(devices, list)
    assert all("device" in d and "modes" in d for d in devices)


def test_v4l2_structures_have_the_kernels_sizes() -> None:
    """videodev2.h: v4l2_capability 104 bytes, v4l2_fmtdesc 64, v4l2_frmsizeenum 44,
    v4l2_frmivalenum 52; VIDIOC_QUERYCAP is 0x80685600, VIDIOC_ENUM_FMT 0xc0405602."""
    from armctl.record import v4l2

    assert (v4l2.CAP.size, v4l2.FMTDESC.size, v4l2.FRMSIZE.size, v4l2.FRMIVAL.size) == (
        104, 64, 44, 52)
    assert v4l2.VIDIOC_QUERYCAP == 0x80685600 and v4l2.VIDIOC_ENUM_FMT == 0xC0405602
    assert v4l2.VIDIOC_ENUM_FRAMESIZES == 0xC02C564A
    assert v4l2.VIDIOC_ENUM_FRAMEINTERVALS == 0xC034564B
    assert v4l2.enumerate_devices(str(Path("/nonexistent") / "video*")) == []


def test_memory_levels_off_over_many_camera_episodes(tmp_path: Path) -> None:
    """With the encoder in this process (a thread) the resident size grew ~35 MB an episode at
    640x480 without end (SVT-AV1's buffers fragmenting the heap); with it in a child process
    (``armctl.record.encoder``) it stays level (measured: 171 MB, then 189-190 for 15 more
    episodes). Here: 16 one-second episodes at 640x480; the last 8 may add at most 40 MB (in a
    thread they added 190)."""
    text = (ROOT / "config" / "so101.toml").read_text().replace(
        "needs_calibration = true", "needs_calibration = false")
    cfg = config.loads(text)
    um = unit_map(cfg, "so101_follower", "range")
    arg = cam.parse_camera("front=sim:640x480@30")
    encoder, codec = cam.pick_encoder()
    writer = DatasetWriter(tmp_path / "ds", spec_for(
        cfg, um, 30, {arg.key: VideoSpec(480, 640, codec, "yuv420p", {})}))
    camera = Camera(arg, cam.SimCamera(arg, time.monotonic), 30, encoder)

    def rss_mb() -> float:
        return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf(
            "SC_PAGE_SIZE") / 2**20

    def run(stop: threading.Event, on_sample: Any, seconds: float) -> None:
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds and not stop.is_set():
            on_sample(time.monotonic(), np.full(6, 2048.0), np.full(6, 2048.0))
            time.sleep(1 / 30)

    sizes: list[float] = []
    s = sess.Session(writer, cfg, um, sess.SessionSettings(16, 1.0, 0.0, "t", 30),
                     clock=time.monotonic, cameras=[camera])
    commit = s._commit

    def measured(take: Any) -> None:
        commit(take)
        sizes.append(rss_mb())

    s._commit = measured  # type: ignore[method-assign]
    with sess.cameras_running([camera]):
        s.run(run, lambda sec, stop: None)
    writer.close()
    assert len(sizes) == 16
    assert sizes[-1] - sizes[7] < 40, [round(x) for x in sizes]


def test_a_full_disk_mid_recording_keeps_the_finished_episodes(tmp_path: Path) -> None:
    """A file size limit (RLIMIT_FSIZE, as ``ulimit -f``) stands for a full device: the second
    run's video cannot grow; the run stops (exit 1, one line), the first run's episode stays."""
    root = tmp_path / "ds"
    assert run_dry(root, "--episode-s", "0.5", "--camera", "front=sim:320x240@30").exit_code == 0
    before = check(root)
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000));"
            "from armctl.cli.main import main; sys.argv = sys.argv[1:]; main()")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    p = subprocess.run([sys.executable, "-c", code, "armctl", "record", str(root), "--dry-run",
                        "--robot-type", "so101_follower", "--episodes", "2", "--episode-s", "3",
                        "--reset-s", "0.2", "--camera", "front=sim:320x240@30"],
                       capture_output=True, text=True, timeout=180, env=env)
    assert p.returncode == 8, p.stderr  # StorageError, the README's row 8
    errors = [ln for ln in p.stderr.splitlines() if ln.startswith("armctl: error")]
    assert len(errors) == 1 and "cannot be written" in errors[0], p.stderr
    assert "Traceback" not in p.stderr
    assert check(root).info == before.info
    assert not [q for q in tmp_path.iterdir() if ".staging-" in q.name]


def test_a_mode_the_camera_does_not_offer_is_refused(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    dev = tmp_path / "video7"
    dev.write_text("")
    listed = [{"device": str(dev), "card": "cam", "driver": "uvcvideo", "modes": [
        {"format": "MJPG", "width": 640, "height": 480, "fps": [30.0, 15.0]}]}]
    monkeypatch.setattr(cam, "list_devices", lambda: listed)
    root = tmp_path / "ds"
    r = run_dry(root, "--camera", f"front={dev}:1280x720@30")
    assert r.exit_code == 6, r.output
    assert "does not offer 1280x720@30; it offers 640x480@15, 640x480@30" in r.output
    assert not root.exists()


def test_a_mujoco_render_of_the_arm_as_a_camera(tmp_path: Path) -> None:
    """``--camera NAME=mujoco``: the follower rendered from a fixed viewpoint, posed by its
    readings; the pictures change as the scripted hand moves the arm."""
    import importlib.util

    if importlib.util.find_spec("mujoco") is None:
        pytest.skip("needs the physics extra")
    if "mujoco" not in sys.modules and not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco picks its GL, at import
    root = tmp_path / "ds"
    r = run_dry(root, "--episode-s", "2", "--camera", "top=mujoco:64x48@30")
    if r.exit_code == 6 and "cannot render here" in r.output:
        pytest.skip("no OpenGL for MuJoCo on this machine")
    assert r.exit_code == 0, r.output
    read = check(root)
    import av

    video = next((root / "videos").rglob("*.mp4"))
    with av.open(str(video)) as c:
        frames = [f.to_ndarray(format="rgb24").astype(int) for f in c.decode(video=0)]
    assert len(frames) == read.info["total_frames"]
    assert frames[0].mean() > 40  # lit, not black
    assert np.abs(frames[-1] - frames[0]).mean() > 0.5  # the arm moved


@pytest.mark.parametrize("option", [["--camera", CAMERA], ["--episodes", "2"], ["--fps", "30"],
                                    ["--units", "degrees"], ["--robot-type", "so101_follower"]])
def test_a_dataset_option_on_a_csv_recording_is_refused(tmp_path: Path, option: list[str]
                                                        ) -> None:
    r = record(str(tmp_path / "t.csv"), "--dry-run", "--seconds", "1", *option)
    assert r.exit_code == 2, r.output
    assert f"{option[0]} applies to a dataset" in r.output
    assert not (tmp_path / "t.csv").exists()


def test_a_device_pyav_cannot_open_as_v4l2_is_a_camera_error() -> None:
    """PyAV's v4l2 input on a node that is no camera (``/dev/null``): one line, no traceback."""
    a = cam.parse_camera("front=/dev/null:640x480@30")
    with pytest.raises(cam.CameraError, match=r"camera front \(/dev/null\) does not open in "
                       r"640x480@30"):
        cam.V4L2Camera(a, time.monotonic).open()
