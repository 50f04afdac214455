"""LeRobot datasets, format v3.0, written episode by episode (``armctl record DATASET_DIR`` and
``armctl export-lerobot``), appended to, and never left unreadable.

The layout and the columns are LeRobot's (``src/lerobot/datasets/utils.py``:
``DEFAULT_DATA_PATH``, ``DEFAULT_EPISODES_PATH``, ``DEFAULT_VIDEO_PATH``,
``DEFAULT_TASKS_PATH``; ``dataset_writer.py`` / ``dataset_metadata.py``: ``save_episode``)::

    meta/info.json                               codebase_version "v3.0", fps, features, totals
    meta/stats.json                              min/max/mean/std/count/q01..q99 per feature
    meta/tasks.parquet                           task (the pandas index) -> task_index
    meta/episodes/chunk-000/file-000.parquet     a row an episode: length, tasks, where its rows
                                                 and videos are, its own stats (stats/<f>/<s>)
    data/chunk-000/file-000.parquet              a row a frame, many episodes a file
    videos/<key>/chunk-000/file-000.mp4          one camera's frames

Each run (a ``record`` session, an export) starts new files, as LeRobot does when it resumes a
dataset (``update_chunk_file_indices``); within a run the data and episode files grow by
rewriting them whole (a Parquet file cannot be appended to), and each episode's video is a
file of its own (``from_timestamp`` 0), which LeRobot's reader accepts as it does after a
size roll-over.

Crash safety: a new episode's files are all written first, beside their final names, and
fsync-ed; only then are they renamed into place, in the order a reader follows them: tasks,
videos, data, episodes, stats, info.json, with signals held back (``interrupts.shielded``) and
nothing but renames in between. A crash before the renames loses the episode in progress; the
finished episodes stay as they were. (A power cut between the data file's rename and the
episode file's leaves rows no episode names: the next ``open`` for appending removes them.)

Timestamps: LeRobot's dtype for ``timestamp`` is float32 (``utils/constants.py``
``DEFAULT_FEATURES``) and they are per episode ``frame_index / fps``; float32 holds k/fps to
within 1e-4 s (the tolerance LeRobot checks, ``tolerance_s = 1e-4``) only below 1024 s, so an
episode may last at most ``MAX_EPISODE_S``.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from armctl import bounds
from armctl.errors import ConfigError, StorageError
from armctl.interrupts import shielded
from armctl.record.arrow import pyarrow
from armctl.record.dataset_read import Existing, differs, load_existing, repair
from armctl.record.stats import aggregate, feature_stats, flat_stats, plain

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000  # LeRobot's DEFAULT_CHUNK_SIZE: files a chunk directory holds
DATA_FILES_SIZE_IN_MB = 100
VIDEO_FILES_SIZE_IN_MB = 200
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
TASKS_PATH = "meta/tasks.parquet"
ARMCTL_PATH = "meta/armctl.json"  # what LeRobot does not record: the units, the calibration
#: an episode's longest duration: float32 timestamps k/fps stay within 1e-4 s below 1024 s
MAX_EPISODE_S = 1000.0
#: rows a data file of one run holds before the next file starts (~100 MB of joint data)
MAX_ROWS_PER_FILE = 1_000_000
DEFAULT_TASK = "teleoperated with armctl"
STATE, ACTION = "observation.state", "action"


class DatasetWriteError(StorageError):
    """The dataset's files cannot be written (a full disk, a device error): a ``StorageError``
    (exit 8, as for every file armctl cannot write), not a config error; the finished episodes
    are kept."""


def write_failed(exc: OSError, root: Path, committed: int) -> DatasetWriteError:
    return DatasetWriteError(
        f"{root}: cannot write the dataset: {exc.strerror or exc}",
        hint=f"the {committed} episode(s) this run finished are kept whole; free space (or "
             "choose another place) and record again")


def next_file(chunk: int, file: int) -> tuple[int, int]:
    """LeRobot's ``update_chunk_file_indices``."""
    return (chunk + 1, 0) if file == CHUNKS_SIZE - 1 else (chunk, file + 1)


