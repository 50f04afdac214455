"""Register values to and from servos: the layer of ``Bus`` that moves them.

``RegisterBus`` speaks ids, register names and raw integer values. It holds the backend hooks
(``_raw_*``, implemented by ``armctl.bus.sdk.base`` on the vendor SDKs), register lookup in the
control tables, value checking and the tables' codec (``Register.to_raw``/``from_raw``), byte
order, single and sync reads and writes (on cached ``SyncPlan``s: the register lookups, bounds
and prebuilt packets (``armctl.bus.sdk.hotpath``) for one (register, ids) pair are built once, so a
control cycle costs less than the SDK's own packet work; ``scripts/bench_bus.py`` measures it),
bounded retries and the translation of a status packet's error field. What a controller asks
of servos built on these (model checks, torque, status, units, speed caps, EEPROM) is
``armctl.bus.base.Bus``.
"""

from __future__ import annotations

import abc
import functools
import logging
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal, TypeVar

from armctl.bounds import RETRIES
from armctl.bus import sdk_errors
from armctl.bus.defaults import DEFAULT_BAUDRATE, DEFAULT_RETRIES
from armctl.bus.models import ModelTable, Register, model_by_name, model_by_number
from armctl.bus.values import as_int
from armctl.clock import Clock, RealClock
from armctl.errors import (
    BusError,
    BusTimeoutError,
    ConfigError,
    CorruptReplyError,
    ServoError,
    UnsupportedError,
)

if TYPE_CHECKING:
    from armctl.bus.sim.wire import SimWire
    from armctl.telemetry import Publisher

log = logging.getLogger(__name__)

T = TypeVar("T")
_MAX_BLOCK = 64  # bytes: a span of registers longer than this is read register by register
ByteOrder = Literal["little", "big"]

@dataclass(eq=False)
class SyncPlan:
    """Everything one sync packet for (register, ids) needs, computed once and cached.

    ``handle`` is the backend's own per-plan object where it needs one (Dynamixel 1.0's Bulk
    Read parameter list).
    """

    name: str
    address: int
    size: int
    ids: tuple[int, ...]
    regs: tuple[Register, ...]
    bounds: tuple[tuple[int, int], ...]
    orders: tuple[ByteOrder, ...]
    signed: bool
    handle: Any = None
    mode: str = "sync"  # backend's choice: "sync", "bulk", "sequential"
    #: the backend's own per-plan values for the hot path (``SdkBus``: the reply timer's byte
    #: count, each reply's id, byte order and the ids answering after it, the error wording),
    #: computed on the plan's first use so that a control cycle re-derives none of them
    rx: Any = None
    #: the backend's prebuilt packet work for this plan (``SdkBus``: ``armctl.bus.sdk.hotpath``'s
    #: ``ReadFrames`` or ``WriteFrames``), built on first use
    frames: Any = None
    #: every servo's bounds and byte order are the same (one model on the bus): ``sync_write``
    #: checks all values against ``bounds[0]`` in one pass
    uniform: bool = False


