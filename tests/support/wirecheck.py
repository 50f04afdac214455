"""Reading the simulated wire's packet trace independently of armctl's own bookkeeping.

Everything here works from ``wire.trace`` (the raw bytes in both directions), the config file's
numbers and the servo model tables: never from the planner, the ``Plan`` or ``JointMap``. Host
packets are decoded with the sim's trace decoder, replies with the packet codec, so "present
position at the time of a goal write" is what the servos actually reported on the wire.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from armctl.bus.models import ModelTable, model_by_name
from armctl.bus.protocol import decode
from armctl.bus.sim.trace import DecodedInstruction, decode_trace
from armctl.config.loader import ArmConfig
from armctl.errors import CorruptReplyError

WRITES = frozenset({"write", "sync_write", "reg_write", "bulk_write", "action"})


@dataclass(frozen=True)
class Tx:
    index: int  # position in wire.trace
    time: float
    inst: DecodedInstruction


@dataclass(frozen=True)
class Rx:
    index: int
    time: float
    servo_id: int
    error: int
    params: bytes


def models_of(wire: Any) -> dict[int, ModelTable]:
    return {sid: servo.model for sid, servo in wire.servos.items()}


def walk(wire: Any, start: int = 0) -> list[Tx | Rx]:
    """Every host packet and every (intact) reply, in trace order, from ``wire.trace[start:]``."""
    models = models_of(wire)
    out: list[Tx | Rx] = []
    for i, entry in enumerate(wire.trace[start:], start):
        if entry.direction == "tx":
            for inst in decode_trace(wire.wire, [entry], models):
                out.append(Tx(i, entry.time, inst))
        else:
            try:
                pkt = decode(wire.wire, bytes(entry.data), status=True)
            except CorruptReplyError:
                continue
            out.append(Rx(i, entry.time, pkt.id, pkt.error, pkt.params))
    return out


def instructions_since(wire: Any, start: int) -> list[DecodedInstruction]:
    return [e.inst for e in walk(wire, start) if isinstance(e, Tx)]


def writes_since(wire: Any, start: int) -> list[DecodedInstruction]:
    """Host packets after ``start`` that store anything in a servo (goal, torque, EEPROM ...)."""
    return [i for i in instructions_since(wire, start) if i.instruction in WRITES]


def goal_writes_since(wire: Any, start: int) -> list[tuple[int, dict[int, int]]]:
    out = []
    for e in walk(wire, start):
        if isinstance(e, Tx) and e.inst.instruction in WRITES:
            goals = {sid: regs["goal_position"] for sid, regs in e.inst.registers.items()
                     if "goal_position" in regs}
            if goals:
                out.append((e.index, goals))
    return out


def torque_writes_since(wire: Any, start: int) -> list[tuple[int, dict[int, int]]]:
    out = []
    for e in walk(wire, start):
        if isinstance(e, Tx) and e.inst.instruction in WRITES:
            torque = {sid: regs["torque_enable"] for sid, regs in e.inst.registers.items()
                      if "torque_enable" in regs}
            if torque:
                out.append((e.index, torque))
    return out


@dataclass(frozen=True)
class JointLimits:
    """A joint's range in servo ticks, computed from the config file's own numbers."""

    name: str
    servo_id: int
    zero: int
    direction: int
    ticks_per_rad: float
    lo_ticks: int
    hi_ticks: int
    min_rad: float
    max_rad: float

    def angle(self, ticks: int) -> float:
        return (ticks - self.zero) / (self.direction * self.ticks_per_rad)


def joint_limits(cfg: ArmConfig) -> dict[int, JointLimits]:
    out = {}
    for j in cfg.joints:
        tpt = j.ticks_per_turn or model_by_name(j.model).ticks_per_turn
        k = tpt / (2 * math.pi)
        # a range endpoint rounds to the nearest whole tick: that tick is still "in range"
        a = round(j.zero_ticks + j.direction * k * j.min_rad)
        b = round(j.zero_ticks + j.direction * k * j.max_rad)
        out[j.servo_id] = JointLimits(j.name, j.servo_id, j.zero_ticks, j.direction, k,
                                      min(a, b), max(a, b), j.min_rad, j.max_rad)
    return out


def present_position_reg(model: ModelTable) -> tuple[int, int]:
    r = model.registers["present_position"]
    return r.address, r.size


@dataclass
class GoalAudit:
    """The outcome of auditing every goal on the wire."""

    goals: int = 0
    moves: int = 0
    violations: list[str] | None = None

    def __post_init__(self) -> None:
        if self.violations is None:
            self.violations = []


def audit_goals(wire: Any, cfg: ArmConfig, move_starts: Sequence[int] = ()) -> GoalAudit:
    """Check every goal that reached the wire.

    * within its joint's range (ticks mapped back through the config);
    * within ``motion.max_step`` (plus one tick of rounding) of the previous goal to that servo;
    * the first goal after each index in ``move_starts`` (where a command began) within the cap
      of the present position the servo last reported on the wire.
    """
    limits = joint_limits(cfg)
    models = models_of(wire)
    cap = cfg.motion.max_step
    audit = GoalAudit()
    assert audit.violations is not None
    present: dict[int, int] = {}
    last_goal: dict[int, int] = {}
    pending: tuple[int, int] | None = None  # (address, size) of the last read request
    starts = sorted(move_starts)
    next_start = 0
    first_of_move = False
    for e in walk(wire):
        while next_start < len(starts) and e.index >= starts[next_start]:
            next_start += 1
            first_of_move = True
        if isinstance(e, Rx):
            model = models.get(e.servo_id)
            if model is None or pending is None or e.error & 0x7F:
                continue
            address, size = pending
            reg = model.registers["present_position"]
            off = reg.address - address
            if off >= 0 and off + reg.size <= min(size, len(e.params)):
                present[e.servo_id] = reg.decode(e.params[off:off + reg.size], model.big_endian)
            continue
        inst = e.inst
        if inst.instruction in ("read", "sync_read") and inst.address is not None:
            pending = (inst.address, inst.size or 0)
            continue
        if inst.instruction not in WRITES:
            continue
        goals = {sid: regs["goal_position"] for sid, regs in inst.registers.items()
                 if "goal_position" in regs}
        if not goals:
            continue
        audit.goals += 1
        if first_of_move:
            audit.moves += 1
        for sid, ticks in goals.items():
            lim = limits.get(sid)
            if lim is None:
                audit.violations.append(f"trace[{e.index}]: goal {ticks} to unconfigured id {sid}")
                continue
            if not lim.lo_ticks <= ticks <= lim.hi_ticks:
                audit.violations.append(
                    f"trace[{e.index}]: {lim.name} goal {ticks} ticks "
                    f"({math.degrees(lim.angle(ticks)):.2f} deg) outside "
                    f"{lim.lo_ticks}..{lim.hi_ticks}")
            cap_ticks = cap * lim.ticks_per_rad + 1.0
            prev = last_goal.get(sid)
            if prev is not None and abs(ticks - prev) > cap_ticks:
                audit.violations.append(
                    f"trace[{e.index}]: {lim.name} goal jumps {ticks - prev} ticks from the "
                    f"previous goal {prev} (cap {cap_ticks:.1f})")
            if first_of_move:
                here = present.get(sid)
                if here is None:
                    audit.violations.append(
                        f"trace[{e.index}]: {lim.name}: first goal of a move with no present "
                        "position read before it")
                elif abs(ticks - here) > cap_ticks:
                    audit.violations.append(
                        f"trace[{e.index}]: {lim.name}: first goal {ticks} of a move is "
                        f"{ticks - here} ticks from the present position {here}")
            last_goal[sid] = ticks
        first_of_move = False
    return audit


def first_failed_read(wire: Any, start: int = 0) -> int | None:
    """Trace index of the first read (or sync read) after ``start`` that did not get every reply
    it asked for, intact: where a dropped, corrupt or missing answer hit the host."""
    events = walk(wire, start)
    for k, e in enumerate(events):
        if not isinstance(e, Tx) or e.inst.instruction not in ("read", "sync_read", "ping"):
            continue
        wanted = len(e.inst.ids) if e.inst.instruction == "sync_read" else 1
        got = 0
        for later in events[k + 1:]:
            if isinstance(later, Tx):
                break
            got += 1
        # a corrupt reply is skipped by walk(), like one that never came
        if got < wanted:
            return e.index
    return None