# --------------------------------------------------------------------------------- features
@dataclass(frozen=True)
class VideoSpec:
    """A camera feature: its frames' size and the encoder that wrote them."""

    height: int
    width: int
    codec: str  # the stream's codec name, as LeRobot's get_video_info reads it ("av1", "h264")
    pix_fmt: str = "yuv420p"
    encoder: Mapping[str, Any] = field(default_factory=dict)  # video.<field> entries

    def info(self, fps: int) -> dict[str, Any]:
        out: dict[str, Any] = {"video.height": self.height, "video.width": self.width,
                               "video.codec": self.codec, "video.pix_fmt": self.pix_fmt,
                               "video.fps": fps, "video.channels": 3, "has_audio": False}
        for k, v in self.encoder.items():
            out.setdefault(f"video.{k}", v)
        out["is_depth_map"] = False
        return out


@dataclass(frozen=True)
class DatasetSpec:
    """What every episode of a dataset shares; an existing dataset must agree on all of it."""

    fps: int
    robot_type: str | None
    joint_names: tuple[str, ...]  # "<motor>.pos"
    cameras: Mapping[str, VideoSpec] = field(default_factory=dict)  # "observation.images.X"
    armctl: Mapping[str, Any] = field(default_factory=dict)  # units, modes, calibration

    def features(self) -> dict[str, Any]:
        n = len(self.joint_names)
        vec = {"dtype": "float32", "shape": [n], "names": list(self.joint_names)}
        out: dict[str, Any] = {ACTION: dict(vec), STATE: dict(vec)}
        for key, v in self.cameras.items():
            out[key] = {"dtype": "video", "shape": [v.height, v.width, 3],
                        "names": ["height", "width", "channels"], "info": v.info(self.fps)}
        for name, dtype in (("timestamp", "float32"), ("frame_index", "int64"),
                            ("episode_index", "int64"), ("index", "int64"),
                            ("task_index", "int64")):
            out[name] = {"dtype": dtype, "shape": [1], "names": None}
        return out


@dataclass
class Episode:
    """One finished episode, not yet in the dataset: values in LeRobot's units."""

    state: np.ndarray  # (frames, n)
    action: np.ndarray  # (frames, n)
    task: str
    videos: dict[str, Path] = field(default_factory=dict)  # key -> encoded mp4 (staging)
    video_stats: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)

    @property
    def frames(self) -> int:
        return int(self.state.shape[0])


