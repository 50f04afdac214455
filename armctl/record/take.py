"""Recordings: timestamped joint angles in a CSV file, and replaying them within the arm's limits.

Format: CSV with one header row, ``t_s`` (seconds since the start) then one column per joint
angle, named ``<joint>_deg`` (degrees); a teleop recording adds the leader's angles as
``leader_<joint>_deg``. Why CSV rather than Parquet: every tool opens it (a spreadsheet,
pandas, numpy, R, a text editor), it is written row by row as the session goes (nothing is lost
to a buffer that a Parquet writer keeps until the end), and it needs no dependency. At 50 rows a
second of six angles it is about 3 kB/s.

The file appears only when the recording is finished: rows go to a temporary file beside it,
which is fsynced and renamed into place at the end (after Ctrl-C too), so a reader never sees
half a file and a crash never leaves a truncated one under the real name.

Replay (``plan_replay``) reads a recording back, refuses it whole if a sample is outside a
joint's range or the arm's workspace (naming the first one), re-times it so that no joint
exceeds its speed or acceleration limit (slowing down only where the recording was faster than
the arm may go), resamples it at the control rate and checks it like any planned move.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from armctl.errors import ConfigError, JointLimitError, MotionError, WorkspaceError
from armctl.plan import motion as motion

if TYPE_CHECKING:
    from armctl.arm.core import Arm, Plan

TIME_COLUMN = "t_s"
LEADER_PREFIX = "leader_"


def columns(names: Sequence[str], prefix: str = "") -> list[str]:
    return [f"{prefix}{n}_deg" for n in names]


class Recorder:
    """Rows streamed to a temporary file, renamed to ``path`` by ``commit``."""

    def __init__(self, path: str | Path, header: Sequence[str]) -> None:
        self.path = Path(path)
        directory = self.path.parent if str(self.path.parent) else Path(".")
        if not directory.is_dir():
            raise ConfigError("cannot record: the directory does not exist",
                              path=str(self.path))
        if self.path.is_dir():
            raise ConfigError("cannot record: that is a directory", path=str(self.path),
                              hint="give a file name, e.g. take1.csv")
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp",
                                       dir=directory)
        except OSError as exc:
            raise ConfigError(f"cannot record there: {exc.strerror}", path=str(self.path),
                              hint="choose a directory you may write to") from None
        self._tmp = Path(tmp)
        self._fh: io.TextIOWrapper | None = os.fdopen(fd, "w", encoding="utf-8", newline="")
        self._csv = csv.writer(self._fh, lineterminator="\n")
        self._csv.writerow([TIME_COLUMN, *header])
        self.width = len(header)
        self.rows = 0

    def add(self, t: float, degrees: Sequence[float]) -> None:
        if len(degrees) != self.width:
            raise ValueError("row width does not match the header")
        try:
            self._csv.writerow([f"{t:.4f}", *(f"{v:.3f}" for v in degrees)])
        except OSError as exc:  # a full disk: nothing half-written under the real name
            self.abort()
            raise ConfigError(f"cannot write the recording: {exc.strerror}",
                              path=str(self.path)) from None
        self.rows += 1

    def commit(self) -> Path:
        fh = self._fh
        if fh is None:
            return self.path
        self._fh = None
        fh.flush()
        os.fsync(fh.fileno())
        fh.close()
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        fh = self._fh
        self._fh = None
        if fh is not None:
            fh.close()
        with contextlib.suppress(OSError):
            self._tmp.unlink()


@dataclass(frozen=True)
class Recording:
    times: np.ndarray  # (N,) s, strictly increasing
    names: tuple[str, ...]  # joint names, one per angle column (without prefix or unit)
    angles: np.ndarray  # (N, n) rad
    path: Path | None = None

    def for_joints(self, names: Sequence[str]) -> np.ndarray:
        """The (N, len(names)) angles of these joints, refusing a recording without them."""
        missing = [n for n in names if n not in self.names]
        if missing:
            raise ConfigError(
                f"the recording has no column {missing[0]}_deg for joint {missing[0]!r}",
                path=str(self.path) if self.path else None,
                hint=f"its joints are: {', '.join(self.names) or 'none'}; record with this arm",
            )
        return self.angles[:, [self.names.index(n) for n in names]]

    def check_replayable(self, names: Sequence[str]) -> None:
        """What a replay on an arm with these joints needs, checked without the arm (so before
        any port is opened): a column for each joint, and a path (two samples at least)."""
        self.for_joints(names)
        if len(self.times) < 2:
            raise ConfigError("the recording has one sample: there is no path to replay",
                              path=str(self.path) if self.path else None,
                              hint="to go to that pose, use armctl move-joints")


def load(path: str | Path, prefix: str = "") -> Recording:
    """Read and check a recording: header, numbers, time order. ``prefix``: the angle columns
    to take (``LEADER_PREFIX``: the leader's, during teleop; default: the arm's own)."""
    p = Path(path)
    where = str(p)
    try:
        text = p.read_text(encoding="utf-8-sig")  # a spreadsheet may save it with a BOM
    except FileNotFoundError:
        raise ConfigError("recording not found", path=where,
                          hint="check the file name (armctl record FILE makes one)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the recording: {exc}", path=where) from None
    rows = [r for r in csv.reader(io.StringIO(text)) if r]  # blank lines are no samples
    if not rows:
        raise ConfigError("the recording is empty", path=where)
    header = [h.strip() for h in rows[0]]
    if not header or header[0] != TIME_COLUMN:
        raise ConfigError(f"the first column must be {TIME_COLUMN!r}", path=where,
                          hint="a recording starts with a header row: t_s,JOINT_deg,...")
    names = []
    for h in header[1:]:
        if not h.endswith("_deg") or len(h) <= 4:
            raise ConfigError(f"column {h!r} is not JOINT_deg", path=where)
        if h.startswith(LEADER_PREFIX) != bool(prefix):
            continue
        names.append(h[len(prefix): -len("_deg")])
    keep = [i for i, h in enumerate(header)
            if i == 0 or h.startswith(LEADER_PREFIX) == bool(prefix)]
    if len(set(header)) != len(header):
        raise ConfigError("a column name repeats in the header", path=where)
    data = rows[1:]
    if not data:
        raise ConfigError("the recording has a header but no samples", path=where)
    values = np.empty((len(data), len(keep)))
    for r, row in enumerate(data):
        if len(row) != len(header):
            raise ConfigError(f"sample {r + 1} has {len(row)} values, the header "
                              f"{len(header)}", path=where)
        try:
            values[r] = [float(row[i]) for i in keep]
        except ValueError:
            raise ConfigError(f"sample {r + 1} has a value that is not a number",
                              path=where) from None
    if not np.all(np.isfinite(values)):
        r = int(np.nonzero(~np.isfinite(values).all(axis=1))[0][0])
        raise ConfigError(f"sample {r + 1} has a value that is not a finite number", path=where)
    times = values[:, 0]
    if np.any(np.diff(times) <= 0):
        r = int(np.nonzero(np.diff(times) <= 0)[0][0]) + 2
        raise ConfigError(f"sample {r} (t = {times[r - 1]:.4f} s) is not later than the one "
                          "before", path=where, hint="timestamps must increase")
    return Recording(times - times[0], tuple(names), np.radians(values[:, 1:]), p)


# ------------------------------------------------------------------------------------- replay


@dataclass(frozen=True)
class ReplayPlan:
    approach: Plan
    replay: Plan
    recorded_seconds: float  # the recording's own duration, divided by the speed factor
    slowed: bool  # some part had to be slowed down to stay within the limits


def _check_samples(arm: Arm, rec: Recording, angles: np.ndarray) -> None:
    jm = arm.joints
    bad = (angles < jm.lower - 1e-9) | (angles > jm.upper + 1e-9)
    if bad.any():
        row, col = (int(v[0]) for v in np.nonzero(bad))
        j = jm.joints[col]
        raise JointLimitError(
            f"sample {row + 1} (t = {rec.times[row]:.3f} s): joint {j.name!r} at "
            f"{math.degrees(angles[row, col]):.1f} deg is outside its range "
            f"{math.degrees(j.min_rad):.1f}..{math.degrees(j.max_rad):.1f} deg; nothing was sent",
            joint=j.name,
            hint="record within this arm's ranges, or replay on the arm it was recorded with",
        )


def _check_workspace(arm: Arm, rec: Recording, angles: np.ndarray) -> None:
    """Every recorded pose inside the arm's workspace (floor, keep-outs), else refused naming
    the first sample outside, as a range refusal names its sample (the re-timed path is checked
    again by the planner; this says where in the recording)."""
    model = arm.model
    ws = model.workspace
    if ws is None or ws.empty:
        return
    from armctl.plan.workspace import Points, check, violations

    pts = model.workspace_points(model.chain_angles_batch(angles))
    bad = violations(ws, pts.xyz).any(axis=1)
    if not bad.any():
        return
    row = int(np.nonzero(bad)[0][0])
    try:
        check(ws, Points(pts.xyz[row:row + 1], pts.labels), None, from_start=False)
    except WorkspaceError as exc:
        raise WorkspaceError(
            f"sample {row + 1} (t = {rec.times[row]:.3f} s): {exc.message}; nothing was sent",
            point=exc.point, limit=exc.limit, time=float(rec.times[row]),
            position=exc.position,
            hint="record within this arm's workspace, or replay on the arm it was recorded "
                 "with",
        ) from None
    raise AssertionError("a violation that check() does not find")  # pragma: no cover


def retime(times: np.ndarray, angles: np.ndarray, vmax: np.ndarray, amax: np.ndarray,
           dt: float) -> tuple[np.ndarray, np.ndarray, bool, np.ndarray]:
    """Sample times stretched, where needed only, so the path keeps within speed and
    acceleration, then resampled every ``dt``. Returns (times, angles, slowed, knots): knots are
    the recorded samples' own times on the new time line (to say which sample a step is at)."""
    h = np.diff(times).astype(float)
    slowed = False
    if len(h):
        d = np.diff(angles, axis=0)
        for _ in range(200):
            vel = d / h[:, None]
            rv = np.max(np.abs(vel) / vmax, axis=1)
            grow = np.maximum(rv, 1.0)
            if len(h) > 1:
                acc = np.diff(vel, axis=0) / (0.5 * (h[1:] + h[:-1]))[:, None]
                ra = np.sqrt(np.max(np.abs(acc) / amax, axis=1))
                ra = np.maximum(ra, 1.0)
                grow[1:] = np.maximum(grow[1:], ra)
                grow[:-1] = np.maximum(grow[:-1], ra)
            if np.all(grow <= 1.0 + 1e-6):
                break
            slowed = True
            h = h * np.minimum(np.where(grow > 1.0 + 1e-6, grow * 1.01, 1.0), 4.0)
    t_new = np.concatenate([[0.0], np.cumsum(h)])
    k = 1.0
    for _ in range(20):
        total = float(t_new[-1]) * k
        if not total / dt <= motion.MAX_SAMPLES:  # bounded before it is allocated
            raise MotionError(
                f"the replay would last {total:.4g} s: more than the {motion.MAX_SAMPLES} "
                f"control samples at {1 / dt:g} Hz a plan may have; nothing was sent",
                hint="replay part of the recording (cut it into shorter files)")
        n = max(1, math.ceil(total / dt - 1e-9))
        ts = np.linspace(0.0, total, n + 1)
        out = np.array([np.interp(ts, t_new * k, angles[:, j]) for j in range(angles.shape[1])]).T
        out[0], out[-1] = angles[0], angles[-1]
        over = float(motion._overshoot(ts, out, vmax, amax).max()) if len(ts) > 1 else 0.0
        if over <= 1.0 + 1e-6:
            return ts, out, slowed or k > 1.0, t_new * k
        k *= over * 1.02
    raise MotionError("could not time the recording within the joints' limits",
                      hint="the recording is too jerky to replay; try --speed 0.5")


