"""Radians <-> servo ticks, per joint, vectorised over all joints.

This is the only place where the arm's angles meet the servos' numbers: each joint has the ticks
at 0 rad, a direction (+1 / -1: which way the horn turns for a positive angle), a resolution
(ticks per turn, resolved once by ``armctl.plan.model`` from the servo model unless the config
overrides it) and a range. A value outside the range raises ``JointLimitError`` naming the joint.
Nothing is clamped: a clamped command is a command the user did not give.

The formula itself is written once, in ``ticks_per_rad`` / ``ticks_at`` / ``angle_at`` /
``degrees_at`` below: plain arithmetic on floats or numpy arrays, so config parsing (before any
``JointMap`` exists), calibration (whose zero and direction are being found) and the physics
simulation use the same lines as ``JointMap``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from armctl.bus.models import model_by_name  # tables only; no SDK import
from armctl.errors import JointLimitError, UsageError
from armctl.numfmt import apart

# Rounding to whole ticks may put a goal a hair past a range that is itself a whole number of
# degrees; allow this much (well under a tick) before calling it a violation.
_EPS = 1e-9


@dataclass(frozen=True)
class Resolution:
    """A servo's position numbers as a joint uses them."""

    ticks_per_turn: float  # the config's override, else the model's
    tick_min: int  # the encoder's range (the servo model's)
    tick_max: int


def resolution(model_name: str, ticks_per_turn: float | None = None) -> Resolution:
    """The resolution of a joint on servo model ``model_name`` (``ticks_per_turn``: the config's
    override, None for the model's own). Config parsing calls this before any ``JointMap``
    exists, to check a range in ticks."""
    m = model_by_name(model_name)
    return Resolution(float(ticks_per_turn or m.ticks_per_turn), m.position_min, m.position_max)


#: a float, or a numpy array of them (every argument of one call the same kind)
Num = TypeVar("Num", float, np.ndarray)


def ticks_per_rad(ticks_per_turn: float) -> float:
    """A servo's resolution per radian (ticks per turn: the model's, or the config's)."""
    return ticks_per_turn / (2 * math.pi)


def ticks_at(angle: Num, zero: Num, direction: Num, scale: Num) -> Num:
    """Ticks (unrounded) at ``angle`` rad, for a joint with ``zero`` ticks at 0 rad, turning
    ``direction`` (+1 / -1) at ``scale`` ticks per rad (``ticks_per_rad``)."""
    return zero + direction * scale * angle


def angle_at(ticks: Num, zero: Num, direction: Num, scale: Num) -> Num:
    """Radians at ``ticks``; the inverse of ``ticks_at``."""
    return (ticks - zero) / (direction * scale)


def degrees_at(ticks: float, zero: float, direction: float, ticks_per_turn: float) -> float:
    """Degrees at ``ticks``, computed in degrees (360 per turn) so that whole ticks give the
    exact degrees a person reads and a calibration records (1024 of 4096 ticks: 90.0)."""
    return (ticks - zero) * direction * 360.0 / ticks_per_turn


def span_degrees(ticks: float, ticks_per_turn: float) -> float:
    """A number of ticks (a span, a slack) in degrees."""
    return degrees_at(ticks, 0.0, 1.0, ticks_per_turn)


@dataclass(frozen=True)
class Joint:
    name: str
    servo_id: int
    zero_ticks: int
    direction: int
    ticks_per_turn: float
    min_rad: float  # the usable range: what a move may command (the stops less the margin)
    max_rad: float
    tick_min: int  # the servo's own position range
    tick_max: int
    stop_min: float | None = None  # the recorded end stops (None: the usable range itself)
    stop_max: float | None = None

    @property
    def ticks_per_rad(self) -> float:
        return ticks_per_rad(self.ticks_per_turn)

    def ticks(self, angle: float) -> float:
        """Ticks (unrounded, unchecked) at ``angle`` rad."""
        return ticks_at(float(angle), float(self.zero_ticks), float(self.direction),
                        self.ticks_per_rad)

    def angle(self, ticks: float) -> float:
        """Radians at ``ticks``."""
        return angle_at(float(ticks), float(self.zero_ticks), float(self.direction),
                        self.ticks_per_rad)

    def degrees(self, ticks: float) -> float:
        """Degrees at ``ticks`` (see ``degrees_at``)."""
        return degrees_at(ticks, self.zero_ticks, self.direction, self.ticks_per_turn)

    @property
    def stops(self) -> tuple[float, float]:
        lo = self.min_rad if self.stop_min is None else self.stop_min
        hi = self.max_rad if self.stop_max is None else self.stop_max
        return lo, hi