# ------------------------------------------------------------------------------ the writer
def _fsync_dir(directory: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _check_place(root: Path) -> None:
    """Refuse, before anything is opened or switched off, a dataset directory that cannot be
    made: one line each (issue 19: dangling links, ``missing/../x``, ``/proc``, long names)."""
    if len(root.name.encode()) > 200:
        raise ConfigError("the dataset directory's name is longer than 200 bytes",
                          path=str(root)[:60] + "...", hint="use a shorter name")
    if root.is_symlink() and not root.exists():
        raise ConfigError("the dataset directory is a dangling symbolic link", path=str(root),
                          hint="remove the link or name another directory; nothing was written")
    if root.exists() and not root.is_dir():
        raise ConfigError("not a directory", path=str(root),
                          hint="a dataset is a directory; name a new one or an existing "
                               "dataset (a .csv name records CSV)")
    # the parent as the OS resolves it: ``missing/../x`` needs ``missing`` (realpath would
    # drop it lexically and say yes)
    parent = os.path.dirname(str(root).rstrip("/")) or "."
    if not os.path.isdir(parent):
        raise ConfigError("the dataset directory's parent does not exist", path=parent,
                          hint="create it first, or name another place; nothing was written")
    real = os.path.realpath(parent)
    if real.startswith(("/proc", "/sys", "/dev")) or not os.access(real, os.W_OK | os.X_OK):
        raise ConfigError("cannot write a dataset there", path=real,
                          hint="choose a writable directory; nothing was written")


class DatasetWriter:
    """Episodes into a new or an existing dataset at ``root``; ``staging`` is where a run's
    files are made before they are renamed in (a hidden sibling of ``root``, same filesystem)."""

    def __init__(self, root: str | Path, spec: DatasetSpec) -> None:
        problem = bounds.DATASET_FPS.problem(spec.fps)  # as the CLI's --fps checks it first
        if problem:
            raise ConfigError(f"the dataset's frame rate (fps) {problem}")
        self.root = Path(os.path.expanduser(str(root)))
        _check_place(self.root)
        self.spec = spec
        self.pa, self.pq = pyarrow()
        self.features = spec.features()
        # the files follow the umask, as any file the user makes (issue 19: not always 0600)
        umask = os.umask(0o022)
        os.umask(umask)
        self.file_mode = 0o666 & ~umask
        self.exists = (self.root / "meta" / "info.json").exists()
        self.total_episodes = 0
        self.total_frames = 0
        self.tasks: dict[str, int] = {}
        self.stats: dict[str, dict[str, np.ndarray]] | None = None
        self.data_file = (0, 0)
        self.meta_file = (0, 0)
        self.video_file: dict[str, tuple[int, int]] = {k: (0, 0) for k in spec.cameras}
        self.session_rows: list[Any] = []  # this run's data tables (its data file)
        self.session_rows_n = 0
        self.session_meta: list[dict[str, Any]] = []  # this run's episode rows
        self.committed = 0  # episodes this run added
        if self.exists:
            existing = load_existing(self.root)
            check_compatible(existing, self)  # a refused run leaves the dataset untouched
            repair(existing)
            self._resume(existing)
        elif self.root.exists() and any(self.root.iterdir()):
            raise ConfigError("the directory exists and is not a LeRobot dataset (no "
                              "meta/info.json)", path=str(self.root),
                              hint="name a new directory, or an existing dataset to add to")
        self.staging = Path(tempfile.mkdtemp(prefix=f".{self.root.name}.staging-",
                                             dir=os.path.realpath(self.root.parent)))
        os.chmod(self.staging, 0o777 & ~umask)  # it becomes the dataset's root directory

    def _resume(self, existing: Any) -> None:
        self.total_episodes = existing.total_episodes
        self.total_frames = existing.total_frames
        self.tasks = dict(existing.tasks)
        self.stats = existing.stats
        self.data_file = next_file(*existing.last_data_file)
        self.meta_file = next_file(*existing.last_meta_file)
        for key in self.video_file:
            last = existing.last_video_file.get(key)
            self.video_file[key] = next_file(*last) if last is not None else (0, 0)

    # ---------------------------------------------------------------------------- helpers
    @property
    def tree(self) -> Path:
        """Where the dataset's files go: the root once it exists, else a tree in staging that
        becomes the root, whole, with the first episode."""
        return self.root if self.root.exists() else self.staging / "tree"

    def _staged(self, final: Path) -> Path:
        final.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
        os.close(fd)
        os.chmod(name, self.file_mode)  # mkstemp's 0600 would outlive the rename
        return Path(name)

    def _write_table(self, table: Any, final: Path) -> Path:
        tmp = self._staged(final)
        self.pq.write_table(table, tmp, compression="snappy")
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        return tmp

    def _write_json(self, data: Any, final: Path) -> Path:
        tmp = self._staged(final)
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=4)
            fh.flush()
            os.fsync(fh.fileno())
        return tmp

    def video_staging(self, key: str) -> Path:
        """A new file name in staging for an episode's video of ``key`` (the camera writes)."""
        d = self.staging / key
        d.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(suffix=".mp4", dir=d)
        os.close(fd)
        os.chmod(name, self.file_mode)
        return Path(name)

    # ----------------------------------------------------------------------------- commit
    def commit(self, ep: Episode) -> int:
        """Add ``ep``; returns its episode index. Everything is written beside its final name
        first; the renames then happen with signals held back (see the module docstring)."""

        n = ep.frames
        if n < 1:
            raise ConfigError("an episode needs at least one frame")
        if n / self.spec.fps > MAX_EPISODE_S + 1e-9:
            raise ConfigError(f"an episode of {n} frames at {self.spec.fps} fps lasts "
                              f"{n / self.spec.fps:.0f} s, more than the {MAX_EPISODE_S:.0f} s "
                              "LeRobot's float32 timestamps hold to 1e-4 s",
                              hint="record shorter episodes (episode_s), or cut the take",
                              param="episode_s")
        k = len(self.spec.joint_names)
        for what, arr in (("state", ep.state), ("action", ep.action)):
            a = np.asarray(arr, dtype=np.float64)
            if a.shape != (n, k):
                raise ConfigError(f"the episode's {what} is {a.shape}, not ({n}, {k})")
            if not np.isfinite(a).all() or (np.abs(a) >= 3e38).any():
                raise ConfigError(f"the episode's {what} has values that are not finite "
                                  "float32 numbers; nothing was written")
        if set(ep.videos) != set(self.spec.cameras):
            raise ConfigError("the episode's cameras are not the dataset's")
        if not ep.task.strip():
            raise ConfigError("task must not be empty", hint="describe what was done",
                              param="task")
        index = self.total_episodes
        tree = self.tree
        renames: list[tuple[Path, Path]] = []
        try:
            task_index, tasks_tmp = self._stage_tasks(ep.task, tree)
            if tasks_tmp is not None:
                renames.append((tasks_tmp, tree / TASKS_PATH))
            ep_meta: dict[str, Any] = {"episode_index": index, "tasks": [ep.task], "length": n}
            videos = self._stage_videos(ep, tree, renames, ep_meta)
            data_meta, data_tmp, data_final = self._stage_data(ep, index, task_index, tree)
            renames.append((data_tmp, data_final))
            ep_meta.update(data_meta)
            stats = self._episode_stats(ep, index, task_index, data_meta)
            meta_tmp, meta_final = self._stage_episode_row(ep_meta, stats, tree)
            renames.append((meta_tmp, meta_final))
            new_stats = (stats if self.stats is None else
                         {f: aggregate([self.stats[f], stats[f]]) for f in stats})
            renames.append((self._write_json(plain(new_stats), tree / "meta" / "stats.json"),
                            tree / "meta" / "stats.json"))
            info = self._info(index + 1, self.total_frames + n, len({*self.tasks, ep.task}))
            renames.append((self._write_json(info, tree / "meta" / "info.json"),
                            tree / "meta" / "info.json"))
            if not (tree / ARMCTL_PATH).exists() and self.spec.armctl:
                renames.append((self._write_json(dict(self.spec.armctl), tree / ARMCTL_PATH),
                                tree / ARMCTL_PATH))
        except BaseException:
            for tmp, _ in renames:
                with contextlib.suppress(OSError):
                    tmp.unlink()
            self._drop_session_tail(index)
            raise
        with shielded():
            for tmp, final in renames:
                os.replace(tmp, final)
            if tree != self.root:
                os.rename(tree, self.root)  # the first episode: the whole dataset at once
            for d in {final.parent for _, final in renames}:
                _fsync_dir(d if tree == self.root else self.root / d.relative_to(tree))
            _fsync_dir(self.root.parent)
        # committed: the in-memory state follows the files
        for v in videos:
            self.video_file[v] = next_file(*self.video_file[v])
        self.tasks.setdefault(ep.task, task_index)
        self.session_meta.append({**ep_meta, **flat_stats(stats)})
        self.stats = new_stats
        self.total_episodes = index + 1
        self.total_frames += n
        self.committed += 1
        return index

    def _drop_session_tail(self, index: int) -> None:
        """An episode that failed to commit leaves nothing in this run's buffers."""
        if self.session_rows and self.session_rows[-1][0] == index:
            _, table = self.session_rows.pop()
            self.session_rows_n -= table.num_rows

    def _stage_tasks(self, task: str, tree: Path) -> tuple[int, Path | None]:
        if task in self.tasks:
            return self.tasks[task], None
        pa = self.pa
        tasks = {**self.tasks, task: len(self.tasks)}
        names = sorted(tasks, key=tasks.__getitem__)
        # as pandas' DataFrame.to_parquet writes LeRobot's (write_tasks): the index "task"
        # stored as a column, with the pandas metadata that makes read_parquet restore it
        pandas_meta = {
            "index_columns": ["task"], "column_indexes": [
                {"name": None, "field_name": None, "pandas_type": "unicode",
                 "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
            "columns": [
                {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
                 "numpy_type": "int64", "metadata": None},
                {"name": "task", "field_name": "task", "pandas_type": "unicode",
                 "numpy_type": "object", "metadata": None}],
            "creator": {"library": "pyarrow", "version": pa.__version__},
            "pandas_version": "2.2.3"}
        schema = pa.schema([("task_index", pa.int64()), ("task", pa.string())],
                           metadata={"pandas": json.dumps(pandas_meta)})
        table = pa.table({"task_index": [tasks[t] for t in names], "task": names},
                         schema=schema)
        return tasks[task], self._write_table(table, tree / TASKS_PATH)

    def _stage_videos(self, ep: Episode, tree: Path, renames: list[tuple[Path, Path]],
                      ep_meta: dict[str, Any]) -> list[str]:
        out = []
        duration = ep.frames / self.spec.fps
        for key, src in ep.videos.items():
            chunk, file = self.video_file[key]
            final = tree / VIDEO_PATH.format(video_key=key, chunk_index=chunk, file_index=file)
            final.parent.mkdir(parents=True, exist_ok=True)
            with open(src, "rb+") as fh:  # complete on disk before a name points at it
                os.fsync(fh.fileno())
            renames.append((src, final))
            ep_meta.update({f"videos/{key}/chunk_index": chunk,
                            f"videos/{key}/file_index": file,
                            f"videos/{key}/from_timestamp": 0.0,
                            f"videos/{key}/to_timestamp": duration})
            out.append(key)
        return out

    def _stage_data(self, ep: Episode, index: int, task_index: int, tree: Path
                    ) -> tuple[dict[str, Any], Path, Path]:
        pa = self.pa
        n, k = ep.frames, len(self.spec.joint_names)
        if self.session_rows_n + n > MAX_ROWS_PER_FILE and self.session_rows:
            self.data_file = next_file(*self.data_file)
            self.session_rows, self.session_rows_n = [], 0
        start = self.total_frames
        frame = np.arange(n, dtype=np.int64)
        vec = pa.list_(pa.float32(), k)

        def column(a: np.ndarray) -> Any:
            flat = pa.array(np.ascontiguousarray(a, dtype=np.float32).reshape(-1))
            return pa.FixedSizeListArray.from_arrays(flat, k).cast(vec)

        table = pa.table({
            ACTION: column(ep.action), STATE: column(ep.state),
            "timestamp": pa.array((frame / self.spec.fps).astype(np.float32)),
            "frame_index": pa.array(frame), "episode_index": pa.array(np.full(n, index)),
            "index": pa.array(start + frame), "task_index": pa.array(np.full(n, task_index)),
        })
        self.session_rows.append((index, table))
        self.session_rows_n += n
        whole = pa.concat_tables([t for _, t in self.session_rows])
        chunk, file = self.data_file
        final = tree / DATA_PATH.format(chunk_index=chunk, file_index=file)
        meta = {"data/chunk_index": chunk, "data/file_index": file,
                "dataset_from_index": start, "dataset_to_index": start + n}
        return meta, self._write_table(whole, final), final

    def _episode_stats(self, ep: Episode, index: int, task_index: int,
                       data_meta: Mapping[str, Any]) -> dict[str, dict[str, np.ndarray]]:
        n = ep.frames
        frame = np.arange(n)
        cols: dict[str, np.ndarray] = {
            ACTION: np.asarray(ep.action, dtype=np.float32),
            STATE: np.asarray(ep.state, dtype=np.float32),
            "timestamp": (frame / self.spec.fps).astype(np.float32),
            "frame_index": frame, "episode_index": np.full(n, index),
            "index": data_meta["dataset_from_index"] + frame,
            "task_index": np.full(n, task_index)}
        stats = {f: feature_stats(v) for f, v in cols.items()}
        for key in self.spec.cameras:
            stats[key] = ep.video_stats[key]
        return stats

    def _stage_episode_row(self, ep_meta: dict[str, Any],
                           stats: Mapping[str, Mapping[str, np.ndarray]], tree: Path
                           ) -> tuple[Path, Path]:
        chunk, file = self.meta_file
        row = {**ep_meta, **flat_stats(stats),
               "meta/episodes/chunk_index": chunk, "meta/episodes/file_index": file}
        rows = [{**r, "meta/episodes/chunk_index": chunk, "meta/episodes/file_index": file}
                for r in self.session_meta] + [row]
        table = self.pa.Table.from_pylist(rows)
        final = tree / EPISODES_PATH.format(chunk_index=chunk, file_index=file)
        return self._write_table(table, final), final

    def _info(self, episodes: int, frames: int, tasks: int) -> dict[str, Any]:
        """``meta/info.json`` as LeRobot's ``DatasetInfo.to_dict`` writes it (no unknown keys:
        LeRobot warns about them)."""
        return {
            "codebase_version": CODEBASE_VERSION, "fps": self.spec.fps,
            "features": self.features, "total_episodes": episodes, "total_frames": frames,
            "total_tasks": tasks, "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": DATA_FILES_SIZE_IN_MB,
            "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if self.spec.cameras else None,
            "robot_type": self.spec.robot_type, "splits": {"train": f"0:{episodes}"},
        }

    def close(self) -> None:
        """Remove the staging directory (an episode in progress is lost, by design)."""
        shutil.rmtree(self.staging, ignore_errors=True)


__all__ = [
    "CODEBASE_VERSION",
    "MAX_EPISODE_S",
    "DatasetSpec",
    "DatasetWriteError",
    "DatasetWriter",
    "Episode",
    "VideoSpec",
    "next_file",
    "pyarrow",
    "write_failed",
]


def check_compatible(ex: Existing, w: DatasetWriter) -> None:
    """Refuse to append a recording that is not like the dataset, naming what differs."""
    where = str(ex.root)
    hint = "record into a new directory, or with the dataset's settings; nothing was written"
    if ex.info.get("robot_type") != w.spec.robot_type:
        raise ConfigError(f"the dataset is of robot type {ex.info.get('robot_type')!r}, this "
                          f"recording {w.spec.robot_type!r}", path=where, hint=hint)
    if ex.info.get("fps") != w.spec.fps:
        raise ConfigError(f"the dataset is at {ex.info.get('fps')!r} fps, this recording at "
                          f"{w.spec.fps}", path=where, hint=hint)
    diff = differs(ex.info.get("features") or {}, w.features)
    if diff:
        raise ConfigError(f"the dataset's features differ: {diff}", path=where, hint=hint)
    mine = dict(w.spec.armctl)
    if ex.armctl is None:
        raise ConfigError("the dataset does not say in which units it holds its joints (no "
                          "meta/armctl.json: not written by armctl)", path=where,
                          hint="record into a new directory")
    for key in ("units", "modes"):
        if ex.armctl.get(key) != mine.get(key):
            raise ConfigError(f"the dataset's joints are in {key} {ex.armctl.get(key)!r}, this "
                              f"recording's in {mine.get(key)!r}", path=where,
                              hint="pass the dataset's units, or record into a new directory",
                              param="units")
