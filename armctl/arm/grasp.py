"""Grasping: close the gripper until it touches something, then hold it with a bounded force.

Why: a gripper told to "close" onto an object is a position controller whose goal it can never
reach, so it pushes at its full stall torque until its firmware or its motor gives up (the
common way SO-101 gripper servos burn). Here the force is bounded *before* the jaw moves (the
servo's torque limit, its goal current where it has current-based position control, or its goal
PWM on Dynamixel X), so even the instant of contact is at that force; the jaw then closes at a
bounded speed, one goal per control period, while its load and position are read back. Contact
is, for ``CONTACT_CYCLES`` periods in a row, the load past ``contact_load_pct`` (of stall; at most
70 % of the set force) with the jaw no longer moving, or the position ``contact_lag_deg`` behind
the goal. The hold goal is then a little past the
contact (``HOLD_SQUEEZE``), so the set force, not the position error, is what holds the object,
and the servo's current stays at that fraction of its stall current. Opening (``release``)
restores the full limit.

A grasp is bounded in time and refused below a force that can do it (issue 19). A servo whose
duty is limited to a fraction of full output also closes at most that fraction of its no-load
speed (``_reachable_speed``), so at 1 % of stall torque an STS3215 gripper took 80 s to close
and at 1e-9 % forever; and so weak a jaw barely moves at all, so its own friction read as
contact ("caught" at 100 % open with nothing there, on the physical simulation). So the force
must close the gripper's whole travel within ``MAX_CLOSE_S`` at the speed it allows, and be at
least ``MIN_FORCE_PCT`` (``min_force`` says how much that is for an arm; less is refused before
anything is written); and the loop stops at a deadline from the travel and that speed
(``close_time``), whatever the servo does.

A grasp stops like a move (issue 24): the arm's ``on_step`` hook is called once a control step,
after the jaw's read-back and before the next goal, and a ``KeyboardInterrupt`` from it (a
served arm's Stop, ``armctl.remote.commands.RemoteStop``), as from Ctrl-C, ends the close there:
the jaw's goal becomes where it was just read (it holds, neither lunging on to the old goal nor
closing further), no later goal is written, and the grasp raises ``MoveInterrupted``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from armctl.errors import (
    ConfigError,
    MotionError,
    MoveInterrupted,
    ServoError,
    UnsupportedError,
    UsageError,
)
from armctl.interrupts import shielded
from armctl.physics.constants import constants_for

if TYPE_CHECKING:
    from armctl.arm.face import Controlled
    from armctl.bus.base import Bus
    from armctl.bus.models import ModelTable

HOLD_SQUEEZE = math.radians(10.0)  # the hold goal, past the contact toward closed
SETTLE_S = 0.3  # after contact, before the holding load is read
FINISH_S = 1.0  # after the goal reached "closed", how long the jaw has to get there
CONTACT_CYCLES = 2  # contact seen this many control periods in a row
#: the longest a grasp may take to close the gripper's whole travel (s): a force whose speed
#: cap (``_reachable_speed``) needs longer is refused (on the physical simulation an STS3215
#: gripper closing its 80 deg at less than this speed, 5 % force, stalled on its own friction)
MAX_CLOSE_S = 10.0
#: the least holding force (percent of stall torque) a grasp accepts on any servo: below it the
#: jaw's own friction and the load's noise are a sizeable part of the force (contact unreliable)
MIN_FORCE_PCT = 5.0
#: the loop's deadline past the expected close (``close_time``), on top of ``FINISH_S``
DEADLINE_SLACK = 1.5


@dataclass(frozen=True)
class GraspResult:
    caught: bool
    opening: float  # 0 (closed) .. 1 (open), at contact; where it stopped if nothing was caught
    angle: float  # rad, the same point as ``opening``
    force_pct: float  # the holding force set, percent of the servo's stall torque
    load_pct: float | None  # the load read while holding (None: the servo reports none)
    limit: str  # the register that bounds the force


def limit_register(model: ModelTable, bus: Bus, servo_id: int) -> str:
    """How this servo's force is bounded: ``torque_limit``, ``goal_current`` (current-based
    position mode) or ``goal_pwm``. A servo with none is refused: grasping at full stall torque
    is exactly what this exists to avoid."""
    regs = model.registers
    if "torque_limit" in regs:
        return "torque_limit"
    if "goal_current" in regs and bus.read(servo_id, "operating_mode") == 5:
        return "goal_current"
    if "goal_pwm" in regs and "pwm_limit" in regs:
        return "goal_pwm"
    raise UnsupportedError(
        f"servo {servo_id} ({model.name}) has no torque limit armctl can set",
        servo_id=servo_id,
        hint="grasping would hold at full stall torque; use `armctl gripper PERCENT` instead",
    )


def full_scale(model: ModelTable, bus: Bus, servo_id: int, name: str) -> int:
    """The register value meaning "no extra limit" (the power-on value)."""
    if name == "torque_limit":
        if "max_torque_limit" in model.registers:
            return bus.read(servo_id, "max_torque_limit")
        return model.register("torque_limit").bounds()[1]
    if name == "goal_current":
        return bus.read(servo_id, "current_limit") if "current_limit" in model.registers else \
            model.register("goal_current").bounds()[1]
    return bus.read(servo_id, "pwm_limit")


def set_force(bus: Bus, model: ModelTable, servo_id: int, name: str, fraction: float) -> int:
    """Write the limit for ``fraction`` of full output and verify it by reading it back."""
    top = full_scale(model, bus, servo_id, name)
    value = max(1, round(fraction * top))
    if name == "goal_current" and model.physics:
        # current is torque: the stall current (plus the idle draw) is 100 % of stall torque
        c = constants_for(model)
        amps = fraction * c.stall_current + c.idle_current
        value = max(1, min(top, bus.raw_of(servo_id, "goal_current", amps)))
    bus.write(servo_id, name, value)
    back = bus.read(servo_id, name)
    if back != value:
        raise ServoError(f"servo {servo_id}: {name} reads back {back}, not {value}",
                         servo_id=servo_id, hint="check the servo; the grasp was not started")
    return value


def release(arm: Controlled) -> None:
    """Give the gripper its full force back (before it opens)."""
    g = arm.config.gripper
    if g is None:
        return
    model = arm.bus.model_of(g.servo_id)
    try:
        name = limit_register(model, arm.bus, g.servo_id)
    except UnsupportedError:
        return
    top = full_scale(model, arm.bus, g.servo_id, name)
    if arm.bus.read(g.servo_id, name) != top:
        arm.bus.write(g.servo_id, name, top)
    arm.grasp_hold = None


def _reachable_speed(model: ModelTable, name: str, fraction: float) -> float:
    """Half the speed a servo whose duty is limited to ``fraction`` reaches unloaded (rad/s):
    its torque-speed line ends at ``fraction`` of the no-load speed, so a faster close would
    lag by itself and read as contact. A goal-current limit leaves the duty free (no cap), and
    so does a model with no physical constants."""
    rpm = model.physics.get("no_load_speed_rpm")
    if rpm is None or name == "goal_current":
        return math.inf
    return 0.5 * fraction * float(rpm) * 2 * math.pi / 60


def close_speed(arm: Controlled, name: str, force_pct: float) -> float:
    """The speed (rad/s) the jaw closes at: the config's ``[gripper] speed_deg_s``, at most what
    the force allows (``_reachable_speed``)."""
    g = arm.config.gripper
    assert g is not None
    model = arm.bus.model_of(g.servo_id)
    return min(math.radians(arm.config.grasp.speed_deg_s),
               _reachable_speed(model, name, force_pct / 100.0))


def close_time(arm: Controlled, name: str, force_pct: float) -> float:
    """How long (s) closing the gripper's whole travel (open to closed) takes at
    ``close_speed``."""
    g = arm.config.gripper
    assert g is not None and g.open_rad is not None and g.closed_rad is not None
    return abs(g.open_rad - g.closed_rad) / close_speed(arm, name, force_pct)


def min_force(arm: Controlled, name: str) -> float:
    """The least force (percent) a grasp on this arm accepts: ``MIN_FORCE_PCT``, or more if the
    speed that force allows would not close the whole travel within ``MAX_CLOSE_S``."""
    g = arm.config.gripper
    assert g is not None and g.open_rad is not None and g.closed_rad is not None
    travel = abs(g.open_rad - g.closed_rad)
    per_pct = _reachable_speed(arm.bus.model_of(g.servo_id), name, 0.01)  # rad/s per percent
    need = travel / MAX_CLOSE_S / per_pct if math.isfinite(per_pct) and per_pct > 0 else 0.0
    return max(MIN_FORCE_PCT, math.ceil(need * 10) / 10)


def check_grasp(arm: Controlled, name: str, force: float, given: bool) -> None:
    """Refuse (before anything is written) a grasp that could not close in time: a force below
    ``min_force``, or a configured closing speed too slow for the gripper's travel."""
    g = arm.config.gripper
    assert g is not None
    least = min_force(arm, name)
    where = "--force" if given else "[gripper] force_pct"
    if force < least:
        assert g.open_rad is not None and g.closed_rad is not None
        speed = math.degrees(close_speed(arm, name, force))
        t = close_time(arm, name, force)
        message = (
            f"{where} {force:g} % is too weak to grasp with: at it the {g.model} gripper closes "
            f"at {speed:.2g} deg/s, {f'{t:.1f}' if t < 100 else f'{t:.3g}'} s for its "
            f"{math.degrees(abs(g.open_rad - g.closed_rad)):.0f} deg travel; a grasp needs at "
            f"least {least:g} % here (the travel in {MAX_CLOSE_S:g} s, and never below "
            f"{MIN_FORCE_PCT:g} %)")
        if given:  # a bad command line (exit 2, as --force 0 is)
            raise UsageError(message, hint=f"e.g. force={max(least, 30.0):g}", param="force")
        raise ConfigError(message, path=str(arm.config.path) if arm.config.path else None,
                          key="gripper.force_pct", hint=f"set it to at least {least:g}")
    t = close_time(arm, name, force)
    if t > MAX_CLOSE_S:
        raise ConfigError(
            f"[gripper] speed_deg_s = {arm.config.grasp.speed_deg_s:g} closes the gripper's "
            f"travel in {t:.3g} s, more than a grasp may take ({MAX_CLOSE_S:g} s)",
            path=str(arm.config.path) if arm.config.path else None, key="gripper.speed_deg_s",
            hint="raise it (60 is the default)",
        )


