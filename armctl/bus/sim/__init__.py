"""The simulated servo bus: emulated servos behind a ``serial.Serial`` stand-in (``SimWire``)."""

from armctl.bus.sim.faults import Faults
from armctl.bus.sim.servo import SimServo
from armctl.bus.sim.trace import DecodedInstruction, TraceEntry
from armctl.bus.sim.wire import SimWire

__all__ = ["DecodedInstruction", "Faults", "SimServo", "SimWire", "TraceEntry"]
