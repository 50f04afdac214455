"""The calibration steps, independent of any terminal.

1. every configured servo answers with the configured model; torque of the calibrated servos is
   read (to be restored as found); the user is asked to support the arm and press Enter, and only
   then is torque switched off;
2. zero pose: each joint's (unwrapped) reading at Enter is its zero;
3. direction, joint by joint: the sign of the motion the user calls positive;
4. range: every joint moved through its range while a live table shows min/present/max; a joint
   that never moved or moved through less than ``MIN_RANGE_DEG`` is refused by name and the step
   is asked again (what was already seen is kept);
5. result and diff against the config; on "yes": changed homing offsets are written (verified by
   read-back and by the present position following), then the config is saved atomically with a
   backup. A homing offset is written only after the user agreed to save, and put back if the save
   fails, so servo and file never disagree;
6. optionally (``write_servo_limits``), the range goes into the servos' limit registers, verified.

Sampling is continuous from step 2 to step 4 (every wait reads the servos repeatedly), so the
unwrapped count follows a joint across the 0/4095 wrap in any step. Why and when a homing offset is
changed: see ``armctl.calibration.unwrap``.

Interrupts (Ctrl-C, or any error): the config file is not touched before step 5's rename, homing
offsets already written are put back, and torque is restored as found; a servo whose torque was on
is first given its present position as goal so it holds where the hand left it instead of jumping.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from armctl.bus.models import model_by_name
from armctl.calibration.console import Operator
from armctl.calibration.gate import ranges_known
from armctl.calibration.result import JointResult, apply_to_text, describe, diff, validate
from armctl.calibration.unwrap import HomingPlan, RangeTracker, plan_homing
from armctl.errors import BusError, CalibrationError
from armctl.fileio import atomic_write
from armctl.interrupts import shielded
from armctl.plan.joints import degrees_at, span_degrees
from armctl.plan.model import direction_hint, joint_of

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.bus.models import ModelTable
    from armctl.config.loader import ArmConfig, JointConfig
    from armctl.plan.joints import Joint

log = logging.getLogger(__name__)

#: a direction move smaller than this is "did not move" (1.8 degrees on a 4096-tick servo)
MIN_MOVE_TICKS = 20
#: a recorded range smaller than this is refused
MIN_RANGE_DEG = 10.0
#: the present position must follow a new homing offset to within this many ticks
VERIFY_TOLERANCE = 3

DIRECTION_HINTS = {
    "yaw": "counter-clockwise seen from above",
    "planar": "counter-clockwise in the arm's plane seen from its left side: lifting the tip "
              "when the arm points forward",
    "roll": "counter-clockwise seen from behind the wrist, looking towards the tip",
    "gripper": "opening",
}

SampleHook = Callable[[str, int], None]


@dataclass
class Outcome:
    results: dict[str, JointResult]
    saved: bool
    output: Path | None
    backup: Path | None = None
    new_text: str = ""
    diff: list[str] = field(default_factory=list)
    limits_written: bool = False


@dataclass
class _Joint:
    cfg: JointConfig
    spec: Joint  # the joint as the config has it, resolved (armctl.model.joint_of)
    model: ModelTable
    modulus: int
    tracker: RangeTracker | None = None
    zero: int | None = None
    direction: int | None = None
    old_offset: int | None = None
    plan: HomingPlan | None = None
    kept: tuple[int, int] | None = None  # --zero-only: the range in ticks, as configured
    open_ticks: int | None = None  # a gripper's open / closed positions, where re-recorded
    closed_ticks: int | None = None

    @property
    def tpt(self) -> float:
        return self.spec.ticks_per_turn


class Calibration:
    """One run of the flow on an open bus. ``run()`` does the steps; see the module docstring."""

    def __init__(
        self,
        cfg: ArmConfig,
        bus: Bus,
        operator: Operator,
        *,
        source_text: str,
        output: Path,
        joints: Sequence[str] | None = None,
        write_servo_limits: bool = False,
        on_sample: SampleHook | None = None,
        min_range_deg: float = MIN_RANGE_DEG,
        zero_only: bool = False,
    ) -> None:
        self.cfg = cfg
        self.bus = bus
        self.op = operator
        self.source_text = source_text
        self.output = output
        self.write_servo_limits = write_servo_limits
        self.on_sample = on_sample
        self.min_range_deg = min_range_deg
        self.zero_only = zero_only
        names = list(joints) if joints else [j.name for j in cfg.joints]
        self.all_joints = not joints

        self.joints: dict[str, _Joint] = {}
        for n in names:
            jc = cfg.joint(n)  # raises ConfigError naming the known joints
            spec = joint_of(jc)
            self.joints[n] = _Joint(
                cfg=jc, spec=spec, model=model_by_name(jc.model),
                modulus=spec.tick_max - spec.tick_min + 1,
            )
        self.ids = [j.cfg.servo_id for j in self.joints.values()]
        self.torque_found: dict[int, bool] = {}
        self._written_offsets: dict[int, int] = {}  # sid -> the offset to put back
        self._samples = 0
        self._step = "start"

    # ------------------------------------------------------------------ the run
    def run(self) -> Outcome:
        self._refuse_zero_only_over_nominal()
        self._check_servos()
        try:
            self._torque_off()
            self._zero_step()
            if self.zero_only:
                self._keep_direction_and_range()
            else:
                self._direction_step()
                self._range_step()
            outcome = self._finish()
        except BaseException:
            # a second Ctrl-C must not leave an offset half put back, nor torque half restored
            # (in this handler, a signal held back by the shield gives way to the error at hand)
            with shielded():
                self._undo_offsets()
                self._restore_torque()
            raise
        with shielded():
            self._restore_torque()
        return outcome

    # ------------------------------------------------------------------ step 1
    def _check_servos(self) -> None:
        self._step = "check"
        self.bus.verify_models()
        for j in self.joints.values():
            sid = j.cfg.servo_id
            if "torque_enable" in j.model.registers:
                self.torque_found[sid] = bool(self.bus.read(sid, "torque_enable"))
            if "homing_offset" in j.model.registers:
                j.old_offset = self.bus.read(sid, "homing_offset")
                self._refuse_zero_only_over(j)
        self.op.say(
            f"{self.cfg.name}: {len(self.bus.models)} servo(s) answer with the configured models."
        )

    def _refuse_zero_only_over_nominal(self) -> None:
        """``--zero-only`` keeps the config's ranges: over placeholder (nominal) ranges it
        would record a zero and clear the calibration gate with ranges no one measured.
        Refused before anything is read or switched (``check.ranges_known``)."""

        if self.zero_only and not ranges_known(self.cfg):
            raise CalibrationError(
                f"--zero-only keeps {self.cfg.name}'s joint ranges, but they are the nominal "
                "placeholders (needs_calibration = true, no range ever recorded or imported)",
                hint=f"record them: {self._where()} calibrate (or import a LeRobot "
                "calibration with --import-lerobot FILE first)")

    def _refuse_zero_only_over(self, j: _Joint) -> None:
        """``--zero-only`` keeps each range in ticks, which are the servo's readings with the
        homing offset the config was calibrated with. A servo holding another offset (re-homed,
        swapped, or the offset never written) reads other ticks for the same pose, so those
        ranges would be wrong: refused before anything is switched, as ``--check`` reports it."""
        expected = j.cfg.homing_offset if j.cfg.homing_offset is not None else 0
        if not self.zero_only or j.old_offset == expected:
            return
        raise CalibrationError(
            f"servo {j.cfg.servo_id} ({j.cfg.name}) has homing offset {j.old_offset}, but the "
            f"config's ranges were recorded with {expected} (`calibrate --check` reports it): "
            "--zero-only would keep ranges that no longer match the servo",
            hint=f"calibrate fully: {self._where()} calibrate",
        )

    def _torque_off(self) -> None:
        """Ask first, then switch torque off: an arm told afterwards has already fallen."""
        names = ", ".join(self.joints)
        self._step = "support"
        self.op.wait_for_enter(support_prompt(names), self._sample)
        self.bus.set_torque(self.ids, False)
        self.op.say(f"Torque is now OFF on {names}: those joints are limp.")

    # ------------------------------------------------------------------ sampling
    def _sample(self) -> str:
        if self.on_sample is not None:
            self.on_sample(self._step, self._samples)
        self._samples += 1
        readings = self.bus.read_positions(self.ids)
        for j in self.joints.values():
            r = readings[j.cfg.servo_id]
            if j.tracker is None:
                j.tracker = RangeTracker(r, j.modulus)
            else:
                j.tracker.update(r)
        return self._table()

    def _table(self) -> str:
        ranging = self._step == "range"
        lines = []
        if ranging:
            lines.append(f"  {'joint':<14} {'min':>8} {'present':>8} {'max':>8}   (degrees)")
        for name, j in self.joints.items():
            t = j.tracker
            assert t is not None
            if ranging and j.zero is not None:
                a, now, b = self._deg(j, t.lo), self._deg(j, t.value), self._deg(j, t.hi)
                lo, hi = min(a, b), max(a, b)
                lines.append(f"  {name:<14} {lo:>8.1f} {now:>8.1f} {hi:>8.1f}")
            else:
                lines.append(f"  {name:<14} {t.value:>8d} ticks")
        return "\n".join(lines)

    @staticmethod
    def _deg(j: _Joint, ticks: int) -> float:
        assert j.zero is not None
        return degrees_at(ticks, j.zero, j.direction or 1, j.tpt)

    # ------------------------------------------------------------------ step 2
    def _zero_step(self) -> None:
        self._step = "zero"
        pose = self.cfg.zero_pose or "every joint at its 0 degrees"
        self.op.wait_for_enter(
            f"Step 1/{1 if self.zero_only else 3}: move the arm to its zero pose ({pose}), "
            "then press Enter.",
            self._sample,
        )
        for j in self.joints.values():
            assert j.tracker is not None
            j.zero = j.tracker.value

    def _keep_direction_and_range(self) -> None:
        """``--zero-only``: keep each joint's direction and its range *in ticks* (where the arm
        can physically go does not change when the zero does), re-expressed from the new zero.

        For a config whose ranges and directions are right but whose zero is not this config's
        zero pose: after ``--import-lerobot`` (LeRobot's zero is the middle of each range), or
        after re-seating a horn by a spline.
        """
        for name, j in self.joints.items():
            jc = j.cfg
            assert j.zero is not None
            a, b = j.spec.ticks(jc.min_rad), j.spec.ticks(jc.max_rad)
            lo, hi = round(min(a, b)), round(max(a, b))
            if not lo <= j.zero <= hi:
                raise CalibrationError(
                    f"{name}: the zero pose reads {j.zero} ticks, outside the joint's recorded "
                    f"range {lo}..{hi} ticks",
                    hint="check the pose, or run the full calibration (without --zero-only)",
                )
            j.direction = jc.direction
            j.kept = (lo, hi)

    # ------------------------------------------------------------------ step 3
    def _direction_step(self) -> None:
        self._step = "direction"
        for name, j in self.joints.items():
            assert j.tracker is not None
            start = j.tracker.value
            # with a URDF, the description's own sign (armctl.plan.model.direction_hint)
            hint = direction_hint(self.cfg, name) or DIRECTION_HINTS.get(j.cfg.role, "")
            while True:
                self.op.wait_for_enter(
                    f"Step 2/3: move {name} a little in its positive direction"
                    f"{f' ({hint})' if hint else ''}, then press Enter.",
                    self._sample,
                )
                delta = j.tracker.value - start
                if abs(delta) >= MIN_MOVE_TICKS:
                    j.direction = 1 if delta > 0 else -1
                    self.op.say(f"  {name}: direction {j.direction:+d} "
                                f"(moved {delta:+d} ticks)")
                    break
                self.op.say(
                    f"  refused: {name} moved only {delta:+d} ticks (at least {MIN_MOVE_TICKS} "
                    "needed); move it further in its positive direction and press Enter again"
                )

    # ------------------------------------------------------------------ step 4
    def _range_step(self) -> None:
        self._step = "range"
        for j in self.joints.values():
            assert j.tracker is not None
            j.tracker.reset_range()
        prompt = ("Step 3/3: move every joint slowly through its whole range (both ends), "
                  "then press Enter.")
        while True:
            self.op.wait_for_enter(prompt, self._sample)
            refused = []
            for name, j in self.joints.items():
                t = j.tracker
                assert t is not None
                span_deg = span_degrees(t.span, j.tpt)
                if t.span < MIN_MOVE_TICKS:
                    refused.append(f"{name} never moved")
                elif span_deg < self.min_range_deg:
                    refused.append(f"{name} moved through only {span_deg:.1f} degrees "
                                   f"(at least {self.min_range_deg:g} needed)")
            if not refused:
                break
            self.op.say("  refused: " + "; ".join(refused))
            prompt = ("Move the joint(s) named above through their whole range, then press "
                      "Enter (what was already recorded is kept).")
        self._gripper_step()
        for name, j in self.joints.items():
            t = j.tracker
            assert t is not None and j.zero is not None
            lo, hi = min(t.lo, j.zero), max(t.hi, j.zero)
            limit = None
            if "homing_offset" in j.model.registers:
                limit = max(abs(v) for v in j.model.registers["homing_offset"].bounds())
            j.plan = plan_homing(j.model.vendor, lo, hi, j.old_offset, modulus=j.modulus,
                                 offset_limit=limit, joint=name)
            if j.plan.near_wrap:
                self.op.say(f"  note: {name}'s range ends within a few degrees of the encoder's "
                            "wrap-around; re-seating its horn by a spline would give it margin")

    def _gripper_step(self) -> None:
        """A gripper's open and closed angles are relative to its zero: where the configured ones
        no longer fall inside the newly recorded range, ask the hand to show them instead of
        saving a config that would not load (or guessing)."""
        for name, j in self.joints.items():
            if j.cfg.role != "gripper" or j.cfg.open_rad is None or j.cfg.closed_rad is None:
                continue
            t = j.tracker
            assert t is not None
            lo_deg, hi_deg = self._range_deg(j)
            for which in ("open", "closed"):
                rad = j.cfg.open_rad if which == "open" else j.cfg.closed_rad
                if lo_deg <= math.degrees(rad) <= hi_deg:
                    continue
                self.op.wait_for_enter(
                    f"  {name}: its configured {which} angle ({math.degrees(rad):.1f} deg) is "
                    f"outside the range just recorded ({lo_deg:.1f}..{hi_deg:.1f} deg). Move the "
                    f"gripper to fully {which.upper()}, then press Enter.",
                    self._sample,
                )
                if which == "open":
                    j.open_ticks = t.value
                else:
                    j.closed_ticks = t.value

    # ------------------------------------------------------------------ step 5 (and 6)
    def _results(self) -> dict[str, JointResult]:
        out = {}
        if self.zero_only:
            for name, j in self.joints.items():
                assert j.kept is not None and j.zero is not None and j.direction is not None
                # a gripper's open/closed positions stay where they physically are, too
                shift = degrees_at(j.cfg.zero_ticks, j.zero, j.direction, j.tpt)
                out[name] = JointResult(
                    name=name, servo_id=j.cfg.servo_id, zero_ticks=j.zero,
                    direction=j.direction, lo_ticks=j.kept[0], hi_ticks=j.kept[1],
                    ticks_per_turn=j.tpt, homing_offset=j.cfg.homing_offset,
                    old_homing_offset=j.cfg.homing_offset,
                    open_deg=None if j.cfg.open_rad is None
                    else math.degrees(j.cfg.open_rad) + shift,
                    closed_deg=None if j.cfg.closed_rad is None
                    else math.degrees(j.cfg.closed_rad) + shift,
                )
            return out
        for name, j in self.joints.items():
            t, plan = j.tracker, j.plan
            assert t is not None and plan is not None and j.zero is not None
            assert j.direction is not None
            lo, hi = min(t.lo, j.zero), max(t.hi, j.zero)
            out[name] = JointResult(
                name=name, servo_id=j.cfg.servo_id,
                zero_ticks=j.zero + plan.shift, direction=j.direction,
                lo_ticks=lo + plan.shift, hi_ticks=hi + plan.shift, ticks_per_turn=j.tpt,
                homing_offset=plan.offset, old_homing_offset=plan.old_offset,
                open_deg=self._inside(j, j.open_ticks),
                closed_deg=self._inside(j, j.closed_ticks),
            )
        return out

    def _inside(self, j: _Joint, ticks: int | None) -> float | None:
        """A recorded gripper position in degrees, nudged inward by the rounding the saved range
        gets (it was recorded inside the range, so it must load inside it)."""
        if ticks is None:
            return None
        lo_deg, hi_deg = self._range_deg(j)
        lo, hi = math.ceil(lo_deg * 100) / 100, math.floor(hi_deg * 100) / 100
        return min(max(self._deg(j, ticks), lo), hi)

    def _range_deg(self, j: _Joint) -> tuple[float, float]:
        """The range recorded so far (the zero pose included), in degrees, low end first."""
        assert j.tracker is not None and j.zero is not None
        a = self._deg(j, min(j.tracker.lo, j.zero))
        b = self._deg(j, max(j.tracker.hi, j.zero))
        return min(a, b), max(a, b)

    def _finish(self) -> Outcome:
        self._step = "save"
        results = self._results()
        path = self.output

        # only a run that recorded every joint's range, or kept known ones, clears the gate
        clears = self.all_joints and (not self.zero_only or ranges_known(self.cfg))
        new_text = apply_to_text(self.source_text, results, all_joints=clears, path=path)
        validate(new_text, path, changed=results)
        changes = diff(self.cfg, results)
        self.op.say("Result:\n" + describe(results))
        self.op.say("Changes from the config:\n" + ("\n".join(changes) if changes
                                                      else "  (none)"))
        offsets = [r for r in results.values() if r.offset_changed]
        question = f"Save to {path}?"
        if offsets:
            what = ", ".join(f"servo {r.servo_id} ({r.name}) {r.old_homing_offset} -> "
                             f"{r.homing_offset}" for r in offsets)
            question = (f"Write homing offset(s) into the servo EEPROM ({what}; this moves the "
                        f"encoder's wrap-around out of the range) and save to {path}?")
        outcome = Outcome(results=results, saved=False, output=path, new_text=new_text,
                          diff=changes)
        if not self.op.confirm(question):
            self.op.say("Not saved; the config and the servos are unchanged.")
            return outcome
        if offsets:
            self.op.say("Hold the arm still while the offsets are written...")
            self._write_offsets(offsets)

        try:
            outcome.backup = atomic_write(path, new_text, backup=True)
        except OSError as exc:
            raise CalibrationError(f"could not save {path}: {exc.strerror or exc}",
                                   hint="nothing was saved; the servos' offsets were put back"
                                   ) from None
        self._written_offsets.clear()  # the file now agrees with the servos
        outcome.saved = True
        self.op.say(f"Saved {path}" + (f" (previous version: {outcome.backup})"
                                       if outcome.backup else ""))
        if self.write_servo_limits:
            outcome.limits_written = self._write_limits(results)
        return outcome

    def _write_offsets(self, offsets: Sequence[JointResult]) -> None:
        for r in offsets:
            j = self.joints[r.name]
            assert j.tracker is not None and j.plan is not None and r.homing_offset is not None
            sid = r.servo_id
            self._sample()
            before = j.tracker.value
            self._written_offsets[sid] = r.old_homing_offset or 0
            try:
                self.bus.write_eeprom(sid, "homing_offset", r.homing_offset)
            except BusError as exc:
                raise CalibrationError(
                    f"could not write the homing offset of servo {sid} ({r.name}): {exc}",
                    hint="nothing was saved; a config whose ticks the servo does not report "
                    "would not work",
                ) from None
            now = self.bus.read_positions([sid])[sid]
            expected = (before + j.plan.shift) % j.modulus
            err = (now - expected + j.modulus // 2) % j.modulus - j.modulus // 2
            if abs(err) > VERIFY_TOLERANCE:
                raise CalibrationError(
                    f"servo {sid} ({r.name}) reads {now} after its homing offset was written, "
                    f"expected {expected}",
                    hint="nothing was saved and the old offset was put back; hold the arm "
                    "still and calibrate again",
                )
            self.op.say(f"  servo {sid} ({r.name}): homing offset {r.homing_offset} written "
                        "and verified")

    def _undo_offsets(self) -> None:
        for sid, old in list(self._written_offsets.items()):
            try:
                self.bus.write_eeprom(sid, "homing_offset", old)
                log.info("servo %d: homing offset put back to %d", sid, old)
            except BusError as exc:  # pragma: no cover - needs a servo that fails mid-run
                log.error("servo %d: could not put the homing offset back to %d: %s", sid, old,
                          exc)
                self.op.say(f"WARNING: servo {sid}'s homing offset could not be put back to "
                            f"{old}: {exc}; the config still assumes {old}: calibrate again "
                            f"before moving the arm ({self._where()} calibrate)")
        self._written_offsets.clear()

    def _write_limits(self, results: dict[str, JointResult]) -> bool:
        plan = []
        for r in results.values():
            regs = self.joints[r.name].model.registers
            if "min_position_limit" in regs and "max_position_limit" in regs:
                lo = math.ceil(r.ticks_at_deg(r.min_deg) - 1e-6)
                hi = math.floor(r.ticks_at_deg(r.max_deg) + 1e-6)
                plan.append((r, min(lo, hi), max(lo, hi)))
            else:
                self.op.say(f"  {r.name}: its model has no position limit registers; skipped")
        if not plan:
            return False
        what = ", ".join(f"{r.name} {lo}..{hi}" for r, lo, hi in plan)
        if not self.op.confirm(f"Write the ranges into the servos' limit registers ({what})?"):
            self.op.say("Servo limits not written.")
            return False
        for r, lo, hi in plan:
            try:
                self.bus.write_eeprom(r.servo_id, "min_position_limit", lo)
                self.bus.write_eeprom(r.servo_id, "max_position_limit", hi)
            except BusError as exc:
                raise CalibrationError(
                    f"could not write the position limits of servo {r.servo_id} ({r.name}): "
                    f"{exc}",
                    hint="the config was saved; run again with write_servo_limits=True to "
                    "retry", param="write_servo_limits",
                ) from None
            self.op.say(f"  servo {r.servo_id} ({r.name}): limits {lo}..{hi} written and "
                        "verified")
        return True

    def _where(self) -> str:
        """``armctl --config FILE``: the start of a command line for this arm, with the port
        this run used where the config names none (so the hint works as printed)."""
        where = f"armctl --config {self.cfg.path}" if self.cfg.path is not None else "armctl"
        port = getattr(self.bus, "port", None)
        if not self.bus.simulated and not self.cfg.bus.port and port:
            where += f" --port {port}"
        return where

    # ------------------------------------------------------------------ torque
    def _restore_torque(self) -> None:
        """Torque back on where it was found on, for every such servo, whatever fails.

        A servo that cannot be restored (a bus error, or an interrupt that did not come as a
        signal the shield could hold back) does not stop the others; each one left limp is
        named, and an interrupt is passed on once every servo has been tried."""
        on = [sid for sid, was in self.torque_found.items() if was]
        limp: list[int] = []
        stop: KeyboardInterrupt | None = None
        for sid in on:
            try:
                self._hold_here(sid)
            except BusError as exc:
                limp.append(sid)
                names = [n for n, j in self.joints.items() if j.cfg.servo_id == sid]
                self.op.say(f"WARNING: could not turn torque back on for servo {sid}: {exc}; "
                            f"it is limp: {self._where()} torque on {names[0] if names else sid}")
            except KeyboardInterrupt as exc:
                limp.append(sid)
                stop = stop or exc
                names = [n for n, j in self.joints.items() if j.cfg.servo_id == sid]
                self.op.say(f"WARNING: interrupted while turning torque back on for servo {sid}; "
                            f"it may be limp: {self._where()} torque on "
                            f"{names[0] if names else sid}")
        restored = [sid for sid in on if sid not in limp]
        if restored:
            self.op.say(f"Torque restored on servo(s) {', '.join(map(str, restored))} (as "
                        "found), holding where they are.")
        if stop is not None:
            raise stop

    def _hold_here(self, sid: int) -> None:
        """Torque back on, holding where the hand left the joint (the bus's ``engage`` uses the
        order that never moves the horn: goal first on Dynamixel, the goal write itself on
        Feetech)."""
        present = self.bus.read_positions([sid])[sid]
        self.bus.engage({sid: present})


SUPPORT = "Support the arm, then press Enter."


def support_prompt(names: str) -> str:
    """The question before torque goes off (its last sentence is ``SUPPORT``)."""
    return (f"Torque goes OFF next on {names}: those joints will go limp and the arm will fall "
            f"unless held. {SUPPORT}")


def calibrate(cfg: ArmConfig, bus: Bus, operator: Operator, **kwargs: object) -> Outcome:
    """Run the whole flow on an open ``bus``; see ``Calibration`` for the keyword arguments."""
    return Calibration(cfg, bus, operator, **kwargs).run()  # type: ignore[arg-type]


__all__ = ["MIN_MOVE_TICKS", "MIN_RANGE_DEG", "Calibration", "Outcome", "calibrate"]
