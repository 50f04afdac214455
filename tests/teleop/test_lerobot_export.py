"""``armctl export-lerobot REC.csv OUTDIR``: a recording as a LeRobot dataset (format v2.1). The
files are read back with pyarrow and json, and every value is checked against the CSV itself
(interpolated here with numpy, not by the exporter)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from armctl.errors import ConfigError

pa = pytest.importorskip("pyarrow", reason="needs the lerobot extra: pip install -e '.[lerobot]'")
pq = pytest.importorskip("pyarrow.parquet",
                         reason="needs the lerobot extra: pip install -e '.[lerobot]'")

from armctl.record.lerobot import export  # noqa: E402

JOINTS = ["shoulder_pan", "elbow_flex", "gripper"]
runner = CliRunner()


def write_csv(path: Path, *, leader: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A recording at uneven times (as a loop writes them): (times, follower, leader) degrees."""
    rng = np.random.default_rng(3)
    times = np.cumsum(np.r_[0.0, rng.uniform(0.025, 0.041, 59)]) + 12.5  # not from 0
    follower = np.column_stack([30 * np.sin(times), -20 * np.cos(times), 40 + 10 * times])
    lead = follower + np.array([1.0, -2.0, 3.0])
    header = ["t_s"] + [f"{j}_deg" for j in JOINTS]
    if leader:
        header += [f"leader_{j}_deg" for j in JOINTS]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for k, t in enumerate(times):
            row = [t, *follower[k]] + ([*lead[k]] if leader else [])
            w.writerow([f"{v:.6f}" for v in row])
    return times - times[0], follower, lead


def read(out: Path) -> tuple[dict[str, Any], Any]:
    info = json.loads((out / "meta" / "info.json").read_text())
    table = pq.read_table(out / "data" / "chunk-000" / "episode_000000.parquet")
    return info, table


def test_a_teleop_recording_becomes_a_lerobot_dataset(tmp_path: Path) -> None:
    times, follower, lead = write_csv(tmp_path / "rec.csv", leader=True)
    out = tmp_path / "ds"
    export(tmp_path / "rec.csv", out, fps=30, task="pick the cube", robot_type="so101_follower")
    info, table = read(out)
    n = math.floor(times[-1] * 30 + 1e-9) + 1
    assert info["codebase_version"] == "v2.1" and info["fps"] == 30
    assert info["total_frames"] == n == table.num_rows and info["total_episodes"] == 1
    assert info["robot_type"] == "so101_follower"
    assert info["data_path"].format(episode_chunk=0, episode_index=0) == \
        "data/chunk-000/episode_000000.parquet"
    names = [f"{j}.pos" for j in JOINTS]
    for key in ("observation.state", "action"):
        assert info["features"][key] == {"dtype": "float32", "shape": [3], "names": names}
        assert table.schema.field(key).type == pa.list_(pa.float32(), 3)
    for key in ("frame_index", "episode_index", "index", "task_index"):
        assert table.schema.field(key).type == pa.int64()
        assert info["features"][key]["dtype"] == "int64"
    assert table.schema.field("timestamp").type == pa.float32()
    # the grid LeRobot checks: timestamp = frame_index / fps
    ts = np.array(table.column("timestamp").to_pylist())
    assert np.allclose(ts, np.arange(n) / 30, atol=1e-6)
    assert table.column("frame_index").to_pylist() == list(range(n))
    assert table.column("index").to_pylist() == list(range(n))
    assert set(table.column("episode_index").to_pylist()) == {0}
    # values: the CSV's, interpolated on that grid (float32)
    state = np.array(table.column("observation.state").to_pylist())
    action = np.array(table.column("action").to_pylist())
    for j in range(3):
        assert np.allclose(state[:, j], np.interp(ts, times, follower[:, j]), atol=1e-3)
        assert np.allclose(action[:, j], np.interp(ts, times, lead[:, j]), atol=1e-3)
    # the metadata
    meta = out / "meta"
    ep = [json.loads(line) for line in (meta / "episodes.jsonl").read_text().splitlines()]
    assert ep == [{"episode_index": 0, "tasks": ["pick the cube"], "length": n}]
    tasks = [json.loads(line) for line in (meta / "tasks.jsonl").read_text().splitlines()]
    assert tasks == [{"task_index": 0, "task": "pick the cube"}]
    stats = json.loads((meta / "episodes_stats.jsonl").read_text())["stats"]
    assert stats["observation.state"]["min"] == pytest.approx(state.min(axis=0).tolist(),
                                                              abs=1e-3)
    assert stats["action"]["max"] == pytest.approx(action.max(axis=0).tolist(), abs=1e-3)
    assert stats["timestamp"]["count"] == [n]
    # nothing left beside it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "rec.csv"]


