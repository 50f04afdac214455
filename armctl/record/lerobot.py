"""Recordings (``armctl record``'s CSV takes) as a LeRobot v3.0 dataset: one episode a take, in
LeRobot's units (``armctl export-lerobot TAKE.csv... OUTDIR``).

A take's rows come when the loop wrote them; a dataset's frames are at exactly k / fps
(LeRobot checks the spacing). Each frame takes the take's sample nearest to its time, so every
value is a reading the servo gave (in ticks, exactly what LeRobot's ``so101_follower`` would have
normalised), never an interpolation between two. ``observation.state`` is the follower's
reading; ``action`` what it was told: the leader's angles during teleop (held inside the
follower's range, as teleop holds the follower there), or, hand-guided, the next frame's state.

Every angle is checked before it is converted: finite, on the servo's encoder and inside the
arm's recorded end stops (2 ticks of slack, as ``JointMap.check_present``); a take of another
arm, or a corrupted one, is refused naming the joint and the sample. The units and the
calibration: ``armctl.record.units``; the files: ``armctl.record.dataset``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl import bounds
from armctl.calibration.lerobot_export import lerobot_calibration
from armctl.errors import ConfigError
from armctl.plan.model import joint_map
from armctl.record.dataset import (
    MAX_EPISODE_S,
    DatasetSpec,
    DatasetWriter,
    Episode,
    write_failed,
)
from armctl.record.take import LEADER_PREFIX, Recording, load
from armctl.record.units import unit_map

if TYPE_CHECKING:
    from armctl.config.loader import ArmConfig
    from armctl.record.units import UnitMap, Units

DEFAULT_FPS = 30
DEFAULT_TASK = "teleoperated with armctl"
#: the most frames an exported episode may have: MAX_EPISODE_S at 1000 fps
MAX_FRAMES = int(MAX_EPISODE_S * 1000) + 1


def frame_count(last_time: float, fps: int, path: str | None = None) -> int:
    """How many frames the grid k / fps up to ``last_time`` (s) has; refused (before anything
    is allocated) past what an episode may hold, and for a time that is no number."""
    t = float(last_time)
    if not math.isfinite(t) or t < 0 or t > MAX_EPISODE_S:
        raise ConfigError(f"the take lasts {t:.4g} s, more than the {MAX_EPISODE_S:.0f} s an "
                          "episode may (LeRobot's float32 timestamps hold k/fps to 1e-4 s only "
                          "below 1024 s)", path=path, hint="cut it into shorter takes")
    return math.floor(t * fps + 1e-9) + 1


def nearest_rows(times: np.ndarray, fps: int) -> np.ndarray:
    """For each frame k, the row whose time is nearest to k / fps (the earlier on a tie)."""
    n = frame_count(float(times[-1]), fps)
    grid = np.arange(n) / fps
    right = np.searchsorted(times, grid, side="left").clip(0, len(times) - 1)
    left = (right - 1).clip(0, len(times) - 1)
    take_left = np.abs(grid - times[left]) <= np.abs(times[right] - grid)
    out: np.ndarray = np.where(take_left, left, right)
    return out


def checked_ticks(cfg: ArmConfig, angles: np.ndarray, what: str, path: str | None,
                  slack_ticks: float = 2.0) -> np.ndarray:
    """Angles (rad, (frames, n), the config's joint order) -> integer ticks, each checked:
    inside the recorded end stops (with ``slack_ticks``) and on the encoder."""

    jm = joint_map(cfg.joints)
    a = np.asarray(angles, dtype=np.float64)
    slack = slack_ticks / jm.scale
    finite = np.isfinite(a)
    bad = ~finite | (a < jm.stop_lo - slack) | (a > jm.stop_hi + slack)
    ticks = np.rint(jm.raw_ticks(np.where(finite, a, 0.0)))
    bad |= (ticks < jm.tick_lo) | (ticks > jm.tick_hi)
    if bad.any():
        row, col = (int(v[0]) for v in np.nonzero(bad))
        j = jm.joints[col]
        lo, hi = (math.degrees(x) for x in j.stops)
        v = a[row, col]
        said = "no finite number" if not math.isfinite(v) else f"{math.degrees(v):.6g} deg"
        raise ConfigError(f"{what} of {j.name!r} at frame {row} is {said}, outside its range "
                          f"{lo:g}..{hi:g} deg", path=path,
                          hint="not a take of this arm (--config), or a corrupted one; "
                               "nothing was written")
    return ticks


def episode_from_take(cfg: ArmConfig, um: UnitMap, rec: Recording, lead: Recording | None,
                      fps: int, task: str) -> Episode:
    where = str(rec.path) if rec.path else None
    names = [j.name for j in cfg.joints]
    rows = nearest_rows(rec.times, fps)
    state_ticks = checked_ticks(cfg, rec.for_joints(names)[rows], "the follower's angle",
                                where)
    if lead is not None and lead.names:
        jm = joint_map(cfg.joints)
        q = lead.for_joints(names)[rows]
        if not np.isfinite(q).all():
            raise ConfigError("the leader's angles are not all finite", path=where)
        goal = np.clip(q, jm.stop_lo, jm.stop_hi)  # as teleop held the follower
        action_ticks = checked_ticks(cfg, goal, "the leader's angle", where)
    else:
        action_ticks = np.vstack([state_ticks[1:], state_ticks[-1:]])
    return Episode(state=um.from_ticks(state_ticks), action=um.from_ticks(action_ticks),
                   task=task)


def spec_for(cfg: ArmConfig, um: UnitMap, fps: int,
             cameras: dict[str, Any] | None = None) -> DatasetSpec:
    return DatasetSpec(fps=fps, robot_type=um.robot_type, joint_names=tuple(um.feature_names),
                       cameras=cameras or {},
                       armctl={"units": um.units, "modes": um.modes, "arm": cfg.name,
                               "calibration": lerobot_calibration(cfg)})


def export(recordings: Sequence[str | Path], outdir: str | Path, *, cfg: ArmConfig,
           fps: int = DEFAULT_FPS, task: str = DEFAULT_TASK, robot_type: str | None = None,
           units: Units = "range") -> dict[str, Any]:
    """Each take an episode of the dataset at ``outdir`` (created, or appended to when it is
    a dataset of the same arm, units and fps). Every take is loaded and checked before the
    first episode is written; returns a summary."""

    problem = bounds.DATASET_FPS.problem(fps)  # as the CLI's --fps checks it first
    if problem:
        raise ConfigError(f"the dataset's frame rate (fps) {problem}",
                          hint="LeRobot's info.json holds an integer fps")
    if not task.strip():
        raise ConfigError("task must not be empty", hint="describe what was done, in words",
                          param="task")
    if not recordings:
        raise ConfigError("no take to export")
    um = unit_map(cfg, robot_type, units)
    episodes = []
    for path in recordings:
        rec = load(path)
        frame_count(float(rec.times[-1]), fps, str(rec.path))
        lead = load(path, LEADER_PREFIX)
        episodes.append(episode_from_take(cfg, um, rec, lead if lead.names else None, fps,
                                          task))
    writer = DatasetWriter(outdir, spec_for(cfg, um, fps))
    try:
        indices = [writer.commit(ep) for ep in episodes]
    except OSError as exc:
        raise write_failed(exc, writer.root, writer.committed) from None
    finally:
        writer.close()
    return {"dataset": str(writer.root), "episodes": indices,
            "total_episodes": writer.total_episodes, "total_frames": writer.total_frames,
            "frames": [ep.frames for ep in episodes], "fps": fps, "units": um.units,
            "codebase_version": "v3.0"}


__all__ = ["DEFAULT_FPS", "DEFAULT_TASK", "episode_from_take", "export", "frame_count",
           "nearest_rows", "spec_for"]
