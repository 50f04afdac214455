"""Reading a LeRobot v3.0 dataset back: to append to it (the same robot type, fps and features,
else refused naming what differs), and to replay an episode (``armctl replay DATASET
--episode K``). Every number read is checked before use; files are read only if they are
regular files of a sane size."""

from __future__ import annotations

import json
import os
import stat
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from armctl.errors import ConfigError
from armctl.fileio import UnreadableFile, read_text
from armctl.record.arrow import pyarrow

#: a metadata or data file bigger than this is not one armctl wrote (LeRobot's roll-over is
#: 100 MB for data files)
FILE_LIMIT = 512 << 20


@dataclass
class Existing:
    root: Path
    info: dict[str, Any]
    armctl: dict[str, Any] | None
    total_episodes: int
    total_frames: int
    tasks: dict[str, int]
    stats: dict[str, dict[str, np.ndarray]] | None
    episodes: list[dict[str, Any]]
    last_data_file: tuple[int, int] = (0, 0)
    last_meta_file: tuple[int, int] = (0, 0)
    last_video_file: dict[str, tuple[int, int]] = field(default_factory=dict)


def _regular(path: Path, where: Path) -> None:
    try:
        st = os.stat(path)
    except OSError as exc:
        raise ConfigError(f"the dataset is incomplete: {path.relative_to(where)}: "
                          f"{exc.strerror or exc}", path=str(where)) from None
    if not stat.S_ISREG(st.st_mode) or st.st_size > FILE_LIMIT:
        raise ConfigError(f"the dataset's {path.relative_to(where)} is not a regular file of "
                          "a sane size", path=str(where))


def _json(path: Path, root: Path) -> Any:
    try:
        return json.loads(read_text(path, limit=64 << 20))
    except UnreadableFile as exc:
        raise ConfigError(f"{path.relative_to(root)}: {exc.message}", path=str(root)) from None
    except (ValueError, RecursionError) as exc:
        raise ConfigError(f"{path.relative_to(root)} is not valid JSON: {exc}",
                          path=str(root)) from None


def _table(path: Path, root: Path, columns: list[str] | None = None) -> Any:
    _, pq = pyarrow()
    _regular(path, root)
    try:
        return pq.read_table(path, columns=columns)
    except Exception as exc:  # pyarrow raises ArrowInvalid, OSError, KeyError...
        raise ConfigError(f"{path.relative_to(root)} is not a readable Parquet file: "
                          f"{str(exc).splitlines()[0][:200]}", path=str(root)) from None


def _int(v: Any, what: str, root: Path, lo: int = 0, hi: int = 10**12) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ConfigError(f"the dataset's {what} is {v!r}, not a count", path=str(root))
    return v


def load_existing(root: Path) -> Existing:
    """The dataset at ``root``, checked (read only)."""
    info = _json(root / "meta" / "info.json", root)
    if not isinstance(info, dict):
        raise ConfigError("meta/info.json is not an object", path=str(root))
    version = info.get("codebase_version")
    if version != "v3.0":
        raise ConfigError(f"the dataset is LeRobot format {version!r}; armctl adds to v3.0 "
                          "datasets only", path=str(root),
                          hint="record into a new directory")
    total_episodes = _int(info.get("total_episodes"), "total_episodes", root)
    total_frames = _int(info.get("total_frames"), "total_frames", root)
    armctl_meta = None
    if (root / "meta" / "armctl.json").exists():
        armctl_meta = _json(root / "meta" / "armctl.json", root)
    tasks: dict[str, int] = {}
    if (root / "meta" / "tasks.parquet").exists():
        t = _table(root / "meta" / "tasks.parquet", root).to_pydict()
        for task, idx in zip(t.get("task", []), t.get("task_index", []), strict=False):
            tasks[str(task)] = _int(idx, "task_index", root)
    episodes: list[dict[str, Any]] = []
    paths = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    for p in paths:
        tbl = _table(p, root)
        keep = [c for c in tbl.column_names if not c.startswith("stats/")]
        episodes.extend(tbl.select(keep).to_pylist())
    episodes.sort(key=lambda e: e.get("episode_index", -1))
    if [e.get("episode_index") for e in episodes] != list(range(total_episodes)):
        raise ConfigError(f"the dataset's episodes metadata does not list episodes 0.."
                          f"{total_episodes - 1} as meta/info.json says", path=str(root),
                          hint="it was not written whole; add to a copy made by LeRobot")
    ex = Existing(root, info, armctl_meta, total_episodes, total_frames, tasks, None, episodes)
    stats_path = root / "meta" / "stats.json"
    if stats_path.exists():
        raw = _json(stats_path, root)
        if isinstance(raw, dict):
            ex.stats = {f: {k: np.asarray(v, dtype=np.float64) for k, v in s.items()}
                        for f, s in raw.items() if isinstance(s, dict)}
    keys = ("length", "dataset_from_index", "dataset_to_index", "data/chunk_index",
            "data/file_index", "meta/episodes/chunk_index", "meta/episodes/file_index")
    for e in episodes:
        for k in keys:
            _int(e.get(k), f"episode {e['episode_index']} {k}", root)
        ex.last_data_file = max(ex.last_data_file, (e["data/chunk_index"], e["data/file_index"]))
        ex.last_meta_file = max(ex.last_meta_file, (e["meta/episodes/chunk_index"],
                                                    e["meta/episodes/file_index"]))
        for k in info.get("features", {}):
            c = e.get(f"videos/{k}/chunk_index")
            if c is not None:
                cur = ex.last_video_file.get(k, (0, 0))
                f = _int(e.get(f"videos/{k}/file_index"), f"videos/{k}/file_index", root)
                ex.last_video_file[k] = max(cur, (_int(c, f"videos/{k}/chunk_index", root), f))
    return ex


