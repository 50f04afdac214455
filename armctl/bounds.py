"""The sane range of every kind of number a user gives armctl, defined once.

A number from the command line, a config file or a LeRobot import is checked where it is parsed,
against the range of its kind, before anything computes with it: ``1e308`` mm/s overflows the
planner, ``1e-300`` mm/s plans a move that lasts longer than the universe, ``-1e308`` degrees
overflows the tick conversion. These ranges are deliberately wide (they catch typos and
nonsense, not unusual arms); the physical limits (a joint's range, the servo's encoder, the
configured speeds) are checked later, by the code that knows them.

``config.py`` and the CLI's option callbacks both use the same ``Bound`` for the same kind of
value, so ``tip_speed_mm_s`` and ``--speed`` refuse the same numbers with the same words.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Bound:
    """A kind of number: its unit and the closed range ``lo..hi`` it must lie in.

    ``positive``: ``lo`` itself is excluded (a speed of 0 is no speed)."""

    unit: str
    lo: float
    hi: float
    positive: bool = False
    integer: bool = False

    def problem(self, value: object) -> str | None:
        """None for a usable value, else what is wrong with it, as a phrase for a message."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"expected {'an integer' if self.integer else 'a number'}, got {value!r}"
        if self.integer and not isinstance(value, int):
            return f"expected an integer, got {value!r}"
        if isinstance(value, float) and not math.isfinite(value):
            return f"must be a finite number, not {value!r}"
        unit = f" {self.unit}" if self.unit else ""
        if value <= 0 <= self.lo and (self.positive or self.lo > 0):
            return f"must be positive ({self.describe()}), not {_show(value)}"
        if self.positive and value <= self.lo:
            return f"must be above {_show(self.lo)}{unit}, not {_show(value)}"
        if not self.lo <= value <= self.hi:
            return f"must be {self.describe()}, not {_show(value)}"
        return None

    def describe(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if self.positive:
            return f"above {_show(self.lo)} and at most {_show(self.hi)}{unit}"
        return f"between {_show(self.lo)} and {_show(self.hi)}{unit}"


def _show(value: float) -> str:
    """A number as the user would write it (no 1e+308 surprises for ordinary values)."""
    if isinstance(value, int) and abs(value) < 10**12:
        return str(value)
    v = float(value)
    if v.is_integer() and abs(v) < 1e12:
        return str(int(v))
    return f"{v:.6g}"


# --- lengths and positions -------------------------------------------------------------------
#: a segment of the arm (geometry.segments_mm)
SEGMENT_MM = Bound("mm", 1.0, 10_000.0)
#: a signed offset of the arm's geometry (geometry.shoulder_height_mm)
OFFSET_MM = Bound("mm", -10_000.0, 10_000.0)
#: a radius (workspace keep-out cylinders)
RADIUS_MM = Bound("mm", 0.0, 10_000.0, positive=True)

# --- angles ----------------------------------------------------------------------------------
#: a joint angle or range end (min_deg, max_deg, rest pose, gripper open/closed); ten turns is
#: beyond any servo's encoder, which the config check then enforces exactly
ANGLE_DEG = Bound("deg", -3600.0, 3600.0)
#: the per-control-period cap under the planner (motion.max_step_deg)
STEP_DEG = Bound("deg", 0.01, 180.0)
#: what is kept clear of each recorded end of a joint's range (range_margin_deg)
RANGE_MARGIN_DEG = Bound("deg", 0.0, 10.0)
#: one key press of interactive jogging (jog --step, motion.jog_step_max_deg)
JOG_STEP_DEG = Bound("deg", 0.01, 45.0)
#: how close to its goal a joint counts as arrived (motion.arrival_tolerance_deg)
TOLERANCE_DEG = Bound("deg", 0.01, 90.0)

# --- speeds and times ------------------------------------------------------------------------
#: the tip's Cartesian speed (--speed, motion.tip_speed_mm_s): 0.1 mm/s is a crawl, 5 m/s is
#: beyond any hobby arm
TIP_SPEED_MM_S = Bound("mm/s", 0.1, 5_000.0)
#: a joint's speed limit (max_speed_deg_s)
JOINT_SPEED_DEG_S = Bound("deg/s", 0.1, 10_000.0)
#: a joint's acceleration limit (max_accel_deg_s2)
JOINT_ACCEL_DEG_S2 = Bound("deg/s^2", 0.1, 1_000_000.0)
#: the control loop's rate (motion.control_hz)
CONTROL_HZ = Bound("Hz", 1.0, 1000.0)
#: a move's duration (--duration); motion.max_move_s is the configurable limit below this one
DURATION_S = Bound("s", 0.0, 3600.0, positive=True)
#: the longest move armctl plans (motion.max_move_s)
MAX_MOVE_S = Bound("s", 1.0, 3600.0)
#: how long to wait for arrival after the last step (motion.arrival_timeout_s)
TIMEOUT_S = Bound("s", 0.01, 600.0)

# --- teleoperation ---------------------------------------------------------------------------
#: how long a teleop or recording session may be asked to last (--seconds, ``Teleop.run``):
#: a week is beyond any session
SESSION_S = Bound("s", 0.0, 7 * 24 * 3600.0, positive=True)
#: the leader's silence before the follower holds (teleop.leader_timeout_ms,
#: --leader-timeout-ms, ``Teleop(leader_timeout=...)`` in seconds)
LEADER_TIMEOUT_MS = Bound("ms", 1.0, 10_000.0)
#: how far inside its usable range a saturated follower joint stops (teleop.margin_deg)
TELEOP_MARGIN_DEG = Bound("deg", 0.0, 20.0)
#: a follower joint's scale of its leader joint's angle (teleop.joints.NAME.scale)
TELEOP_SCALE = Bound("", -10.0, 10.0)
#: an offset added to it (teleop.joints.NAME.offset_deg)
TELEOP_OFFSET_DEG = Bound("deg", -360.0, 360.0)

# --- recordings and datasets -----------------------------------------------------------------
#: a LeRobot dataset's frame rate (--fps; its info.json holds an integer)
DATASET_FPS = Bound("fps", 1, 1000, integer=True)
#: replay's pace factor (--speed; 1 is the recorded pace)
REPLAY_SPEED = Bound("", 0.05, 10.0)

# --- servos and buses ------------------------------------------------------------------------
#: encoder ticks per turn (ticks_per_turn)
TICKS_PER_TURN = Bound("ticks", 16.0, float(2**24))
#: a serial bus speed (bus.baudrate, --baudrate)
BAUDRATE = Bound("bit/s", 1200, 20_000_000, integer=True)
#: a servo id as the protocols allow it
SERVO_ID = Bound("", 0, 252, integer=True)
#: retries of a failed bus transaction (bus.retries, and ``Bus(retries=...)``): past ten, a
#: bus that fails that often is broken, and a move would stall for seconds at each failure
RETRIES = Bound("", 0, 10, integer=True)
#: a USB adapter's latency timer (bus.latency_ms); the kernel's own range
LATENCY_MS = Bound("ms", 0.0, 255.0)

__all__ = [
    "ANGLE_DEG",
    "BAUDRATE",
    "CONTROL_HZ",
    "DATASET_FPS",
    "DURATION_S",
    "JOG_STEP_DEG",
    "JOINT_ACCEL_DEG_S2",
    "JOINT_SPEED_DEG_S",
    "LATENCY_MS",
    "LEADER_TIMEOUT_MS",
    "MAX_MOVE_S",
    "OFFSET_MM",
    "RADIUS_MM",
    "RANGE_MARGIN_DEG",
    "REPLAY_SPEED",
    "RETRIES",
    "SEGMENT_MM",
    "SERVO_ID",
    "SESSION_S",
    "STEP_DEG",
    "TELEOP_MARGIN_DEG",
    "TELEOP_OFFSET_DEG",
    "TELEOP_SCALE",
    "TICKS_PER_TURN",
    "TIMEOUT_S",
    "TIP_SPEED_MM_S",
    "TOLERANCE_DEG",
    "Bound",
]