class RegisterBus(abc.ABC):
    """One serial bus's register traffic (one port, one baud rate, one protocol); see the
    module docstring. ``Bus`` is the class to use."""

    backend: ClassVar[str]
    #: baud rates the vendor's servos can be set to (``scan --all-baudrates`` tries these)
    BAUDRATES: ClassVar[tuple[int, ...]] = ()
    #: the emulated servos' wire when this bus runs on a ``SimWire`` (set by
    #: ``armctl.bus.simbus``), else None: the one answer to "is this bus simulated?"
    sim: SimWire | None = None
    #: where the holder of a real port publishes what it reads and writes (``armctl.telemetry``)
    telemetry: Publisher | None = None

    def __init__(
        self,
        port: str,
        baudrate: int = DEFAULT_BAUDRATE,
        *,
        protocol: float | None = None,
        servos: Mapping[int, str] | None = None,
        retries: int = DEFAULT_RETRIES,
        clock: Clock | None = None,
    ) -> None:
        problem = RETRIES.problem(retries)
        if problem:
            raise ConfigError(f"retries {problem}", key="retries")
        self.port = port
        self.baudrate = int(baudrate)
        self.protocol = protocol
        self.retries = retries
        #: the time of this bus's world: real time, or the emulated servos' clock (the arm and
        #: the bus tools wait on it)
        self.clock: Clock = clock if clock is not None else RealClock()
        self.models: dict[int, ModelTable] = {}
        for sid, name in (servos or {}).items():
            self.models[int(sid)] = model_by_name(name)
        self.is_open = False
        self._lock = threading.RLock()
        # ``--trace``: called with ("tx" | "rx", bytes) for everything on the wire (set before open)
        self.tap: Callable[[str, bytes], None] | None = None
        self._write_plans: dict[tuple[str, tuple[int, ...]], SyncPlan] = {}
        self._read_plans: dict[tuple[str, tuple[int, ...]], SyncPlan] = {}
        # ids whose torque we know to be on (written or read); see FeetechBus's goal guard
        self._torque_on: set[int] = set()

    @property
    def simulated(self) -> bool:
        """The servos behind this bus are emulated (``sim`` is their wire)."""
        return self.sim is not None

    @property
    def replies_take_time(self) -> bool:
        """Whether a reply crosses a wire after its request (a real port, or an emulation in
        real time, ``SimWire.realtime``), rather than being there the moment the request is
        written (the in-process emulator answers inside the write). Asking ahead
        (``sync_read_ask``) gains only where replies take time; elsewhere it only ages them."""
        return self.sim is None or bool(self.sim.realtime)

    @abc.abstractmethod
    def open(self) -> None:
        """Open the port. Raises ``PortUnavailableError`` (or ``PortBusyError``)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Close the port. Idempotent; never raises for an already-closed or vanished port."""

    @abc.abstractmethod
    def set_baudrate(self, baudrate: int) -> None:
        """Talk at another speed on the same open port (``scan --all-baudrates``)."""

    def forget_plans(self) -> None:
        """Drop cached sync plans: after ids or models changed, and when the port goes (SDK
        group objects are bound to one port object)."""
        self._write_plans.clear()
        self._read_plans.clear()

    # ----------------------------------------------------------------- raw access (backends)
    @abc.abstractmethod
    def _raw_ping(self, servo_id: int) -> int:
        """Return the model number, or raise a typed ``BusError``."""

    @abc.abstractmethod
    def _raw_read_bytes(self, servo_id: int, address: int, length: int, what: str
                        ) -> tuple[bytes, int]:
        """``length`` bytes from ``address`` and the status error byte; comm errors raise."""

    @abc.abstractmethod
    def _raw_write_bytes(self, servo_id: int, address: int, data: bytes, what: str,
                         accept: tuple[int, ...] = ()) -> int:
        """Write and wait for the status reply; returns its error byte; comm errors raise.
        ``accept``: other ids whose reply also answers this write (an id change)."""

    @abc.abstractmethod
    def _raw_sync_write(self, plan: SyncPlan, data: Sequence[bytes]) -> None:
        """One packet for all ``plan.ids`` (no replies on the wire); ``data`` in ids order."""

    @abc.abstractmethod
    def _raw_sync_read(self, plan: SyncPlan) -> list[int]:
        """Unsigned values in ``plan.ids`` order: all ids or an exception, never a partial result.
        A nonzero status error byte raises ``self._status_error``."""

    def _raw_sync_ask(self, plan: SyncPlan) -> None:
        """Put ``plan``'s request on the wire now, for ``_raw_sync_take`` to collect (see
        ``sync_read_ask``). Backends that cannot split a read do nothing here."""
        return None

    def _raw_sync_take(self, plan: SyncPlan) -> list[int]:
        """The replies to the request ``_raw_sync_ask`` sent for ``plan``, as
        ``_raw_sync_read`` returns them; with nothing asked, a whole read now."""
        return self._raw_sync_read(plan)

    def _raw_sync_drop(self) -> None:
        return None

    def _recover(self) -> None:
        """Backend hook after a failed transaction, before the next: make sure no late reply
        to it can be read as the answer to the next request (``SdkBus`` drains the line)."""
        return None

    def _prepare_read_plan(self, plan: SyncPlan) -> None:
        """Backend hook: choose ``plan.mode`` (sync read, bulk read or sequential reads)."""
        plan.mode = "sync"

    def byteorder(self, servo_id: int) -> ByteOrder:
        """Byte order of multi-byte registers (Feetech SCS is big-endian, all else little)."""
        model = self.models.get(servo_id)
        return "big" if model is not None and model.big_endian else "little"

    # ----------------------------------------------------------------- models and registers
    def model_of(self, servo_id: int) -> ModelTable:
        model = self.models.get(servo_id)
        if model is None:
            number = self.ping(servo_id)
            model = self.models[servo_id] = model_by_number(number, vendor=self.backend)
        return model

    def register(self, servo_id: int, name: str) -> Register:
        model = self.model_of(servo_id)
        try:
            return model.registers[name]
        except KeyError:
            raise UnsupportedError(
                f"servo {servo_id} ({model.name}) has no register {name!r}",
                servo_id=servo_id,
                hint=f"known registers: {', '.join(sorted(model.registers))}",
            ) from None

    def _make_plan(self, name: str, ids: tuple[int, ...], *, write: bool) -> SyncPlan:
        regs = tuple(self.register(sid, name) for sid in ids)
        first = regs[0]
        for sid, reg in zip(ids, regs, strict=True):
            if (reg.address, reg.size) != (first.address, first.size):
                raise UnsupportedError(
                    f"{name!r} is at a different address on servo {sid}; cannot sync "
                    "servos of these models in one packet",
                    servo_id=sid,
                )
            if write and not reg.writable:
                reg.check(reg.default, sid)  # raises the register's read-only error
        if len(set(ids)) != len(ids):
            raise ConfigError(f"servo ids repeat in a sync {name}: {ids}")
        plan = SyncPlan(
            name=name,
            address=first.address,
            size=first.size,
            ids=ids,
            regs=regs,
            bounds=tuple(reg.bounds() for reg in regs),
            orders=tuple(self.byteorder(sid) for sid in ids),
            signed=any(reg.signed for reg in regs),
        )
        plan.uniform = len(set(plan.bounds)) == 1 and len(set(plan.orders)) == 1
        if not write:
            self._prepare_read_plan(plan)
        return plan

    # ----------------------------------------------------------------- public API
    def ping(self, servo_id: int) -> int:
        """Model number of the servo at ``servo_id``."""
        return self._retry(lambda: self._raw_ping(servo_id))

    def scan(self, ids: Iterable[int] = range(0, 253)) -> dict[int, int]:
        """id -> model number for every id that answers (a corrupt answer is retried)."""
        found: dict[int, int] = {}
        for sid in ids:
            for _attempt in range(self.retries + 1):
                try:
                    found[sid] = self._raw_ping(sid)
                    break
                except BusTimeoutError:
                    break  # nobody there: do not pay the timeout again
                except CorruptReplyError as exc:
                    log.debug("scan: %s", exc)
                    self._recover()
        return found

    def read(self, servo_id: int, name: str) -> int:
        reg = self.register(servo_id, name)
        what = f"read of {name}"
        data, error = self._retry(
            lambda: self._raw_read_bytes(servo_id, reg.address, reg.size, what)
        )
        if error:
            raise self._status_error(servo_id, error, what)
        value = reg.from_raw(int.from_bytes(data, self.byteorder(servo_id)))
        if name == "torque_enable":
            self._note_torque(servo_id, bool(value))
        return value

    def read_registers(
        self, servo_id: int, names: Iterable[str], what: str
    ) -> tuple[dict[str, int], int]:
        """The decoded values of those of ``names`` the servo's model has, read in one
        transaction over the span they cover (one read each where the span passes 64 bytes),
        and the replies' error bytes OR'd together. A servo with an alarm still answers, so
        nothing is raised for the error field: the caller decides what it means
        (``error_flags`` names it). Status and health reads both go through here."""
        model = self.model_of(servo_id)
        regs = [model.registers[n] for n in names if n in model.registers]
        if not regs:
            return {}, 0
        start = min(r.address for r in regs)
        end = max(r.address + r.size for r in regs)
        chunks = [(start, end, regs)] if end - start <= _MAX_BLOCK else [
            (r.address, r.address + r.size, [r]) for r in regs
        ]
        order = self.byteorder(servo_id)
        values: dict[str, int] = {}
        errors = 0
        for lo, hi, group in chunks:
            data, error = self._retry(
                functools.partial(self._raw_read_bytes, servo_id, lo, hi - lo, what)
            )
            errors |= error
            for r in group:
                off = r.address - lo
                values[r.name] = r.from_raw(int.from_bytes(data[off:off + r.size], order))
        if self.telemetry is not None:
            self.telemetry.note_block(servo_id, values, errors)
        return values, errors

    def error_flags(self, servo_id: int, error: int) -> tuple[str, ...]:
        """The manual's names for a status packet's error field from this servo."""
        return sdk_errors.status_flags(self.model_of(servo_id), error, self._status_protocol())

    def write(self, servo_id: int, name: str, value: int) -> None:
        reg = self.register(servo_id, name)
        v = as_int(value, name, servo_id)
        reg.check(v, servo_id)
        data = reg.to_raw(v).to_bytes(reg.size, self.byteorder(servo_id))
        what = f"write of {name}={v}"
        error = self._retry(lambda: self._raw_write_bytes(servo_id, reg.address, data, what))
        if error:
            raise self._status_error(servo_id, error, what)
        if name == "torque_enable":
            self._note_torque(servo_id, bool(v))

    def sync_write(self, name: str, values: Mapping[int, int]) -> None:
        """Write ``name`` on many servos in a single packet.

        Every value is checked before anything is sent: one bad value and nothing is written, so
        a sync write is never half-applied by armctl (the packet is all-or-nothing on the wire).
        """
        if not values:
            return
        key = (name, tuple(values))
        plan = self._write_plans.get(key)
        if plan is None:
            plan = self._write_plans[key] = self._make_plan(name, key[1], write=True)
        self._raw_sync_write(plan, self._sync_data(name, plan, values))
        if self.telemetry is not None:
            self.telemetry.note_write(name, values)

    def _sync_data(self, name: str, plan: SyncPlan, values: Mapping[int, int]) -> list[bytes]:
        """``values`` checked and encoded for ``plan``, in its ids order (raises before
        anything is sent)."""
        size = plan.size
        if plan.uniform:
            # the hot path (a control cycle's goals): all plain ints inside the one range of
            # every servo, none negative (a negative value needs the register's sign encoding,
            # anything else its own check and message: the full loop below)
            vals = list(values.values())
            lo, hi = plan.bounds[0]
            if all(type(v) is int for v in vals):
                least = min(vals)
                if least >= 0 and least >= lo and max(vals) <= hi:
                    order = plan.orders[0]
                    return [v.to_bytes(size, order) for v in vals]
        data: list[bytes] = []
        for (lo, hi), reg, order, (sid, value) in zip(
            plan.bounds, plan.regs, plan.orders, values.items(), strict=True
        ):
            v = value if type(value) is int else as_int(value, name, sid)
            if not lo <= v <= hi:
                reg.check(v, sid)  # raises with the register's own message
            if v < 0:
                v = reg.to_raw(v)
            data.append(v.to_bytes(size, order))
        return data

    def sync_read(self, name: str, ids: Sequence[int]) -> dict[int, int]:
        """Read ``name`` from many servos at once (or the protocol's fastest correct fallback)."""
        return self._sync_read_by(self._raw_sync_read, name, ids)

    def sync_read_ask(self, name: str, ids: Sequence[int]) -> None:
        """Send the request of ``sync_read(name, ids)`` now and return at once; the replies
        cross the wire while the caller does other work, and ``sync_read_take`` collects them.

        A control loop that reads one bus and writes another (teleop) asks for its next reading
        as soon as it has this one, so the leader's wire carries the next read while the goals
        are computed and written: the two wires overlap in one thread. The reading is the
        servos' state when they answered, as with ``sync_read``; the reply timer runs from the
        request. Anything else done on this bus before the take first waits for those replies
        and drops them, so a reply can never answer another request; the take then reads
        again. Where the protocol has no sync read, this does nothing and the take reads."""
        if ids:
            self._raw_sync_ask(self._read_plan(name, ids))

    def sync_read_take(self, name: str, ids: Sequence[int]) -> dict[int, int]:
        """The values ``sync_read_ask(name, ids)`` asked for, checked as ``sync_read``'s are
        and retried the same way (a retry is a whole new read); with nothing asked, a
        ``sync_read`` now."""
        return self._sync_read_by(self._raw_sync_take, name, ids)

    def _sync_read_by(self, first: Callable[[SyncPlan], list[int]], name: str,
                      ids: Sequence[int]) -> dict[int, int]:
        """``first(plan)`` (a read, or the take of one asked for), then, if it failed, the
        retries (``_sync_read_again``: whole new reads), decoded by register."""
        if not ids:
            return {}
        plan = self._read_plan(name, ids)
        try:
            raws = first(plan)
        except (BusTimeoutError, CorruptReplyError) as exc:
            raws = self._sync_read_again(plan, exc)
        return self._values_read(name, plan, raws)

    def sync_read_drop(self) -> None:
        """Leave the line clean: a read asked for (``sync_read_ask``) and not taken has its
        replies waited for (bounded by its reply timer) and dropped now, not at the next
        transaction. For a loop that stops asking, and before the port is handed to another
        program."""
        self._raw_sync_drop()

    def _read_plan(self, name: str, ids: Sequence[int]) -> SyncPlan:
        key = (name, tuple(ids))
        plan = self._read_plans.get(key)
        if plan is None:
            plan = self._read_plans[key] = self._make_plan(name, key[1], write=False)
        return plan

    def _values_read(self, name: str, plan: SyncPlan, raws: list[int]) -> dict[int, int]:
        if plan.signed:
            triples = zip(plan.ids, plan.regs, raws, strict=True)
            out = {sid: reg.from_raw(raw) for sid, reg, raw in triples}
        else:
            out = dict(zip(plan.ids, raws, strict=True))
        if self.telemetry is not None:
            self.telemetry.note_read(name, out)
        return out

    def _sync_read_again(self, plan: SyncPlan, first: BusError) -> list[int]:
        """After a failed first attempt of ``sync_read``: the remaining tries (out of the hot
        path, which is a single call). A sequential fallback retries each servo itself."""
        if plan.mode == "sequential":
            raise first
        last = first
        for _attempt in range(self.retries):
            self._recover()
            try:
                return self._raw_sync_read(plan)
            except (BusTimeoutError, CorruptReplyError) as exc:
                last = exc
        self._recover()
        raise self._exhausted(last)

    # ----------------------------------------------------------------- helpers
    def _retry(self, fn: Callable[[], T]) -> T:
        """Bus transactions are idempotent reads or register stores: retry timeouts and corrupt
        replies a bounded number of times, then raise the last error, saying how many tries."""
        last: BusError | None = None
        for attempt in range(self.retries + 1):
            try:
                return fn()
            except (BusTimeoutError, CorruptReplyError) as exc:
                last = exc
                log.debug("attempt %d failed: %s", attempt + 1, exc)
                self._recover()
        assert last is not None
        raise self._exhausted(last)

    def _exhausted(self, last: BusError) -> BusError:
        if self.retries == 0:
            return last
        tries = self.retries + 1
        err = type(last)(f"{last.message} ({tries} tries)", servo_id=last.servo_id)
        err.__cause__ = last
        return err

    def _status_protocol(self) -> float:
        return self.protocol if self.protocol is not None else 1.0

    def _status_error(self, servo_id: int, error: int, what: str) -> ServoError:
        """The error for a status packet's error byte; a protocol 2.0 alert reads the servo's
        Hardware Error Status to name the fault."""
        model = self.models.get(servo_id)
        protocol = self._status_protocol()
        hw: int | None = None
        if (protocol == 2.0 and error & sdk_errors.PROTOCOL2_ALERT and model is not None
                and "hardware_error_status" in model.registers):
            try:
                values, _ = self.read_registers(servo_id, ("hardware_error_status",),
                                                "read of hardware_error_status")
                hw = values["hardware_error_status"]
            except BusError as exc:
                log.debug("could not read hardware error status: %s", exc)
        return sdk_errors.servo_error(servo_id, model, error, protocol, what, hw)

    def _note_torque(self, servo_id: int, enabled: bool) -> None:
        if enabled:
            self._torque_on.add(servo_id)
        else:
            self._torque_on.discard(servo_id)


__all__ = ["ByteOrder", "RegisterBus", "SyncPlan"]
