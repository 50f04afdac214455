"""An independent reader of LeRobot's v3.0 layout, for the tests: written from LeRobot's
``datasets/utils.py`` / ``dataset_writer.py`` / ``compute_stats.py``, using none of armctl's
dataset code. ``check(root)`` reads every file and asserts what a LeRobot loader relies on;
it returns what it read, for the test's own comparisons."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq


@dataclass
class Read:
    info: dict[str, Any]
    data: dict[str, np.ndarray]  # column -> all rows, in index order
    episodes: list[dict[str, Any]]
    tasks: dict[int, str]
    stats: dict[str, dict[str, Any]]
    video_frames: dict[tuple[str, int], int]  # (key, episode) -> decoded frames


ARROW = {"float32": pa.float32(), "int64": pa.int64()}


def check(root: Path, *, decode_videos: bool = True) -> Read:
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    assert isinstance(info["fps"], int) and info["fps"] > 0
    fps = info["fps"]
    feats = info["features"]
    assert {"timestamp", "frame_index", "episode_index", "index", "task_index"} <= set(feats)
    table_feats = {k: v for k, v in feats.items() if v["dtype"] != "video"}
    video_keys = [k for k, v in feats.items() if v["dtype"] == "video"]

    # every data file: the schema is info.json's
    tables = []
    for p in sorted((root / "data").glob("*/*.parquet")):
        t = pq.read_table(p)
        assert set(t.column_names) == set(table_feats), (p, t.column_names)
        for k, f in table_feats.items():
            typ = t.schema.field(k).type
            if f["shape"] == [1]:
                assert typ == ARROW[f["dtype"]], (k, typ)
            else:
                assert pa.types.is_list(typ) or pa.types.is_fixed_size_list(typ), (k, typ)
                assert typ.value_type == ARROW[f["dtype"]], (k, typ)
                lens = pa.compute.list_value_length(t.column(k))
                assert pa.compute.all(pa.compute.equal(lens, f["shape"][0])).as_py(), k
        tables.append(t)
    whole = pa.concat_tables(tables)
    order = np.argsort(whole.column("index").to_numpy())
    data: dict[str, np.ndarray] = {}
    for k, f in table_feats.items():
        col = whole.column(k).take(pa.array(order))
        if f["shape"] == [1]:
            data[k] = col.to_numpy()
        else:
            data[k] = np.asarray(col.combine_chunks().flatten().to_numpy()).reshape(
                -1, f["shape"][0])
    n = len(data["index"])
    assert n == info["total_frames"]
    assert np.array_equal(data["index"], np.arange(n)), "index is not contiguous from 0"

    # episodes metadata
    eps: list[dict[str, Any]] = []
    for p in sorted((root / "meta" / "episodes").glob("*/*.parquet")):
        eps.extend(pq.read_table(p).to_pylist())
    eps.sort(key=lambda e: e["episode_index"])
    assert [e["episode_index"] for e in eps] == list(range(info["total_episodes"]))
    assert info["splits"] == {"train": f"0:{info['total_episodes']}"}

    t = pq.read_table(root / "meta" / "tasks.parquet")
    assert set(t.column_names) >= {"task", "task_index"}
    pandas_meta = json.loads(t.schema.metadata[b"pandas"])
    assert pandas_meta["index_columns"] == ["task"]  # pd.read_parquet restores the index
    tasks = dict(zip(t.column("task_index").to_pylist(), t.column("task").to_pylist(),
                     strict=True))
    assert len(tasks) == info["total_tasks"]

    start = 0
    for e in eps:
        i, length = e["episode_index"], e["length"]
        assert e["dataset_from_index"] == start and e["dataset_to_index"] == start + length
        sl = slice(start, start + length)
        assert (data["episode_index"][sl] == i).all()
        assert np.array_equal(data["frame_index"][sl], np.arange(length))
        # timestamps exactly k / fps, as float32
        want = (np.arange(length) / fps).astype(np.float32)
        assert np.array_equal(data["timestamp"][sl], want), f"episode {i} timestamps"
        assert {tasks[int(x)] for x in data["task_index"][sl]} == set(e["tasks"])
        dp = root / info["data_path"].format(chunk_index=e["data/chunk_index"],
                                             file_index=e["data/file_index"])
        rows = pq.read_table(dp, columns=["episode_index"]).column("episode_index").to_numpy()
        assert (rows == i).sum() == length, f"episode {i} is not in {dp}"
        start += length
    assert start == n

    # stats recomputed from the rows
    stats = json.loads((root / "meta" / "stats.json").read_text())
    for k in table_feats:
        v = np.asarray(data[k], dtype=np.float64)
        v = v[:, None] if v.ndim == 1 else v
        s = stats[k]
        assert np.allclose(s["min"], v.min(axis=0)), k
        assert np.allclose(s["max"], v.max(axis=0)), k
        assert np.allclose(s["mean"], v.mean(axis=0), atol=1e-6), k
        assert np.allclose(s["std"], v.std(axis=0), atol=1e-5), k
        assert s["count"] == [n], k

    frames: dict[tuple[str, int], int] = {}
    if decode_videos and video_keys:
        import av

        for key in video_keys:
            h, w, c = feats[key]["shape"]
            assert c == 3
            for e in eps:
                vp = root / info["video_path"].format(
                    video_key=key, chunk_index=e[f"videos/{key}/chunk_index"],
                    file_index=e[f"videos/{key}/file_index"])
                t0, t1 = e[f"videos/{key}/from_timestamp"], e[f"videos/{key}/to_timestamp"]
                count = 0
                with av.open(str(vp)) as container:
                    stream = container.streams.video[0]
                    assert (stream.height, stream.width) == (h, w)
                    assert stream.codec_context.name in (feats[key]["info"]["video.codec"],
                                                         "libdav1d", "libaom-av1")
                    for fr in container.decode(stream):
                        ts = float(fr.pts * stream.time_base)
                        if t0 - 1e-4 <= ts < t1 - 1e-4:
                            count += 1
                frames[(key, e["episode_index"])] = count
                assert count == e["length"], (key, e["episode_index"], count, e["length"])
            s = stats[key]
            assert np.asarray(s["mean"]).shape == (3, 1, 1)
            assert np.min(s["min"]) >= 0 and np.max(s["max"]) <= 1
    return Read(info, data, eps, tasks, stats, frames)
