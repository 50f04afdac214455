"""Giving new servos their ids and baud rate, one servo at a time.

Every new servo ships as id 1 (Dynamixel X and MX at 57,600 bps, Feetech and AX at 1 Mbps), so
a freshly built arm cannot be addressed until each servo has been connected alone and told its
id. This module does that safely: the servo must answer, the new id must be free, torque is off
(EEPROM rules), and every write is verified (the id by pinging the servo at its new id, the baud
rate by pinging it at its new speed; on failure the bus goes back to the old speed and says so).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from armctl.bus.models import model_by_name, model_by_number
from armctl.errors import BusError, BusTimeoutError, ConfigError, CorruptReplyError, UsageError

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.bus.models import ModelTable
    from armctl.config.loader import ArmConfig

log = logging.getLogger(__name__)

# Where new servos are found: Dynamixel X and MX ship at 57,600 bps, Feetech and AX at 1 Mbps.
_FACTORY_BAUDS = {"dynamixel": (57_600, 1_000_000), "feetech": (1_000_000,)}


class ConnectPrompt(str):
    """The words asking for one joint's servo to be connected, and which joint that is
    (``joint``): a dry run plugs that joint's emulated servo in without reading the words."""

    joint: str

    def __new__(cls, text: str, joint: str) -> ConnectPrompt:
        prompt = super().__new__(cls, text)
        prompt.joint = joint
        return prompt


@dataclass(frozen=True)
class Found:
    servo_id: int
    baudrate: int
    model: ModelTable


def find_single_servo(
    bus: Bus, baudrates: Iterable[int], likely_ids: Iterable[int] = (1,), full_scan: int = 2,
    also_ask: Iterable[int] = (),
) -> Found:
    """The one servo on the bus: tried at the likely ids at each speed, then every id at the
    first ``full_scan`` speeds (a full scan costs ~34 ms per id on a 16 ms adapter, so it is the
    fallback, not the first try).

    Two servos answering are refused: ids are set one servo at a time. Two servos sharing the id
    asked collide on the wire, which shows as a corrupt reply; that is refused too. When a
    likely id answers, ``also_ask`` (the arm's other ids: where servos already set up answer)
    are asked too before the servo is taken as alone: a few pings, where a scan of every id
    would cost seconds per joint on a 16 ms adapter.
    """

    likely = list(dict.fromkeys(likely_ids))
    tried: list[int] = []
    speeds = list(dict.fromkeys(baudrates))
    for phase in ("likely", "scan"):
        for k, bps in enumerate(speeds):
            if phase == "scan" and k >= full_scan:
                break
            try:
                bus.set_baudrate(bps)
            except ConfigError:
                continue  # a speed this SDK cannot set
            if bps not in tried:
                tried.append(bps)
            hits: dict[int, int] = {}
            try:
                if phase == "likely":
                    for sid in likely:
                        try:
                            hits[sid] = bus.ping(sid)
                        except BusTimeoutError:
                            continue
                else:
                    hits = bus.scan(range(253))
            except CorruptReplyError:
                raise BusError(
                    f"garbled replies at {bps} bps: two servos may share an id",
                    hint="connect only the servo you want to set up",
                ) from None
            if len(hits) > 1:
                ids = ", ".join(str(i) for i in sorted(hits))
                raise BusError(
                    f"more than one servo answers at {bps} bps (ids {ids})",
                    hint="connect only the servo you want to set up",
                )
            if hits and phase == "likely":
                # a likely id answered; the servos already set up answer at their own ids, and
                # a write to this one must not be the first sign of them: they are asked at
                # this speed (the only speed whose servos would hear the write)
                others = sorted(set(_answering(bus, bps, set(also_ask) - set(hits))))
                if others:
                    ids = ", ".join(str(i) for i in sorted({*hits, *others}))
                    raise BusError(
                        f"more than one servo answers at {bps} bps (ids {ids}); nothing was "
                        "written", hint="connect only the servo you want to set up")
            if hits:
                ((sid, number),) = hits.items()
                return Found(sid, bps, model_by_number(number, vendor=bus.backend))
    speeds_txt = ", ".join(str(b) for b in tried)
    raise BusTimeoutError(
        f"no servo answers at {speeds_txt} bps",
        hint="check its power and cable (and that it is the only one connected)",
    )


def _answering(bus: Bus, bps: int, ids: Iterable[int]) -> list[int]:
    out = []
    try:
        for sid in sorted(ids):
            try:
                bus.ping(sid)
            except BusTimeoutError:
                continue
            out.append(sid)
        return out
    except CorruptReplyError:
        raise BusError(f"garbled replies at {bps} bps: two servos may share an id; nothing was "
                       "written", hint="connect only the servo you want to set up") from None


def order_joints(names: list[str], order: str) -> list[str]:
    """The order the joints are set up in. ``gripper-first`` (the default) is LeRobot's
    (``lerobot-setup-motors`` asks for the gripper's motor first, then back down the chain to
    the base), so a person following either guide connects the same servo at each step;
    ``base-first`` is the config's order."""
    if order == "gripper-first":
        return list(reversed(names))
    if order == "base-first":
        return list(names)
    raise UsageError(f"order takes gripper-first or base-first, not {order!r}",
                     hint="e.g. order=gripper-first", param="order")