def plan_replay(arm: Arm, rec: Recording, speed: float = 1.0,
                start: np.ndarray | None = None) -> ReplayPlan:
    """The approach from the present pose to the first sample, and the re-timed recording, both
    checked (ranges, workspace, step cap) before anything is sent."""
    if not (math.isfinite(speed) and 0.05 <= speed <= 10.0):
        raise MotionError(f"--speed must be a factor from 0.05 to 10, not {speed}",
                          hint="1 plays at the recorded pace, 0.5 at half")
    rec.check_replayable(arm.names)
    angles = rec.for_joints(arm.names)
    _check_samples(arm, rec, angles)
    _check_workspace(arm, rec, angles)
    # the per-step cap is a limit like the speed: a recording is slowed to keep within it too
    # (a config whose cap is below max_speed / control_hz would otherwise refuse every replay)
    cap = float(arm.config.motion.max_step)
    vmax = np.minimum(arm.vmax, 0.999 * cap / arm.dt)
    times, path, slowed, knots = retime(rec.times / speed, angles, vmax, arm.amax, arm.dt)
    _check_step_cap(arm, rec, times, path, knots, cap)
    q0 = arm.read_vector() if start is None else np.asarray(start, float)
    approach = arm.plan_move_joints(dict(zip(arm.names, angles[0].tolist(), strict=True)),
                                    start=q0)
    tips = np.array([arm.tip(q) for q in path])
    mp = motion.Path(times=times, angles=path, tips=tips)
    replay = arm.planner.finish_plan(mp, "replay", None,
                                     ["slowed where the recording was faster than the "
                                      "limits"] if slowed else [])
    return ReplayPlan(approach, replay, float(rec.times[-1] / speed), slowed)


