"""The workspace check of a stream's every control step, fast enough for teleop's rate.

A planned move checks its whole path before the first byte (``Planner.check_workspace``). A
stream (``armctl.arm.follow``: teleop, ``arm.follow()``, ``jog --cartesian``) learns its next
goal only one control period ahead, so each goal is checked on its own, just before it is
written: the ramp's steps between two poses that are both inside the workspace are joint-space
steps, and the tip between them can dip below the floor (issue 19 measured 25.6 mm) or a link
sweep through a keep-out. Checking only the targets left that hole open.

The points checked are the planner's (``armctl.plan.workspace.chain_points``: every moving
frame and points along every link at most ``link_step`` apart), computed from the kinematic
model's own ``fk_frames_batch`` (no link length is written here: the geometry is the model's).
What makes it fast (~40 us a step for an SO-101 instead of ~170 us for the planner's one-pose
check): the points along the links are a fixed weighted sum of the frames
(``workspace.point_weights``), so they are one matrix product, and no label is formatted unless
a step is refused; the refusal itself is then worded by the planner's own check, on the same
points, so the message names the point and the limit as for a planned move.

The same rule as a planned move for a pose that starts in violation (an arm resting a hair into
the table by model error): measured against where the stream started (``start``), a point may
stay as deep or come out, never go deeper.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from armctl.errors import WorkspaceError
from armctl.plan.workspace import TOL, check, point_weights

if TYPE_CHECKING:
    from collections.abc import Sequence

    from armctl.plan.model import ArmModel
    from armctl.plan.workspace import FloatArray, Workspace


class WorkspaceGuard:
    """One arm's workspace, checked one posture at a time (``for_model``: None without one)."""

    def __init__(self, model: ArmModel, ws: Workspace) -> None:
        self.model = model
        self.ws = ws
        self._idx = model.chain_idx
        self._fk = model.kinematics.fk_frames_batch
        rest = np.array([[model.rest_pose[n] for n in model.chain_names]])
        self._weights = point_weights(self._fk(rest)[0], model.first_moving_frame,
                                      ws.link_step)
        self._allowed: FloatArray | None = None  # per point and limit: the start's depth, >= 0
        self._start_q: np.ndarray | None = None
        # the weights assume rigid links (true of every serial chain armctl models); a model
        # whose frames are not (a future one) gets the planner's own points, slower but the same
        probe = 0.5 * (model.joints.lower + model.joints.upper) + 0.1
        planned = model.workspace_points(model.chain_angles_batch(probe)).xyz[0]
        self.fast = True  # (for the probe's own points, next line)
        mine = self.points(probe)
        #: True: one posture's points are one matrix product of its frames (else the planner's)
        self.fast = mine.shape == planned.shape and bool(np.allclose(mine, planned, atol=1e-12))

    @classmethod
    def for_model(cls, model: ArmModel) -> WorkspaceGuard | None:
        ws = model.workspace
        if ws is None or ws.empty:
            return None
        return cls(model, ws)

    def points(self, q: Sequence[float] | np.ndarray) -> FloatArray:
        """The checked points (P, d) of one full joint vector (rad, ``model.names`` order), in
        ``chain_points``' order."""
        chain = np.asarray(q, dtype=float)[self._idx][None, :]
        if not self.fast:
            slow: FloatArray = self.model.workspace_points(chain).xyz[0]
            return slow
        pts: FloatArray = self._weights @ self._fk(chain)[0]
        return pts

    def start(self, q: Sequence[float] | np.ndarray) -> None:
        """Where the stream starts: a point already past a limit there may go no deeper."""
        self._start_q = np.array(q, dtype=float)
        self._allowed = np.maximum(self.ws.depths(self.points(q)), 0.0)

    def posture_ok(self, q: Sequence[float] | np.ndarray) -> bool:
        """A target: every point inside (strictly, as ``Planner.check_posture_workspace``)."""
        return not bool((self.ws.depths(self.points(q)) > TOL).any())

    def step_ok(self, q: Sequence[float] | np.ndarray) -> bool:
        """A goal about to be written: no point past a limit, or deeper than at the stream's
        start (``start``)."""
        d = self.ws.depths(self.points(q))
        allowed = self._allowed
        return not bool(((d > TOL) if allowed is None else (d - allowed > TOL)).any())

    def posture_problem(self, q: Sequence[float] | np.ndarray, where: str) -> str | None:
        """``posture_ok``, with the refusal's wording (``where`` says what the pose is: "at the
        leader's pose"), or None."""
        return None if self.posture_ok(q) else self.reason(q, where, from_start=False)

    def step_problem(self, q: Sequence[float] | np.ndarray, where: str) -> str | None:
        """``step_ok``, with the refusal's wording, or None."""
        return None if self.step_ok(q) else self.reason(q, where, from_start=True)

    def reason(self, q: Sequence[float] | np.ndarray, where: str, *, from_start: bool) -> str:
        """Why a pose ``*_ok`` refused is refused: the planner's own check on the planner's own
        points, for its wording (only for a refusal, and only when somebody reads it: the labels
        cost ~100 us). ``from_start``: a step (measured against the stream's start)."""
        m = self.model
        rows = [np.asarray(q, dtype=float)]
        if from_start and self._start_q is not None:
            rows.insert(0, self._start_q)  # row 0: where the stream started (its allowance)
        pts = m.workspace_points(m.chain_angles_batch(np.vstack(rows)))
        try:
            check(self.ws, pts, None, from_start=len(rows) == 2)
        except WorkspaceError as exc:
            return exc.message.replace(" mm, ", f" mm {where}, ", 1)
        # the fast check and the planner's disagree by a rounding (1e-16 m) at a limit
        return f"a point {where} is on the workspace's limit"


__all__ = ["WorkspaceGuard"]