def set_id(bus: Bus, old: int, new: int) -> ModelTable:
    """Move the servo at ``old`` to ``new``; verified by a ping at ``new`` with the same model."""
    if not 0 <= new <= 252:
        raise UsageError(f"servo id {new} is outside 0..252", hint="give an id from 0 to 252")
    model = bus.check_model(old, bus.model_of(old), expected_by="a moment ago it was",
                            hint="connect only the servo you want to set up")
    if new == old:
        return model
    try:
        other = bus.ping(new)
    except BusTimeoutError:
        other = None
    if other is not None:
        raise BusError(
            f"id {new} is already taken on this bus (model number {other})",
            servo_id=new,
            hint="give the servo another id, or disconnect the one at that id",
        )
    _torque_off(bus, old)
    bus.write_eeprom(old, "id", new)
    return model


def set_baudrate(bus: Bus, servo_id: int, bps: int) -> None:
    """Switch the servo to ``bps`` and follow it; verified at the new speed (the register read
    back, the EEPROM locked again, a ping with the same model)."""
    model = bus.model_of(servo_id)
    value = model.baud_value(bps)
    if value is None:
        rates = ", ".join(str(b) for b in sorted(model.baud_rates.values()))
        raise UsageError(f"{model.name} cannot run at {bps} bps", hint=f"use one of {rates}")
    old_bps = bus.baudrate
    if old_bps == bps:
        return
    _torque_off(bus, servo_id)
    try:
        # the servo switches as soon as the register is written; write_eeprom follows it to
        # bps, locks the EEPROM there and reads the register back
        bus.write_eeprom(servo_id, "baud_rate", value)
        if bus.baudrate != bps:  # a model whose table does not map the value to a speed
            bus.set_baudrate(bps)
        number = bus.ping(servo_id)
    except BusError as exc:
        if bus.baudrate == old_bps:
            raise  # failed before the switch: the servo is where it was
        bus.set_baudrate(old_bps)
        raise BusError(
            f"servo {servo_id} does not answer at {bps} bps after the change ({exc.message})",
            servo_id=servo_id,
            hint=f"it may still be at {old_bps} bps: `armctl scan --all-baudrates` finds it",
        ) from None
    bus.check_model(servo_id, model, who=f"at {bps} bps, id {servo_id}", number=number,
                    expected_by="before the change it was",
                    hint="another servo may share the id at that speed")


def _torque_off(bus: Bus, servo_id: int) -> None:
    model = bus.model_of(servo_id)
    if "torque_enable" in model.registers and bus.read(servo_id, "torque_enable"):
        bus.set_torque([servo_id], False)


def assign_ids(
    cfg: ArmConfig,
    bus: Bus,
    *,
    wait: Callable[[ConnectPrompt], None],
    say: Callable[[str], None],
    joints: Iterable[str] | None = None,
    order: str = "gripper-first",
) -> list[tuple[str, Found]]:
    """Guided setup of a whole arm: for each joint, connect only its servo, then press Enter.

    Each servo is found wherever it is (factory id 1 at its factory speed, or anywhere), moved to
    the joint's id and to the config's baud rate, and checked against the config's model.
    ``order``: see ``order_joints``.
    """

    names = order_joints(list(joints) if joints is not None else [j.name for j in cfg.joints],
                         order)
    say(f"order: {', '.join(names)}"
        + (" (gripper first, as LeRobot's setup-motors)" if order == "gripper-first" else ""))
    # The config's id -> model map describes the finished arm, not the bus as it is now (new
    # servos all sit at id 1): forget it, and learn each servo's model from its ping instead.
    bus.models.clear()
    bus.forget_plans()
    done: list[tuple[str, Found]] = []
    speeds = [cfg.bus.baudrate, *_FACTORY_BAUDS.get(cfg.bus.family, ()), *type(bus).BAUDRATES]
    for name in names:
        j = cfg.joint(name)
        want = model_by_name(j.model)
        wait(ConnectPrompt(
            f"Connect ONLY the servo for joint {j.name!r} ({want.name}) to the bus, power it, "
            "then press Enter", j.name))
        found = find_single_servo(bus, speeds, likely_ids=(1, j.servo_id),
                                  also_ask=[k.servo_id for k in cfg.joints])
        bus.check_model(found.servo_id, want, who=f"the servo connected for {j.name!r}",
                        number=found.model.model_number,
                        hint="connect the right servo, or fix the config's model")
        bus.models[found.servo_id] = found.model
        set_id(bus, found.servo_id, j.servo_id)
        set_baudrate(bus, j.servo_id, cfg.bus.baudrate)
        say(
            f"{j.name}: id {found.servo_id} -> {j.servo_id}, {found.baudrate} -> "
            f"{cfg.bus.baudrate} bps, verified"
        )
        done.append((name, found))
    return done


def factory_servo_plugger(cfg: ArmConfig, bus: Bus) -> Callable[[ConnectPrompt], None]:
    """For ``setup-ids --dry-run``: each prompt "connects" a new servo of the joint's model, as
    it ships (id 1, factory speed), to the simulated bus, after "unplugging" the previous one."""

    wire = bus.sim
    if wire is None:
        raise ConfigError("setup-ids with dry_run plugs emulated servos in: it needs the "
                          "simulated bus", param="dry_run")
    for sid in list(wire.servos):
        wire.servos.pop(sid)

    def plug(prompt: ConnectPrompt) -> None:
        j = cfg.joint(prompt.joint)
        for sid in list(wire.servos):
            wire.servos.pop(sid)
        table = model_by_name(j.model)
        servo = wire.add_servo(1, table)
        factory = _FACTORY_BAUDS.get(table.vendor, (1_000_000,))[0]
        value = table.baud_value(factory)
        if value is not None:
            servo.set("baud_rate", value)

    return plug
