"""From "what the user asked for" to a bus: config, port override, dry run, the demo arm.

The rules a user can rely on:

* no ``--config`` (and no ``ARMCTL_CONFIG``): the built-in demo arm, on the simulated bus, and
  every run says so;
* a config with ``backend = "sim"``: its servos, emulated;
* a config for real hardware: its port, or ``--port``; no port is an error, never a silent
  fall-back to the simulator;
* ``--dry-run``: the config's servos emulated. With a port (``--port`` or the config's), the real
  port is first opened **read-only** (``armctl.bus.readonly``): the servos are pinged, their
  models checked and their present positions (and homing offsets) read, and the emulated servos
  start exactly there, so the preview plans from where the arm is. Nothing is ever written to the
  real port. Without a port the emulated arm starts at the config's rest pose, else at zero, and
  the CLI says so (``StartPose.describe``).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from armctl.arm import demo_state as demo_state
from armctl.bus.discovery import no_port_error
from armctl.bus.models import model_by_name
from armctl.bus.protocol import wire_for
from armctl.bus.readonly import ReadOnlyBus
from armctl.bus.settings import build_bus
from armctl.bus.tap import PacketPrinter
from armctl.clock import VirtualClock
from armctl.errors import ArmError, BusError, PortUnavailableError

# lazy imports: the config reader and the joint map load numpy (+100 ms measured); a bus tool
# (scan, ping, status) that reads no config must not pay it

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.clock import Clock
    from armctl.config.loader import ArmConfig, JointConfig


def is_simulated(cfg: ArmConfig, dry_run: bool = False) -> bool:
    return dry_run or cfg.bus.backend == "sim"


@dataclass(frozen=True)
class StartPose:
    """Where a simulated arm starts, and why.

    ``source`` is ``"port"`` (read from the real arm on ``port``), ``"rest pose"`` or ``"zero"``
    (assumed). ``ticks`` are the present-position readings per servo id, ``homing_offsets`` the
    offsets behind them, ``angles`` the joints' angles (rad) those readings mean.
    """

    source: str
    ticks: Mapping[int, int]
    angles: Mapping[str, float]
    homing_offsets: Mapping[int, int] = field(default_factory=dict)
    port: str | None = None

    def degrees(self) -> str:
        return ", ".join(f"{n} {math.degrees(v):.1f}" for n, v in self.angles.items()) + " deg"

    def describe(self) -> str:
        """One line for the dry run's announcement."""
        if self.source == "port":
            return (f"read the arm's present pose from {self.port} (read-only, nothing written): "
                    f"{self.degrees()}; simulating from there")
        if self.source == "last run":
            return f"the demo arm starts where the last run left it: {self.degrees()}"
        where = "its rest pose" if self.source == "rest pose" else "zero (no rest pose configured)"
        return (f"no port to read the arm's pose from: assuming it starts at {where}: "
                f"{self.degrees()} (pass --port to start from where the arm is)")

    def as_dict(self) -> dict[str, object]:
        return {"from": self.source, "port": self.port,
                "joints_deg": {n: round(math.degrees(v), 3) for n, v in self.angles.items()},
                "ticks": {str(k): v for k, v in self.ticks.items()}}


def dry_run_port(cfg: ArmConfig, port: str | None = None) -> str | None:
    """The real port a dry run reads the arm's pose from: ``--port`` or the config's, for a config
    of real hardware (a ``backend = "sim"`` config has no real arm to read)."""
    if cfg.bus.backend == "sim":
        return None
    return port or cfg.bus.port or None


def assumed_start(cfg: ArmConfig) -> StartPose:
    """The config's rest pose (clamped into each joint's range), else zero, in ticks. The
    built-in demo arm starts where the last run left it (``armctl.arm.demo_state``), if it can."""

    from armctl.plan.model import joint_map  # here: +100 ms measured (numpy: bus tools need none)

    jm = joint_map(cfg.joints)
    if cfg.builtin:
        last = demo_state.remembered(cfg, jm)
        if last is not None:
            q = jm.angles_from_dict(last)
            return StartPose("last run", dict(last),
                             {j.name: float(v) for j, v in zip(cfg.joints, q, strict=True)})

    ticks: dict[int, int] = {}
    angles: dict[str, float] = {}
    offsets: dict[int, int] = {}
    rest = cfg.motion.rest_pose
    for j, spec in zip(cfg.joints, jm.joints, strict=True):
        angle = min(max(rest.get(j.name, 0.0), j.min_rad), j.max_rad)
        ticks[j.servo_id] = round(spec.ticks(angle))
        angles[j.name] = angle
        if j.homing_offset is not None:
            offsets[j.servo_id] = j.homing_offset
    return StartPose("rest pose" if rest else "zero", ticks, angles, offsets)