def test_hand_guided_action_is_where_the_hand_took_it_next(tmp_path: Path) -> None:
    write_csv(tmp_path / "rec.csv", leader=False)
    export(tmp_path / "rec.csv", tmp_path / "ds", fps=20)
    _, table = read(tmp_path / "ds")
    state = np.array(table.column("observation.state").to_pylist())
    action = np.array(table.column("action").to_pylist())
    assert np.allclose(action[:-1], state[1:], atol=1e-2)  # within float32 and resampling
    assert np.allclose(action[-1], state[-1], atol=1e-3)


def test_an_existing_output_is_refused_and_left_alone(tmp_path: Path) -> None:
    write_csv(tmp_path / "rec.csv", leader=True)
    out = tmp_path / "ds"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    with pytest.raises(ConfigError, match="already exists"):
        export(tmp_path / "rec.csv", out)
    assert [p.name for p in out.iterdir()] == ["mine.txt"]


def test_cli(tmp_path: Path) -> None:
    write_csv(tmp_path / "rec.csv", leader=True)
    res = runner.invoke(app, ["--json", "export-lerobot", str(tmp_path / "rec.csv"),
                              str(tmp_path / "ds"), "--fps", "25", "--task", "wave"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout.strip().splitlines()[-1])
    assert data["fps"] == 25 and data["codebase_version"] == "v2.1"
    info, table = read(tmp_path / "ds")
    assert table.num_rows == data["frames"] == info["total_frames"]
    bad = runner.invoke(app, ["export-lerobot", str(tmp_path / "rec.csv"),
                              str(tmp_path / "ds2"), "--fps", "0"])
    assert bad.exit_code != 0 and "armctl: error: --fps" in bad.output
    assert "Traceback" not in bad.output and not (tmp_path / "ds2").exists()


def test_without_pyarrow_it_says_how_to_install_it(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    write_csv(tmp_path / "rec.csv", leader=True)
    monkeypatch.setitem(__import__("sys").modules, "pyarrow", None)  # import fails
    res = runner.invoke(app, ["export-lerobot", str(tmp_path / "rec.csv"), str(tmp_path / "ds")])
    assert res.exit_code == 1
    assert "needs pyarrow" in res.output and "armctl[lerobot]" in res.output
    assert not (tmp_path / "ds").exists()


def test_cli_refuses_a_recording_too_long_to_export(tmp_path: Path) -> None:
    take = tmp_path / "take.csv"
    take.write_text("t_s,elbow_flex_deg\n0,1\n1e12,2\n")
    res = CliRunner().invoke(app, ["export-lerobot", str(take), str(tmp_path / "ds")])
    assert res.exit_code == 3, res.output
    assert res.stderr.count("\n") == 1 and "frames" in res.stderr and "Traceback" not in res.output
    assert not (tmp_path / "ds").exists()


def test_the_library_refuses_a_recording_too_long_to_export_too(tmp_path: Path) -> None:
    # the bound lives in lerobot_export, not only in the CLI: a script calling export() gets
    # the same one-line refusal, before the grid (here 30 million frames) is allocated
    take = tmp_path / "take.csv"
    take.write_text("t_s,elbow_flex_deg\n0,1\n1e6,2\n")
    with pytest.raises(ConfigError, match="frames"):
        export(take, tmp_path / "ds")
    assert not (tmp_path / "ds").exists()