def _apart(value: float, *limits: float) -> list[str]:
    """``value`` and ``limits`` in degrees, with the decimals that show the value apart."""
    v = math.degrees(value)
    ls = [math.degrees(x) for x in limits]
    d = apart(v, ls)
    return [f"{x:.{d}f}" for x in (v, *ls)]


class JointMap:
    """An ordered set of joints; arrays are in this order."""

    def __init__(self, joints: Sequence[Joint]) -> None:
        if not joints:
            raise ValueError("a JointMap needs at least one joint")
        self.joints = tuple(joints)
        self.names = tuple(j.name for j in joints)
        self.ids = tuple(j.servo_id for j in joints)
        self.zero = np.array([j.zero_ticks for j in joints], dtype=float)
        self.sign = np.array([j.direction for j in joints], dtype=float)
        self.scale = np.array([j.ticks_per_rad for j in joints], dtype=float)
        self.lower = np.array([j.min_rad for j in joints], dtype=float)
        self.upper = np.array([j.max_rad for j in joints], dtype=float)
        self.tick_lo = np.array([j.tick_min for j in joints], dtype=float)
        self.tick_hi = np.array([j.tick_max for j in joints], dtype=float)
        self.stop_lo = np.array([j.stops[0] for j in joints], dtype=float)
        self.stop_hi = np.array([j.stops[1] for j in joints], dtype=float)

    def __len__(self) -> int:
        return len(self.joints)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise UsageError(
                f"no joint named {name!r}", hint=f"joints are: {', '.join(self.names)}"
            ) from None

    def subset(self, names: Sequence[str]) -> JointMap:
        return JointMap([self.joints[self.index(n)] for n in names])

    # ------------------------------------------------------------------ checks
    def _range_text(self, j: Joint, value: float) -> str:
        v, lo, hi = _apart(value, j.min_rad, j.max_rad)
        text = f"{v} deg{{where}}, outside its range {lo}..{hi} deg"
        s_lo, s_hi = j.stops
        if (s_lo, s_hi) != (j.min_rad, j.max_rad):
            margin = math.degrees(max(j.min_rad - s_lo, s_hi - j.max_rad))
            text += f" (its recorded stops less a {margin:g} deg margin)"
        return text

    def check(self, angles: np.ndarray, start: np.ndarray | None = None) -> None:
        """Raise ``JointLimitError`` for the first joint (of the first row) out of range.

        ``angles`` is (n,) or (steps, n); non-finite values are violations too. ``start``
        (where the servos are, already checked by ``check_present``): a joint resting a hair
        outside its usable range may stay there or move back in, never further out.
        """
        a = np.atleast_2d(np.asarray(angles, dtype=float))
        lower, upper = self.lower, self.upper
        if start is not None:
            q0 = np.asarray(start, dtype=float)
            ok = np.isfinite(q0)
            lower = np.where(ok, np.minimum(lower, np.where(ok, q0, 0.0)), lower)
            upper = np.where(ok, np.maximum(upper, np.where(ok, q0, 0.0)), upper)
        bad = ~np.isfinite(a) | (a < lower - _EPS) | (a > upper + _EPS)
        if bad.any():
            row, col = (int(v[0]) for v in np.nonzero(bad))
            j = self.joints[col]
            value = a[row, col]
            where = f" at step {row} of {a.shape[0]}" if a.shape[0] > 1 else ""
            if not math.isfinite(value):
                msg = f"joint {j.name!r}: angle is not a finite number{where}"
            else:
                msg = f"joint {j.name!r} would go to " + self._range_text(j, value).format(
                    where=where)
            raise JointLimitError(msg, joint=j.name)

    def check_present(self, present: np.ndarray, slack_ticks: float = 2.0) -> None:
        """Where the servos are must be where the config says they can be, before any planning.

        Inside the recorded stops (plus ``slack_ticks``: a servo driven to a limit can rest a
        tick or two past it, encoder quantisation) is fine, even inside the margin: such a
        joint does not block moves of the others, and may be moved back in. Further out, or
        outside the encoder, the arm is not what the config describes (a slipped horn, a
        swapped servo, a wrong calibration): refuse, naming the joint.
        """
        q = np.asarray(present, dtype=float)
        slack = slack_ticks / self.scale
        ticks = self.raw_ticks(np.where(np.isfinite(q), q, 0.0))
        bad = (~np.isfinite(q) | (q < self.stop_lo - slack) | (q > self.stop_hi + slack)
               | (ticks < self.tick_lo - 0.5) | (ticks > self.tick_hi + 0.5))
        if bad.any():
            k = int(np.nonzero(bad)[0][0])
            j = self.joints[k]
            v = float(q[k])
            if not math.isfinite(v):
                msg = f"joint {j.name!r}: its position reads as no number"
            else:
                vs, lo, hi = _apart(v, *j.stops)
                msg = (f"joint {j.name!r} is at {vs} deg, outside its range {lo}..{hi} deg "
                       f"(its recorded end stops) by more than {slack_ticks:g} ticks")
            raise JointLimitError(
                msg,
                joint=j.name,
                hint="turn it back into range by hand (armctl torque off), or recalibrate",
            )

    # ------------------------------------------------------------------ conversions
    def to_ticks(self, angles: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
        """Angles (n,) or (steps, n) in radians -> integer ticks, after checking every value
        (``start``: see ``check``)."""
        a = np.asarray(angles, dtype=float)
        self.check(a, start)
        ticks = np.rint(self.raw_ticks(a))
        outside = np.atleast_2d((ticks < self.tick_lo) | (ticks > self.tick_hi)).any(axis=0)
        if outside.any():
            # A range that maps outside the servo's encoder is a config error caught at load
            # time; this is the last line of defence, never expected to fire.
            col = int(np.argmax(outside))
            raise JointLimitError(
                f"joint {self.names[col]!r}: goal outside the servo's position range",
                joint=self.names[col],
            )
        return ticks.astype(np.int64)

    def hold_ticks(self, present: np.ndarray, slack_ticks: float = 2.0) -> dict[int, int]:
        """Goals that hold the servos where they are (``present``, radians): exactly there,
        even a hair outside the usable range (holding moves nothing); refused (see
        ``check_present``) when the arm is not where the config says it can be."""
        q = np.asarray(present, dtype=float)
        self.check_present(q, slack_ticks)
        ticks = np.clip(np.rint(self.raw_ticks(q)), self.tick_lo, self.tick_hi)
        return {sid: int(t) for sid, t in zip(self.ids, ticks, strict=True)}

    def raw_ticks(self, angles: np.ndarray) -> np.ndarray:
        """Angles (n,) or (steps, n) -> ticks, unrounded and unchecked: for where the servos
        already are (a plan's first row, a simulated horn), never for a goal to send."""
        return ticks_at(np.asarray(angles, dtype=float), self.zero, self.sign, self.scale)

    def to_angles(self, ticks: np.ndarray | Sequence[int]) -> np.ndarray:
        return angle_at(np.asarray(ticks, dtype=float), self.zero, self.sign, self.scale)

    def gains(self) -> tuple[list[float], list[float]]:
        """(zero ticks, ticks per rad with the direction's sign) per joint, as Python floats:
        for loops that convert one value at a time, where numpy's per-call cost would dominate
        (``ticks = zero + gain * angle``, the formula of ``ticks_at``)."""
        return self.zero.tolist(), (self.sign * self.scale).tolist()

    def ticks_dict(self, angles: np.ndarray) -> dict[int, int]:
        ticks = self.to_ticks(angles)
        return {sid: int(t) for sid, t in zip(self.ids, ticks, strict=True)}

    def angles_from_dict(self, ticks: Mapping[int, int]) -> np.ndarray:
        return self.to_angles([ticks[sid] for sid in self.ids])

    def tick_step(self) -> np.ndarray:
        """One tick, in radians, per joint (the resolution a tolerance cannot go below)."""
        return 1.0 / self.scale