def _check_step_cap(arm: Arm, rec: Recording, times: np.ndarray, path: np.ndarray,
                    knots: np.ndarray, cap: float) -> None:
    """No step of the re-timed path above the per-step cap, else refused naming the recorded
    sample at the first such step (the planner's own check, run again in ``finish_plan``, names
    the worst step of the re-timed path, not a place in the recording)."""
    jumps = np.abs(np.diff(path, axis=0))
    over = np.nonzero((jumps > cap + 1e-9).any(axis=1))[0]
    if not len(over):
        return
    k = int(over[0])
    j = int(np.argmax(jumps[k]))
    # step k ends at times[k + 1], moving toward the first recorded sample at or after that
    # time on the re-timed line (the stretch is not uniform: the knots, not a scale)
    i = min(int(np.searchsorted(knots, float(times[k + 1]) - 1e-9)), len(rec.times) - 1)
    raise MotionError(
        f"sample {i + 1} (t = {rec.times[i]:.3f} s) of the recording: step {k + 1} of the replay "
        f"would move joint {arm.names[j]!r} by {math.degrees(jumps[k, j]):.1f} deg in one "
        f"control period, above the {math.degrees(cap):.1f} deg cap; nothing was sent",
        hint="the recording jumps there (a lost reading?); cut or smooth it, then replay",
    )
