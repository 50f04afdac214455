"""A recording (``armctl record``'s CSV) as a LeRobot dataset, so it can train a LeRobot policy.

The layout is LeRobot's dataset format v2.1 (one Parquet file per episode, JSON-lines metadata),
the last one LeRobot writes episode by episode; LeRobot converts it to its newer v3.0 (episodes
packed together) with its own script (``lerobot.datasets.v30.convert_dataset_v21_to_v30``)::

    OUTDIR/meta/info.json                        the schema: fps, features, path templates
    OUTDIR/meta/episodes.jsonl                   {"episode_index": 0, "tasks": [...], "length": N}
    OUTDIR/meta/tasks.jsonl                      {"task_index": 0, "task": "..."}
    OUTDIR/meta/episodes_stats.jsonl             min/max/mean/std/count of every feature
    OUTDIR/data/chunk-000/episode_000000.parquet one row a frame

A frame: ``observation.state`` (the follower's present angles), ``action`` (what it was told:
the leader's angles during teleop; for a hand-guided recording, without a leader, the next
frame's state, where the hand took it by then), both float32 in **degrees** in the recording's joint
order, named ``<joint>.pos`` as LeRobot's SO-101 names them; then ``timestamp`` (s),
``frame_index``, ``episode_index``, ``index`` and ``task_index``. LeRobot checks that
timestamps step by exactly 1/fps, while a recording's rows come when the loop wrote them, so the
recording is resampled on that grid (linear interpolation, never past its last sample).

pyarrow (the ``[lerobot]`` extra) is imported here only, when the export runs.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from armctl.errors import ArmError, ConfigError
from armctl.record.take import LEADER_PREFIX, load

CODEBASE_VERSION = "v2.1"
CHUNKS_SIZE = 1000
DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
DEFAULT_FPS = 30.0
DEFAULT_TASK = "teleoperated with armctl"


def _pyarrow() -> Any:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ArmError(
            "exporting to LeRobot's format needs pyarrow (to write Parquet)",
            hint="install it: pip install -e '.[lerobot]' in a source checkout of armctl, "
            "or pip install 'armctl[lerobot]'",
        ) from None
    return pa, pq


#: the most frames an exported episode may have (46 hours at 30 fps; a few hundred MB)
MAX_FRAMES = 5_000_000


def frame_count(last_time: float, fps: float) -> int:
    """How many frames the grid k / fps up to ``last_time`` (s) has."""
    return math.floor(float(last_time) * fps + 1e-9) + 1


def check_frames(last_time: float, fps: float, path: str | None = None) -> None:
    """Refuse before anything is allocated: the resampled grid is allocated whole."""
    frames = frame_count(last_time, fps)
    if frames > MAX_FRAMES:
        raise ConfigError(f"the recording lasts {float(last_time):.4g} s: {frames} frames at "
                          f"{fps:g} fps, more than the {MAX_FRAMES} an episode may have here",
                          path=path, hint="export part of it (cut it into shorter files)")


def resample(times: np.ndarray, values: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """``values`` (N, n) at ``times`` -> on the grid k / fps up to the last sample (at most
    ``MAX_FRAMES``)."""
    check_frames(float(times[-1]), fps)
    n = frame_count(float(times[-1]), fps)
    grid = np.arange(n) / fps
    out = np.empty((n, values.shape[1]))
    for j in range(values.shape[1]):
        out[:, j] = np.interp(grid, times, values[:, j])
    return grid, out


def _stats(values: np.ndarray) -> dict[str, list[float] | list[int]]:
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 1:
        v = v[:, None]
    return {"min": v.min(axis=0).tolist(), "max": v.max(axis=0).tolist(),
            "mean": v.mean(axis=0).tolist(), "std": v.std(axis=0).tolist(),
            "count": [int(v.shape[0])]}


def export(recording: str | Path, outdir: str | Path, *, fps: float = DEFAULT_FPS,
           task: str = DEFAULT_TASK, robot_type: str | None = None) -> dict[str, Any]:
    """Write the dataset; returns its ``info.json``. ``outdir`` must not exist (nothing is
    overwritten): the dataset is written beside it and renamed into place whole."""
    if not (math.isfinite(fps) and 1 <= fps <= 1000):
        raise ConfigError(f"--fps must be from 1 to 1000, not {fps:g}")
    if not task.strip():
        raise ConfigError("--task must not be empty", hint="describe what was done, in words")
    out = Path(outdir)
    if out.exists():
        raise ConfigError("the output directory already exists", path=str(out),
                          hint="name a new directory; nothing was written")
    rec = load(recording)
    check_frames(float(rec.times[-1]), fps, str(rec.path))
    lead = load(recording, LEADER_PREFIX)
    names = list(rec.names)
    if not names:
        raise ConfigError("the recording has no joint columns", path=str(rec.path))
    state = np.degrees(rec.angles)
    if lead.names:
        if list(lead.names) != names:
            raise ConfigError("the leader's columns are not the follower's joints",
                              path=str(rec.path),
                              hint="leader_<joint>_deg for every <joint>_deg, in order")
        times, both = resample(rec.times, np.hstack([state, np.degrees(lead.angles)]), fps)
        state, action = both[:, :len(names)], both[:, len(names):]
    else:  # hand-guided: where the hand took it by the next frame
        times, state = resample(rec.times, state, fps)
        action = np.vstack([state[1:], state[-1:]])
    n = len(names)
    frames = len(times)
    pa, pq = _pyarrow()

    vec = pa.list_(pa.float32(), n)
    table = pa.table({
        "observation.state": pa.array(state.astype(np.float32).tolist(), type=vec),
        "action": pa.array(action.astype(np.float32).tolist(), type=vec),
        "timestamp": pa.array(times.astype(np.float32), type=pa.float32()),
        "frame_index": pa.array(np.arange(frames), type=pa.int64()),
        "episode_index": pa.array(np.zeros(frames, dtype=np.int64), type=pa.int64()),
        "index": pa.array(np.arange(frames), type=pa.int64()),
        "task_index": pa.array(np.zeros(frames, dtype=np.int64), type=pa.int64()),
    })
    joint_names = [f"{name}.pos" for name in names]

    def scalar(dtype: str) -> dict[str, Any]:
        return {"dtype": dtype, "shape": [1], "names": None}

    features: dict[str, Any] = {
        "action": {"dtype": "float32", "shape": [n], "names": joint_names},
        "observation.state": {"dtype": "float32", "shape": [n], "names": joint_names},
        "timestamp": scalar("float32"),
        "frame_index": scalar("int64"),
        "episode_index": scalar("int64"),
        "index": scalar("int64"),
        "task_index": scalar("int64"),
    }
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": 1,
        "total_frames": frames,
        "total_tasks": 1,
        "total_videos": 0,
        "total_chunks": 1,
        "chunks_size": CHUNKS_SIZE,
        "fps": int(fps) if float(fps).is_integer() else fps,
        "splits": {"train": "0:1"},
        "data_path": DATA_PATH,
        "video_path": None,
        "features": features,
    }
    columns: Mapping[str, np.ndarray] = {
        "observation.state": state, "action": action, "timestamp": times,
        "frame_index": np.arange(frames), "episode_index": np.zeros(frames),
        "index": np.arange(frames), "task_index": np.zeros(frames),
    }
    stats = {"episode_index": 0, "stats": {k: _stats(v) for k, v in columns.items()}}

    parent = out.resolve().parent
    if not parent.is_dir():
        raise ConfigError("the output directory's parent does not exist", path=str(parent))
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
    try:
        (tmp / "meta").mkdir()
        data = tmp / DATA_PATH.format(episode_chunk=0, episode_index=0)
        data.parent.mkdir(parents=True)
        pq.write_table(table, data)

        def jsonl(name: str, rows: list[dict[str, Any]]) -> None:
            (tmp / "meta" / name).write_text(
                "".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")

        (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=4) + "\n",
                                               encoding="utf-8")
        jsonl("episodes.jsonl", [{"episode_index": 0, "tasks": [task], "length": frames}])
        jsonl("tasks.jsonl", [{"task_index": 0, "task": task}])
        jsonl("episodes_stats.jsonl", [stats])
        os.rename(tmp, out)  # whole, or not at all
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return info
