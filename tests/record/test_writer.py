"""The v3.0 writer on its own, over a space of runs (Hypothesis): any sequence of runs of
episodes (lengths, tasks, appends) reads back with the independent reader, whose stats
recomputed from every row match the aggregated ``meta/stats.json``."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armctl.record.dataset import DatasetSpec, DatasetWriter, Episode
from tests.record.v30 import check

pytest.importorskip("pyarrow", reason="needs the lerobot extra")

NAMES = ("a.pos", "b.pos", "c.pos")
TASKS = ("pick", "place", "wave the arm")


@st.composite
def runs(draw: Any) -> list[list[tuple[int, str, int]]]:
    """Runs of (frames, task, seed) episodes."""
    return draw(st.lists(st.lists(st.tuples(st.integers(1, 40), st.sampled_from(TASKS),
                                            st.integers(0, 2**31)), min_size=1, max_size=3),
                         min_size=1, max_size=3))


@given(plan=runs(), fps=st.sampled_from([10, 30, 50]))
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_any_runs_read_back(plan: list[list[tuple[int, str, int]]], fps: int) -> None:
    tmp = Path(tempfile.mkdtemp())
    try:
        root = tmp / "ds"
        spec = DatasetSpec(fps=fps, robot_type="x", joint_names=NAMES,
                           armctl={"units": "range", "modes": {}})
        written: list[np.ndarray] = []
        tasks_seen: list[str] = []
        for run in plan:
            w = DatasetWriter(root, spec)
            try:
                for n, task, seed in run:
                    rng = np.random.default_rng(seed)
                    state = rng.uniform(-100, 100, (n, 3)).astype(np.float32)
                    w.commit(Episode(state=state, action=-state, task=task))
                    written.append(state)
                    if task not in tasks_seen:
                        tasks_seen.append(task)
            finally:
                w.close()
        read = check(root, decode_videos=False)
        assert read.info["total_episodes"] == sum(len(r) for r in plan)
        assert np.array_equal(read.data["observation.state"], np.vstack(written))
        assert np.array_equal(read.data["action"], -np.vstack(written))
        assert [read.tasks[i] for i in range(len(read.tasks))] == tasks_seen
        assert not [p for p in tmp.iterdir() if ".staging-" in p.name]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def test_non_finite_or_float32_overflowing_values_are_refused(tmp_path: Path) -> None:
    from armctl.errors import ConfigError

    w = DatasetWriter(tmp_path / "ds", DatasetSpec(fps=30, robot_type=None, joint_names=NAMES))
    try:
        for bad in (np.inf, np.nan, 1e39):
            state = np.zeros((3, 3))
            state[1, 2] = bad
            with pytest.raises(ConfigError, match="not finite float32"):
                w.commit(Episode(state=state, action=state, task="t"))
        assert not (tmp_path / "ds").exists()
    finally:
        w.close()