def read_start(
    cfg: ArmConfig,
    port: str | None = None,
    *,
    bus: Bus | None = None,
    trace: Callable[[str, bytes], None] | None = None,
) -> StartPose:
    """Read where the real arm is, through a read-only bus: ping every joint's servo and check
    its model (as a real run does before moving), then read the present positions and, where the
    model has one, the homing offset. ``bus`` (unopened) replaces the config's port, e.g. a bus
    on a ``SimWire`` in tests. Nothing is written, whatever happens."""

    if bus is None:
        device = dry_run_port(cfg, port)
        if device is None:
            raise PortUnavailableError(f"no serial device to read arm {cfg.name!r} from",
                                       hint="pass port=DEVICE", param="port")
        bus = make_bus(cfg, port=device, trace=trace)
    ro = ReadOnlyBus(bus)
    with ro:
        for j in cfg.joints:
            check_joint_servo(ro, j, f"dry run: joint {j.name!r} (servo id {j.servo_id}) on "
                                     f"{ro.port}")
        ids = [j.servo_id for j in cfg.joints]
        ticks = ro.read_positions(ids)
        offsets = {j.servo_id: ro.read(j.servo_id, "homing_offset") for j in cfg.joints
                   if "homing_offset" in model_by_name(j.model).registers}
    from armctl.plan.model import joint_map  # here: +100 ms measured (numpy: bus tools need none)

    q = joint_map(cfg.joints).angles_from_dict(ticks)
    angles = {j.name: float(v) for j, v in zip(cfg.joints, q, strict=True)}
    return StartPose("port", {sid: int(ticks[sid]) for sid in ids}, angles, offsets,
                     port=ro.port)


def dry_run_start(
    cfg: ArmConfig,
    port: str | None = None,
    *,
    bus: Bus | None = None,
    trace: Callable[[str, bytes], None] | None = None,
) -> StartPose:
    """Where a dry run of ``cfg`` starts: read from the real arm when there is a port (or
    ``bus``), else assumed (``assumed_start``)."""
    if bus is not None or dry_run_port(cfg, port):
        return read_start(cfg, port, bus=bus, trace=trace)
    return assumed_start(cfg)


def check_joint_servo(bus: Bus, j: JointConfig, who: str | None = None) -> None:
    """The joint's servo answers a ping, with the model the config names (``Bus.check_model``):
    the check a real run (``Arm.check_servos``) and a dry run's read of the real arm
    (``read_start``) make before anything moves. ``who`` names the servo in the "does not
    answer" message."""
    try:
        number = bus.ping(j.servo_id)
    except BusError as exc:
        who = who or f"joint {j.name!r} (servo id {j.servo_id})"
        exc.message = f"{who} does not answer: {exc.message}"
        exc.args = (exc.message,)
        raise
    bus.check_model(j.servo_id, j.model, who=f"joint {j.name!r}: servo id {j.servo_id}",
                    number=number)


def make_bus(
    cfg: ArmConfig,
    *,
    port: str | None = None,
    simulate: bool = False,
    clock: Clock | None = None,
    trace: Callable[[str, bytes], None] | None = None,
    start: StartPose | None = None,
) -> Bus:
    """An unopened bus for ``cfg`` (``armctl.bus.settings.build_bus`` from its ``[bus]``
    section). Simulated servos start at ``start`` (default: the arm's rest, or zero, pose,
    with the config's homing offsets); nothing is read here."""

    simulated = simulate or cfg.bus.backend == "sim"
    if not simulated and not (port or cfg.bus.port):
        exc = no_port_error(f"no serial port configured for arm {cfg.name!r}",
                            extra="set bus.port in the config, or add dry_run=True to simulate")
        exc.params = ("dry_run",)
        raise exc
    if simulated and clock is None:
        clock = VirtualClock()
    bus = build_bus(cfg.bus, servos=cfg.servo_map(), port=port, simulate=simulate, clock=clock)
    if simulated:
        _place_sim_servos(bus, cfg, start or assumed_start(cfg))
    bus.tap = trace
    return bus


def trace_printer(cfg: ArmConfig) -> Callable[[str, bytes], None]:
    """``--trace``: print every packet of ``cfg``'s bus on stderr."""
    return trace_printer_for(cfg.bus.family, cfg.bus.protocol)


def trace_printer_for(family: str, protocol: float | None) -> Callable[[str, bytes], None]:
    """``--trace`` for a bus no config describes (the bus tools' ``--backend``)."""

    return PacketPrinter(wire_for(family, protocol), sys.stderr)


def _place_sim_servos(bus: Bus, cfg: ArmConfig, start: StartPose) -> None:
    """Put each emulated servo where ``start`` says: its homing offset first, then its horn
    where the readings say (a calibrated config's ticks are offset-applied readings)."""
    wire = bus.sim
    if wire is None:
        return
    for j in cfg.joints:
        servo = wire.servos.get(j.servo_id)
        if servo is None:
            continue
        if "return_delay" in servo.model.registers:
            # the emulated arm is one set up as `armctl doctor` advises (a factory XL430
            # waits 500 us before every reply; `sim-bus` and tests can set it back)
            servo.set("return_delay", 0)
        offset = start.homing_offsets.get(j.servo_id)
        if offset is not None and "homing_offset" in servo.model.registers:
            servo.set("homing_offset", offset)
        ticks = start.ticks[j.servo_id]
        servo.set("present_position", ticks)
        if start.source == "port" and servo.get("present_position") != ticks:
            raise ArmError(
                f"dry run: the simulated servo {j.servo_id} cannot start where the real one is "
                f"(it reads {ticks}, the simulation {servo.get('present_position')})",
                hint="run `armctl status` to see the servo's readings",
            )