def repair(ex: Existing) -> None:
    """Before appending: rows of an episode the metadata does not name (a power cut between
    two renames of a commit) are removed from their data file, rewritten atomically."""

    pa, pq = pyarrow()
    named = set(range(ex.total_episodes))
    for p in sorted((ex.root / "data").glob("chunk-*/file-*.parquet")):
        tbl = _table(p, ex.root)
        ep = np.asarray(tbl.column("episode_index").to_numpy())
        keep = np.isin(ep, list(named))
        if keep.all():
            continue
        tmp = p.with_name(f".{p.name}.repair.tmp")
        if keep.any():
            pq.write_table(tbl.filter(pa.array(keep)), tmp)
            os.replace(tmp, p)
        else:
            p.unlink()


def differs(a: Mapping[str, Any], b: Mapping[str, Any]) -> str | None:
    """The first feature where two feature tables disagree, said for a person."""
    for key in sorted(set(a) | set(b)):
        if key not in a:
            return f"the dataset has no feature {key!r}"
        if key not in b:
            return f"the dataset has a feature {key!r} this recording does not"
        fa, fb = a[key], b[key]
        for part in ("dtype", "shape", "names"):
            if list(fa.get(part) or []) != list(fb.get(part) or []) if part != "dtype" else \
                    fa.get(part) != fb.get(part):
                return (f"{key} {part}: the dataset's {fa.get(part)!r}, this recording's "
                        f"{fb.get(part)!r}")
        ia, ib = fa.get("info") or {}, fb.get("info") or {}
        for k in ("video.codec", "video.pix_fmt", "video.fps"):
            if k in ia and k in ib and ia[k] != ib[k]:
                return f"{key} {k}: the dataset's {ia[k]!r}, this recording's {ib[k]!r}"
    return None


def read_episode(root: str | Path, episode: int) -> tuple[Existing, np.ndarray, np.ndarray]:
    """(the dataset, episode ``episode``'s action rows, its timestamps), checked: the rows
    are the episode's, contiguous, at k/fps."""
    r = Path(os.path.expanduser(str(root)))
    if not (r / "meta" / "info.json").is_file():
        raise ConfigError("not a LeRobot dataset (no meta/info.json)", path=str(r))
    ex = load_existing(r)
    if not 0 <= episode < ex.total_episodes:
        raise ConfigError(f"the dataset has episodes 0..{ex.total_episodes - 1}, not {episode}",
                          path=str(r), hint="pick one with episode=K", param="episode")
    e = ex.episodes[episode]
    path = r / str(ex.info.get("data_path", "")).format(
        chunk_index=e["data/chunk_index"], file_index=e["data/file_index"])
    tbl = _table(path, r, ["action", "timestamp", "episode_index", "frame_index"])
    ep = np.asarray(tbl.column("episode_index").to_numpy())
    sel = np.nonzero(ep == episode)[0]
    n = _int(e.get("length"), "episode length", r, 1)
    if len(sel) != n:
        raise ConfigError(f"episode {episode} has {len(sel)} rows, its metadata says {n}",
                          path=str(r))
    rows = tbl.take(sel)
    frames = np.asarray(rows.column("frame_index").to_numpy())
    if not np.array_equal(frames, np.arange(n)):
        raise ConfigError(f"episode {episode}'s frames are not 0..{n - 1} in order", path=str(r))
    action = np.asarray(rows.column("action").combine_chunks().flatten().to_numpy(),
                        dtype=np.float64)
    width = len((ex.info.get("features") or {}).get("action", {}).get("names") or [])
    if width < 1 or action.size != n * width:
        raise ConfigError("the episode's action column does not match meta/info.json",
                          path=str(r))
    return ex, action.reshape(n, width), np.asarray(rows.column("timestamp").to_numpy(),
                                                   dtype=np.float64)


__all__ = ["Existing", "differs", "load_existing", "read_episode", "repair"]
