"""The config's ``[physics]``, ``[gripper]`` and ``[watch]`` tables, parsed and checked.

``[physics]`` describes the physical simulation (``--physics``) only; ``[gripper]`` the grasp's
default force; ``[watch]`` what armctl does about a servo's temperature, load and voltage during
moves and holds, on real servos as on simulated ones. Thresholds left out come from each servo
model's control table (its ``[watch]`` section), so one config suits mixed servos.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from armctl.bus.models import model_by_name
from armctl.errors import ConfigError

if TYPE_CHECKING:
    from collections.abc import Sequence

    from armctl.config.reader import Reader

WATCH_ACTIONS = ("stop", "lower", "limp")
THRESHOLDS = ("temperature_warn_c", "temperature_act_c", "load_warn_pct", "load_act_pct",
              "voltage_warn_v")


@dataclass(frozen=True)
class PhysicsSettings:
    payload_g: float = 0.0  # a mass held at the tip
    object_mm: float = 0.0  # diameter of an object between the gripper's jaws (0: none)
    ambient_c: float = 25.0
    supply_v: float | None = None  # None: the servo model's nominal supply
    supply_resistance_ohm: float = 0.1  # the supply's and its wiring's, shared by its servos


@dataclass(frozen=True)
class GraspSettings:
    force_pct: float = 30.0  # holding force, percent of the gripper servo's stall torque
    # contact: the load above this percent, or the position this many degrees behind the goal
    contact_load_pct: float = 15.0
    contact_lag_deg: float = 4.0
    speed_deg_s: float = 60.0  # closing speed


@dataclass(frozen=True)
class WatchSettings:
    rate_hz: float = 5.0  # status reads per second (one servo per control cycle, in turn)
    action: str = "stop"  # at an action threshold: stop the move / lower the force / limp
    # overrides of the servo models' thresholds (None: the model's)
    temperature_warn_c: float | None = None
    temperature_act_c: float | None = None
    load_warn_pct: float | None = None
    load_act_pct: float | None = None
    voltage_warn_v: float | None = None
    stall_cycles: int = 5  # load at its limit and the position not following, this many cycles


def _positive(t: Reader, key: str, default: float | None, *, zero_ok: bool = False,
              top: float | None = None) -> float | None:
    v = t.number(key, None)
    if v is None:
        return default
    if v < 0 or (v == 0 and not zero_ok):
        raise t.err(key, "must be positive" if not zero_ok else "must not be negative")
    if top is not None and v > top:
        raise t.err(key, f"must be at most {top:g}")
    return float(v)


def parse_physics(t: Reader) -> PhysicsSettings:
    d = PhysicsSettings()
    out = PhysicsSettings(
        payload_g=_positive(t, "payload_g", d.payload_g, zero_ok=True, top=5000) or 0.0,
        object_mm=_positive(t, "object_mm", d.object_mm, zero_ok=True, top=200) or 0.0,
        ambient_c=float(t.number("ambient_c", d.ambient_c)),
        supply_v=_positive(t, "supply_v", None, top=30),
        supply_resistance_ohm=_positive(t, "supply_resistance_ohm", d.supply_resistance_ohm,
                                        zero_ok=True, top=10) or 0.0,
    )
    if not -20 <= out.ambient_c <= 60:
        raise t.err("ambient_c", "must be between -20 and 60 C")
    t.finish()
    return out


#: how far above a servo model's ``voltage_min`` a simulated supply must be: the supply sags
#: under the servos' current (``supply_resistance_ohm``), and at the bottom of the range any load
#: takes it below the firmware's cut-off (an SO-101 on 4.0 V, 4.2 V: every move a voltage fault;
#: 4.4 V moved)
SUPPLY_HEADROOM = 0.10


def check_supply(physics: PhysicsSettings, models: Sequence[str], path: str | None) -> None:
    """``[physics] supply_v`` within the voltage range of every servo model on the arm (the
    models' ``voltage_min`` .. ``voltage_max``, the rated operating range, the bottom raised by
    ``SUPPLY_HEADROOM``): a supply outside it (0.001 V) left every physical move to fail with a
    voltage fault (exit 6) instead of the config being refused. Checked once the joints, and so
    the models, are known."""
    v = physics.supply_v
    if v is None:
        return

    for name in dict.fromkeys(models):
        m = model_by_name(name)
        lo = None if m.voltage_min is None else round(m.voltage_min * (1 + SUPPLY_HEADROOM), 2)
        hi = m.voltage_max
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            span = f"{lo:g}..{hi:g} V" if lo is not None and hi is not None else \
                f"at least {lo:g} V" if lo is not None else f"at most {hi:g} V"
            if lo is not None:
                span += (f": its {m.voltage_min:g} V minimum raised {SUPPLY_HEADROOM:.0%} for "
                         "the supply's sag under load")
            raise ConfigError(
                f"a supply of {v:g} V is outside the {m.name}'s operating range ({span})",
                path=path, key="physics.supply_v",
                hint="give the supply the servos are powered from, or leave supply_v out for "
                "the servo model's nominal one",
            )


def parse_grasp(t: Reader) -> GraspSettings:
    d = GraspSettings()
    out = GraspSettings(
        force_pct=_positive(t, "force_pct", d.force_pct, top=100) or d.force_pct,
        contact_load_pct=_positive(t, "contact_load_pct", d.contact_load_pct, top=100)
        or d.contact_load_pct,
        contact_lag_deg=_positive(t, "contact_lag_deg", d.contact_lag_deg, top=45)
        or d.contact_lag_deg,
        speed_deg_s=_positive(t, "speed_deg_s", d.speed_deg_s, top=720) or d.speed_deg_s,
    )
    t.finish()
    return out


def parse_watch(t: Reader) -> WatchSettings:
    d = WatchSettings()
    action = t.get("action", str, d.action)
    if action not in WATCH_ACTIONS:
        raise t.err("action", f"must be one of {', '.join(WATCH_ACTIONS)}, not {action!r}")
    values = {k: _positive(t, k, None, top=200) for k in THRESHOLDS}
    for lo, hi in (("temperature_warn_c", "temperature_act_c"), ("load_warn_pct", "load_act_pct")):
        a, b = values[lo], values[hi]
        if a is not None and b is not None and a > b:
            raise t.err(lo, f"the warning threshold ({a:g}) must not be above {hi} ({b:g})")
    cycles = t.get("stall_cycles", int, d.stall_cycles)
    if not 1 <= cycles <= 100:
        raise t.err("stall_cycles", "must be between 1 and 100")
    out = WatchSettings(
        rate_hz=_positive(t, "rate_hz", d.rate_hz, top=1000) or d.rate_hz,
        action=action,
        stall_cycles=cycles,
        temperature_warn_c=values["temperature_warn_c"],
        temperature_act_c=values["temperature_act_c"],
        load_warn_pct=values["load_warn_pct"],
        load_act_pct=values["load_act_pct"],
        voltage_warn_v=values["voltage_warn_v"],
    )
    if not math.isfinite(out.rate_hz):
        raise t.err("rate_hz", "must be a finite number")
    t.finish()
    return out
