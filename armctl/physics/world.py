"""``PhysicalWorld``: a MuJoCo arm driving the emulated servos' sensed registers.

Attached to a ``SimWire``, it becomes every configured servo's ``dynamics``: each access to a servo
first advances the physics to the wire's clock. Per advance it reads each servo's command (goal,
torque on/off, torque limit) straight from its registers, sets the actuator (a position controller
whose PWM duty saturates at the servo's limit, on the motor's torque-speed line, as
``_apply_commands`` says), steps MuJoCo, then writes back what the servo's sensors would read:
present position and speed, load (fraction of stall torque), current, temperature (first-order
thermal model), and the supply voltage (sagging with the total current through the supply's
resistance).

The emulated firmware's own protection (overload, overcurrent, overheating, supply limits, in
the bits the control tables define) is armctl.physics.firmware, run after every chunk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl.bus.models import model_by_name
from armctl.errors import ConfigError
from armctl.physics import firmware, require_mujoco
from armctl.physics.constants import ServoConstants, constants_for
from armctl.physics.mjcf import SceneOptions, build_mjcf
from armctl.plan.joints import angle_at, ticks_at
from armctl.plan.model import joint_map

if TYPE_CHECKING:
    from armctl.bus.base import Bus
    from armctl.bus.sim.servo import SimServo
    from armctl.bus.sim.wire import SimWire
    from armctl.config.loader import ArmConfig

AMBIENT_C = 25.0
# ohm: the supply's output resistance plus its wires and connectors, shared by every servo on
# it (a bench supply and 1 m of 20 AWG pair: ~0.05 ohm; a small 12 V brick and thin leads more).
# An estimate: ``[physics] supply_resistance_ohm`` sets it.
SUPPLY_RESISTANCE = 0.1
MAX_CHUNK = 0.05  # s: the thermal model and protection are updated at least this often
# The position controller reaches full output at this error with the default P gain (more P,
# proportionally less): fitted to a measured STS3215 sag of 1.8-2.6 deg at 35 % of stall (SO-ARM100
# issue 134), less the ~1 deg of backlash the same report measured: ~1 deg at 35 %, 3 deg at 100 %.
SATURATION_RAD = math.radians(3.0)
_DEFAULT_P = {"p_coefficient": 32, "position_p_gain": 640}
MOVING_TICKS_S = 8.0  # speed above which the moving flag is set
# At rest (every joint slower than REST_RAD_S for two chunks) with unchanged commands, nothing
# in the mechanics changes: time jumps ahead in JUMP_S pieces with only the thermal model and the
# protection timers running (exactly, they are first order), which is what makes a simulated
# ten-minute hold take milliseconds instead of 300 000 steps.
REST_RAD_S = 1e-3
JUMP_S = 1.0


@dataclass
class _Joint:
    name: str
    servo: SimServo
    consts: ServoConstants
    zero: float
    sign: float
    ticks_per_rad: float
    qadr: int
    dadr: int
    act: int
    temperature: float = AMBIENT_C
    current: float = 0.0
    supply: float = 12.0  # V, the supply this servo is on (its model's nominal, or the config's)
    voltage: float = 12.0  # V at the servo now (after the supply's sag)
    protection: firmware.Timers = field(default_factory=firmware.Timers)
    last_ticks: float = field(default=math.nan)
    pushed: tuple[object, ...] = ()  # what was last reported (unchanged: not written again)

    def angle(self, ticks: float) -> float:
        return angle_at(ticks, self.zero, self.sign, self.ticks_per_rad)

    def ticks(self, angle: float) -> float:
        return ticks_at(angle, self.zero, self.sign, self.ticks_per_rad)


class PhysicalWorld:
    """The arm ``cfg`` describes, simulated by MuJoCo behind ``wire``'s servos."""

    def __init__(
        self,
        cfg: ArmConfig,
        wire: SimWire,
        *,
        options: SceneOptions | None = None,
        ambient_c: float = AMBIENT_C,
        supply_v: float | None = None,
        supply_resistance: float = SUPPLY_RESISTANCE,
    ) -> None:
        self.mujoco: Any = require_mujoco()
        self.cfg = cfg
        self.options = options or SceneOptions()
        self.xml = build_mjcf(cfg, self.options)
        self.model: Any = self.mujoco.MjModel.from_xml_string(self.xml)
        self.data: Any = self.mujoco.MjData(self.model)
        self.clock = wire.clock
        self.ambient = ambient_c
        self.joints: list[_Joint] = []
        for jc, spec in zip(cfg.joints, joint_map(cfg.joints).joints, strict=True):
            servo = wire.servo(jc.servo_id)
            table = model_by_name(jc.model)
            jid = self.mujoco.mj_name2id(self.model, self.mujoco.mjtObj.mjOBJ_JOINT, jc.name)
            aid = self.mujoco.mj_name2id(self.model, self.mujoco.mjtObj.mjOBJ_ACTUATOR, jc.name)
            reg = servo.model.registers.get("present_voltage")
            stall = table.physics.get("rated_voltage_v", 12.0)
            nominal = float(reg.default * reg.scale) if reg is not None else float(stall)
            supply = float(supply_v) if supply_v is not None else nominal
            self.joints.append(_Joint(
                name=jc.name, servo=servo, consts=constants_for(table, supply),
                supply=supply, voltage=supply,
                zero=float(spec.zero_ticks), sign=float(spec.direction),
                ticks_per_rad=spec.ticks_per_rad, qadr=int(self.model.jnt_qposadr[jid]),
                dadr=int(self.model.jnt_dofadr[jid]), act=aid,
                temperature=ambient_c,
            ))
        # one supply per nominal voltage (a Koch arm's 12 V XL430s and 5 V XL330s), unless the
        # config names one; the supply also picks the winding of a model sold in two (above)
        self.supply_v = supply_v
        self.supply_resistance = supply_resistance
        self.t = self.clock.now()
        self._rest_chunks = 0
        self._last_command: tuple[float, ...] = ()
        self._pushed_at = math.nan
        grip = cfg.gripper
        if self.options.object_mm > 0 and grip is not None and grip.open_rad is not None:
            # the object is placed between open jaws
            j = self._joint(grip.name)
            j.servo.set("present_position", round(j.ticks(grip.open_rad)))
        for j in self.joints:
            self.data.qpos[j.qadr] = j.angle(j.servo.present)
        self.mujoco.mj_forward(self.model, self.data)
        for j in self.joints:
            j.servo.dynamics = self
        self._push()

    # ------------------------------------------------------------------ the servo-side hook
    def advance(self, now: float) -> None:
        """Bring the physics up to ``now`` and report it to every servo (once per instant: a
        packet touches a servo several times)."""
        if now == self._pushed_at:
            return
        if self._take_external_moves():
            self._rest_chunks = 0
        step = float(self.model.opt.timestep)
        while now - self.t >= step:
            command = self._apply_commands()
            if command != self._last_command:
                self._rest_chunks = 0
            self._last_command = command
            if self._rest_chunks >= 2:
                # a protection timer running: no further than it has left (it trips on time)
                left = min([JUMP_S] + [t for j in self.joints
                                       for t in firmware.timers_left(j.servo, j.protection)])
                n = max(1, int(min(now - self.t, max(left, step)) / step + 1e-9))
            else:
                n = max(1, int(min(now - self.t, MAX_CHUNK) / step + 1e-9))
                self.mujoco.mj_step(self.model, self.data, nstep=n)
                resting = bool(abs(self.data.qvel).max() < REST_RAD_S)
                self._rest_chunks = self._rest_chunks + 1 if resting else 0
            self.t += n * step
            self._update_electrics(n * step)
        self._push()

    def engage_all(self) -> None:
        """Torque on, holding where each servo is (a simulated arm otherwise starts limp and
        falls: right physically, useless for ``status --physics``)."""
        for j in self.joints:
            s = j.servo
            if "goal_position" in s.model.registers:
                s.set("goal_position", round(s.present))
            s.set("torque_enable", 1)

    def detach(self) -> None:
        for j in self.joints:
            j.servo.dynamics = None

    # ------------------------------------------------------------------ reading for tests/tools
    def angle(self, name: str) -> float:
        j = self._joint(name)
        return float(self.data.qpos[j.qadr])

    def torque(self, name: str) -> float:
        """The servo's output torque now, N m (signed, joint frame): what its duty drives less
        what the motor's back-EMF takes at the present speed."""
        return self._motor_torque(self._joint(name))

    def duty(self, name: str) -> float:
        """The servo's PWM duty now, as a fraction of full output (signed, joint frame)."""
        j = self._joint(name)
        tau = j.consts.stall_at(j.voltage)
        return float(self.data.actuator_force[j.act]) / tau if tau > 0 else 0.0

    def speed(self, name: str) -> float:
        """The joint's speed now, rad/s (joint frame)."""
        return float(self.data.qvel[self._joint(name).dadr])

    def temperature(self, name: str) -> float:
        return self._joint(name).temperature

    def stall_torque(self, name: str) -> float:
        """The joint's stall torque at the present (sagged) supply, N m."""
        j = self._joint(name)
        return j.consts.stall_at(j.voltage)

    @property
    def supply(self) -> float:
        """The (first servo's) supply voltage before any sag."""
        return self.joints[0].supply

    @property
    def voltage(self) -> float:
        """The (first servo's) voltage now."""
        return self.joints[0].voltage

    def supply_current(self, name: str) -> float:
        """The total current (A) drawn from the supply ``name``'s servo is on."""
        supply = self._joint(name).supply
        return sum(j.current for j in self.joints if j.supply == supply)

    def contact_force(self) -> float:
        """Normal force (N) between the gripper's jaw and the object, 0 without contact."""
        total = 0.0

        force = np.zeros(6)
        for i in range(self.data.ncon):
            self.mujoco.mj_contactForce(self.model, self.data, i, force)
            total += abs(float(force[0]))
        return total

    def _joint(self, name: str) -> _Joint:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(name)

    # ------------------------------------------------------------------ internals
    def _take_external_moves(self) -> bool:
        """A horn moved by a test (``set('present_position')``, turned by hand): the body
        follows, at rest. True if one did."""
        moved = False
        for j in self.joints:
            present = j.servo.present
            if not math.isnan(j.last_ticks) and abs(present - j.last_ticks) > 0.5:
                self.data.qpos[j.qadr] = j.angle(present)
                self.data.qvel[j.dadr] = 0.0
                moved = True
        if moved:
            self.mujoco.mj_forward(self.model, self.data)
        return moved

    def _torque_fraction(self, j: _Joint) -> float:
        """The servo's torque limit as a fraction of its stall torque, from its registers."""
        s = j.servo
        regs = s.model.registers
        if "torque_limit" in regs:  # Feetech (and Dynamixel 1.0)
            reg = regs["torque_limit"]
            fraction = min(1.0, s.peek("torque_limit") * reg.scale)
            if firmware.overload_limited(j.servo):
                fraction = min(fraction, s.peek("protective_torque") / 100.0)
            return fraction
        if "goal_current" in regs and s.peek("operating_mode") == 5:  # current-based position
            amps = abs(s.peek("goal_current")) * regs["goal_current"].scale
            return min(1.0, max(0.0, amps - j.consts.idle_current) / j.consts.stall_current)
        if "goal_pwm" in regs and "pwm_limit" in regs:  # Dynamixel X: PWM caps the output
            top = max(1, regs["goal_pwm"].max or 885)
            return min(abs(s.peek("goal_pwm")), s.peek("pwm_limit")) / top
        return 1.0

    def _gain(self, j: _Joint, tau: float) -> float:
        """P gain, N m/rad, from the servo's own P register."""
        s = j.servo
        for reg, default in _DEFAULT_P.items():
            if reg in s.model.registers:
                return tau * max(s.peek(reg), 1) / default / SATURATION_RAD
        return tau / SATURATION_RAD

    def _motor_torque(self, j: _Joint) -> float:
        """Output torque, N m: the duty's share of the stall torque less the back-EMF's (the
        joint damping set in ``_apply_commands``); 0 with torque off."""
        if not j.servo.torque_on:
            return 0.0
        return float(self.data.actuator_force[j.act] + self.data.qfrc_damper[j.dadr])

    def _apply_commands(self) -> tuple[float, ...]:
        """Set every actuator from its servo's registers; returns what was set (to tell a
        change).

        The servo as a DC motor on PWM (armctl.physics.constants): its position controller sets
        the duty, proportional to the position error and saturating at the duty limit (the
        torque limit, goal PWM or PWM limit register), which MuJoCo's actuator is (force =
        stall torque x duty, clamped); the back-EMF is the joint's damping (stall torque / no-load
        speed), outside that clamp. Together: ``torque = stall * (duty - speed / no_load)``, the
        torque-speed line, so a fast move has less torque to spare and lags more. In
        current-based position mode the clamp is the goal current's torque instead, with the
        same damping (exact at rest, where a grasp holds; conservative while moving)."""
        m, d = self.model, self.data
        out: list[float] = []
        for j in self.joints:
            tau = j.consts.stall_at(j.voltage)
            on = j.servo.torque_on and j.servo.in_position_mode()
            limit = tau * self._torque_fraction(j) if on else 0.0
            kp = self._gain(j, tau) if on else 0.0
            # the motor's back-EMF (torque off: the bridge is open, nothing brakes)
            kv = j.consts.back_emf_damping if on else 0.0
            m.actuator_gainprm[j.act, 0] = kp
            m.actuator_biasprm[j.act, 1] = -kp
            m.dof_damping[j.dadr] = kv
            m.actuator_forcerange[j.act, 0] = -max(limit, 1e-9)
            m.actuator_forcerange[j.act, 1] = max(limit, 1e-9)
            d.ctrl[j.act] = j.angle(j.servo.goal_ticks()) if on else d.qpos[j.qadr]
            # rounded: the supply's sag moves these by far less than matters
            out.extend((round(kp, 3), round(limit, 3), round(float(d.ctrl[j.act]), 5) if on
                        else -99.0))
        return tuple(out)

    def _update_electrics(self, dt: float) -> None:
        totals: dict[float, float] = {}
        for j in self.joints:
            torque = self._motor_torque(j)
            j.current = j.consts.current_for(torque) if j.servo.torque_on else \
                j.consts.idle_current
            totals[j.supply] = totals.get(j.supply, 0.0) + j.current
            power = j.consts.heating(j.current)
            j.temperature = j.consts.temperature(j.temperature, self.ambient, power, dt)
        for j in self.joints:
            j.voltage = max(0.0, j.supply - self.supply_resistance * totals[j.supply])
        for j in self.joints:
            on = j.servo.torque_on
            tau = j.consts.stall_at(j.voltage)
            duty = abs(float(self.data.actuator_force[j.act])) / tau if tau > 0 and on else 0.0
            firmware.protect(j.servo, j.protection, temperature=j.temperature, current=j.current,
                             voltage=j.voltage, duty=duty,
                             speed=abs(float(self.data.qvel[j.dadr])), dt=dt)

    def _push(self) -> None:
        self._pushed_at = self.clock.now()
        for j in self.joints:
            angle = float(self.data.qpos[j.qadr])
            speed = float(self.data.qvel[j.dadr]) * j.sign * j.ticks_per_rad
            ticks = j.ticks(angle)
            # the load reported is the output torque's share of stall (the STS firmware's Present
            # Load is documented as the PWM duty, which while moving also carries the back-EMF's
            # share: not modelled, so a reading means torque at any speed)
            torque = self._motor_torque(j)
            tau = j.consts.stall_at(j.voltage)
            load = j.sign * torque / tau if tau > 0 else 0.0
            regs: dict[str, int] = {}
            model = j.servo.model.registers
            if "present_load" in model:
                regs["present_load"] = round(load / model["present_load"].scale)
            if "present_current" in model:
                cur = math.copysign(j.current, load) if j.servo.torque_on else 0.0
                regs["present_current"] = round(cur / model["present_current"].scale)
            if "present_temperature" in model:
                regs["present_temperature"] = round(j.temperature)
            if "present_voltage" in model:
                regs["present_voltage"] = round(j.voltage / model["present_voltage"].scale)
            state = (round(ticks, 4), round(speed, 2), tuple(regs.values()),
                     j.servo.present)
            if state != j.pushed:
                j.servo.apply_physical(ticks, speed, abs(speed) > MOVING_TICKS_S, regs)
                j.pushed = (round(ticks, 4), round(speed, 2), tuple(regs.values()),
                            j.servo.present)
            j.last_ticks = j.servo.present


def attach(cfg: ArmConfig, bus: Bus, **kwargs: Any) -> PhysicalWorld:
    """Put a ``PhysicalWorld`` behind a simulated bus (``bus.sim``)."""

    wire = bus.sim
    if wire is None:
        raise ConfigError("the physical simulation needs the simulated bus",
                          hint="add dry_run=True, or use a config with backend = 'sim'",
                          param="dry_run")
    return PhysicalWorld(cfg, wire, **kwargs)


def attach_configured(cfg: ArmConfig, bus: Bus) -> PhysicalWorld:
    """``--physics``: the world the config's ``[physics]`` table describes, behind ``bus``."""

    if not bus.simulated:
        raise ConfigError("physics simulates the arm; it needs the simulated bus",
                          hint="add dry_run=True (or use a config with backend = 'sim')",
                          param=("physics", "dry_run"))
    p = cfg.physics
    return attach(cfg, bus, options=SceneOptions(payload_kg=p.payload_g / 1000.0,
                                                 object_mm=p.object_mm),
                  ambient_c=p.ambient_c, supply_v=p.supply_v,
                  supply_resistance=p.supply_resistance_ohm)