def check_force(force: float) -> float:
    """A holding force in percent of stall torque, refused (never clamped) outside (0, 100]."""
    if not (math.isfinite(force) and 0 < force <= 100):
        raise ConfigError(f"force must be a percentage above 0 and at most 100, not {force:g}",
                          hint="e.g. force=30 (the config's [gripper] force_pct is the default)",
                          param="force")
    return float(force)


def grasp(arm: Controlled, force_pct: float | None = None) -> GraspResult:
    g = arm.config.gripper
    if g is None:
        raise ConfigError(f"arm {arm.config.name!r} has no gripper joint")
    arm.require_calibrated()  # a grasp moves the arm like any move
    settings = arm.config.grasp
    force = check_force(settings.force_pct if force_pct is None else float(force_pct))
    assert g.open_rad is not None and g.closed_rad is not None
    bus, sid = arm.bus, g.servo_id
    model = bus.model_of(sid)
    name = limit_register(model, bus, sid)
    check_grasp(arm, name, force, force_pct is not None)  # reads only so far: nothing changed
    gi = arm.names.index(g.name)
    jm = arm.joints
    q = arm.read_vector()
    arm.take_control(jm.hold_ticks(q), speed_caps=False)
    set_force(bus, model, sid, name, force / 100.0)
    load_reg = model.registers.get("present_load") or model.registers.get("present_current")
    threshold = min(settings.contact_load_pct, 0.7 * force)
    lag_limit = math.radians(settings.contact_lag_deg)
    closed = g.closed_rad
    start = float(q[gi])
    direction = 1.0 if closed > start else -1.0
    distance = abs(closed - start)
    speed = close_speed(arm, name, force)
    dt = arm.dt
    t0 = arm.clock.now()
    # the net under the loop's own ends (contact, arrival, FINISH_S after the goal is closed):
    # a grasp is over by the time its travel takes at its speed, however the servo behaves
    deadline = t0 + DEADLINE_SLACK * distance / speed + FINISH_S + DEADLINE_SLACK
    goal = start
    contact: float | None = None
    present = previous = start
    hits = 0

    def ticks(angle: float) -> int:
        out = jm.to_ticks(np.array(_vector(arm, gi, angle)))
        return int(out[gi])

    def load_now() -> float | None:
        if load_reg is None:
            return None
        value = bus.read_unit(sid, load_reg.name)  # amperes, or percent of the maximum load
        if load_reg.name == "present_current":
            return 100.0 * abs(value) / constants_for(model).stall_current
        return abs(value)

    standing = np.array(q, float)  # the goals the other joints hold: where they were read
    step = 0
    try:
        finish_by: float | None = None
        while True:
            elapsed = arm.clock.now() - t0
            goal = start + direction * min(speed * elapsed, distance)
            bus.write_goals({sid: ticks(goal)})
            arm.clock.sleep(t0 + elapsed + dt - arm.clock.now())
            raw = bus.read(sid, "present_position")
            present = jm.joints[gi].angle(raw)
            load = load_now()
            arm.watch.cycle()  # the other servos' health, as in every move
            lag = direction * (goal - present)
            # a load that rises while the jaw still moves is its own acceleration, not contact
            stopped = abs(present - previous) < 0.25 * speed * dt
            previous = present
            touching = (load is not None and load >= threshold and stopped) or lag >= lag_limit
            hits = hits + 1 if touching else 0
            step += 1
            if arm.on_step is not None:  # a stop lands here: after the read, before a goal
                standing[gi] = goal
                arm.on_step(step, standing)
            if hits >= CONTACT_CYCLES:
                contact = present
                break
            if abs(goal - closed) < 1e-9:
                finish_by = finish_by or arm.clock.now() + FINISH_S
                if abs(present - closed) <= arm.config.motion.arrival_tolerance or \
                        arm.clock.now() >= finish_by:
                    break
            if arm.clock.now() >= deadline:
                bus.write_goals({sid: ticks(present)})
                raise MotionError(
                    f"the gripper did not close in {deadline - t0:.1f} s (its travel at "
                    f"{math.degrees(speed):.3g} deg/s, with time to spare): it holds at "
                    f"{math.degrees(present):.1f} deg with {force:g} % force",
                    hint="check the gripper for a jam; `armctl gripper open` releases it")
    except KeyboardInterrupt:
        arm.mark_interrupted()
        with shielded():  # a second Ctrl-C (or a SIGTERM) must not skip the hold
            bus.write_goals({sid: ticks(present)})
        raise MoveInterrupted(
            f"grasp interrupted; the gripper is holding at {math.degrees(present):.1f} deg "
            f"with {force:g} % force", hint="") from None
    if contact is not None:
        hold = contact + direction * min(HOLD_SQUEEZE, abs(closed - contact))
        hold_ticks = ticks(hold)
        bus.write_goals({sid: hold_ticks})
        arm.grasp_hold = {sid: hold_ticks}
        arm.hold(SETTLE_S)
    else:
        arm.grasp_hold = None
    where = contact if contact is not None else present
    opening = (where - g.closed_rad) / (g.open_rad - g.closed_rad)
    return GraspResult(
        caught=contact is not None,
        opening=min(max(opening, 0.0), 1.0),
        angle=where,
        force_pct=force,
        load_pct=load_now(),
        limit=name,
    )


def _vector(arm: Controlled, index: int, angle: float) -> list[float]:
    """A joint vector that is ``angle`` at ``index`` and, elsewhere, inside every range (only
    the gripper's element is used; the others only have to pass the range check)."""
    out = [0.5 * (lo + hi) for lo, hi in zip(arm.joints.lower, arm.joints.upper, strict=True)]
    out[index] = angle
    return out
