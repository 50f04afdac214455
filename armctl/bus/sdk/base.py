"""What the two SDK backends share: the port's life cycle (opening it or attaching a stand-in, the
device lock, closing, changing speed, recognising a port that vanished) and every transaction on
it: the one place a reply becomes a value (``_receive``), the control loop's hot path
(``armctl.bus.sdk.hotpath``), draining after a failure. The port itself is ``armctl.bus.sdk.port``.

The vendors' SDKs have near-identical port handlers (the Feetech one is a fork of ROBOTIS's), so
one life cycle serves both; each backend supplies its SDK's port class and packet handler.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import select
import time
from collections.abc import Iterator, Sequence
from types import TracebackType
from typing import Any, ClassVar

from armctl.bus import sdk_errors
from armctl.bus.base import Bus, SyncPlan
from armctl.bus.models import all_models
from armctl.bus.protocol import Wire, wire_for
from armctl.bus.sdk.hotpath import ReadFrames, Replay, WriteFrames
from armctl.bus.sdk.lock import PortLock
from armctl.bus.sdk.port import PORT_ERRORS, adapter_latency_ms, open_error
from armctl.bus.tap import TapSerial
from armctl.errors import (
    BusError,
    ConfigError,
    CorruptReplyError,
    PortUnavailableError,
)
from armctl.telemetry import open_publisher

log = logging.getLogger(__name__)

#: Where the fields of a status packet sit, once the SDK has framed it and checked its
#: checksum or CRC: (id, length field, error, first data byte, bytes around the data).
_V2_LAYOUT = (4, 5, 8, 9, 11)
_V1_LAYOUT = (2, 3, 4, 5, 6)
_V2_STATUS = 0x55
_BROADCAST = 0xFE


class _Transaction:
    """The port lock, plus clean-up after Ctrl-C inside the SDK.

    Ctrl-C lands, more often than not, inside the SDK while it waits for a reply. The SDK then
    leaves its ``is_using`` flag set (every later call would fail as "port busy") and half a
    reply in the input buffer; both are cleared here, so the arm can still write its hold goal
    and the bus stays usable. A plain class rather than a generator-based context manager: it
    runs once per packet, in the control loop's hot path.
    """

    __slots__ = ("_bus", "_lock")

    def __init__(self, bus: SdkBus) -> None:
        self._lock = bus._lock
        self._bus = bus

    def __enter__(self) -> None:
        self._lock.acquire()
        bus = self._bus
        if bus._pending is not None:  # a sync read asked for and not taken: its replies first
            try:
                bus._settle()
            except BaseException:
                self._lock.release()
                raise

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        try:
            if exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
                port = self._bus._port
                if port is not None:
                    port.is_using = False
                    with contextlib.suppress(Exception):
                        port.ser.reset_input_buffer()
        finally:
            self._lock.release()


class SdkBus(Bus):
    """The life cycle of a bus on a vendor SDK's port handler.

    With a ``serial`` stand-in, no device is opened and no lock is taken; otherwise ``open()``
    takes the device's advisory lock (``PortBusyError`` names the holder) and opens it.
    """

    SDK_NAME: ClassVar[str]
    SDK_BAUDS: ClassVar[tuple[int, ...]]
    #: the SDK's own result codes (each SDK numbers them differently): COMM_RX_TIMEOUT (no status
    #: packet), COMM_TX_FAIL (fewer bytes written than sent), COMM_TX_ERROR (a packet too long)
    RX_TIMEOUT: ClassVar[int]
    TX_FAIL: ClassVar[int]
    TX_ERROR: ClassVar[int]

    #: the protocol 2.0 status layout (Dynamixel 2.0) or 1.0's (Dynamixel 1.0, Feetech)
    _V2: bool = False
    #: the address of the model number, read after a protocol 1.0 ping (which carries none)
    _MODEL_ADDRESS: ClassVar[int] = 0

    def _init_port(self, serial_obj: Any, latency_ms: float) -> None:
        self._serial = serial_obj
        self._latency_ms = float(latency_ms)
        self._port: Any = None
        self._portlock: PortLock | None = None
        self._return_delay_s = self._longest_return_delay()
        self._txn = _Transaction(self)
        self._single_reads: dict[tuple[int, int, int], ReadFrames] = {}
        #: the sync read asked for (``sync_read_ask``) whose replies are not yet taken
        self._pending: SyncPlan | None = None

    @functools.cached_property
    def _wire(self) -> Wire:
        """The wire format (``armctl.bus.protocol``) the hot path frames its packets in."""
        return wire_for(self.backend, self.protocol)

    def _transaction(self) -> _Transaction:
        """One SDK transaction, under the port lock (see ``_Transaction``)."""
        return self._txn

    def _longest_return_delay(self) -> float:
        """The longest return delay any servo on this bus can be set to, from the control
        tables (254 x 2 us on every model armctl knows): timeouts cover it whatever the
        servos' EEPROM says, at no cost when they answer sooner."""

        models = list(self.models.values()) or [
            m for m in all_models().values() if m.vendor == self.backend
        ]
        longest = 0.0
        for model in models:
            reg = model.registers.get("return_delay")
            if reg is not None:
                longest = max(longest, reg.bounds()[1] * reg.scale)
        return longest

    def _check_baud(self, baudrate: int) -> None:
        if int(baudrate) not in self.SDK_BAUDS:
            raise ConfigError(
                f"baud rate {baudrate} is not one {self.SDK_NAME} can set",
                key="bus.baudrate",
                hint=f"use one of {', '.join(map(str, self.BAUDRATES))}",
            )

    def _new_port(self) -> Any:
        """A fresh port handler of the SDK (with ``PortExtras``)."""
        raise NotImplementedError

    def _on_open(self) -> None:
        """After the port is ready (e.g. create the packet handler)."""

    def open(self) -> None:
        if self.is_open:
            return
        port = self._new_port()
        if self._serial is not None:
            port.attach(self._serial, self.baudrate)
        else:
            lock = PortLock(self.port)
            lock.acquire()
            try:
                port.baudrate = self.baudrate
                if not port.openPort():
                    raise ConfigError(f"baud rate {self.baudrate} rejected by {self.SDK_NAME}")
            except PORT_ERRORS as exc:
                lock.release()
                raise open_error(self.port, exc) from None
            except BaseException:
                lock.release()
                raise
            self._portlock = lock

            self.telemetry = open_publisher(self.port)  # the port's holder says what it reads
            actual = adapter_latency_ms(self.port)
            if actual is not None and actual > port.latency_ms:
                log.info("%s: the adapter's latency timer is %g ms (config: %g ms); timeouts "
                         "follow the adapter", self.port, actual, port.latency_ms)
                port.latency_ms = actual
        if self.tap is not None:
            port.ser = TapSerial(port.ser, self.tap)
        self._port = port
        self._on_open()
        self.is_open = True

    def close(self) -> None:
        with self._lock:
            self._pending = None  # the port goes: nobody will ask it anything again
            port, self._port = self._port, None
            self.is_open = False
            self.forget_plans()
            if port is not None and self._serial is None:
                try:
                    port.closePort()
                except Exception as exc:  # a vanished device may refuse even to close
                    log.debug("closing %s: %s", self.port, exc)
            tel, self.telemetry = self.telemetry, None
            if tel is not None:
                tel.close()
            if self._portlock is not None:
                self._portlock.release()
                self._portlock = None

    def set_baudrate(self, baudrate: int) -> None:
        self._check_baud(baudrate)
        with self._transaction():
            port = self._require_port()
            try:
                port.set_speed(int(baudrate))
                # bytes received at the old speed (a late reply to the last request there) are
                # not an answer to anything asked at the new one
                port.ser.reset_input_buffer()
            except PORT_ERRORS as exc:
                raise self._vanished(port, exc) from None
            self.baudrate = int(baudrate)

    # The SDKs' packet handlers share these calls and their return shapes; ``_ph`` is the
    # backend's packet handler, result 0 is COMM_SUCCESS in both. armctl sends with the SDK and
    # frames replies with the SDK (header, length, checksum or CRC, byte stuffing), but takes no
    # value from a reply the SDK has decoded: every reply goes through ``_receive``, which
    # checks id, length and error field first (issue 9: the SDK's readRx takes whatever bytes
    # follow the error field, the CRC included, from a reply that is too short).
    _ph: Any

    def _rx_packet(self, port: Any) -> tuple[list[int], int]:
        if self._V2:
            return self._ph.rxPacket(port, False)  # type: ignore[no-any-return]
        return self._ph.rxPacket(port)  # type: ignore[no-any-return]

    def _receive(self, port: Any, servo_id: int, n_data: int, what: str,
                 accept: tuple[int, ...] = (), after: tuple[int, ...] = ()
                 ) -> tuple[bytes, int]:
        """The next status packet, accepted only if it is the answer to what was asked: from
        ``servo_id``, a status packet (protocol 2.0's 0x55), carrying exactly ``n_data`` data
        bytes. Anything else is a ``CorruptReplyError`` (retried like a bad checksum), never a
        value. ``accept``: other ids whose reply is also the answer (an id change); ``after``:
        the servos that answer after this one in a sync read (a reply from one of them means
        this servo's is missing: it timed out, as far as the caller is concerned). Returns the
        data and the error field (the caller decides what an error means)."""
        rx, result = self._rx_packet(port)
        if result != 0:
            raise sdk_errors.comm_error(self.backend, result, servo_id, what)
        id_at, len_at, err_at, data_at, around = _V2_LAYOUT if self._V2 else _V1_LAYOUT
        if len(rx) < around:
            raise CorruptReplyError(f"servo {servo_id}: truncated reply during {what}",
                                    servo_id=servo_id)
        rid = rx[id_at]
        if rid != servo_id and rid not in accept:
            if rid in after:
                raise sdk_errors.comm_error(self.backend, self.RX_TIMEOUT, servo_id, what)
            raise CorruptReplyError(
                f"servo {servo_id}: the reply came from servo {rid} during {what}",
                servo_id=servo_id,
                hint="two servos may share an id, or a late reply is on the line "
                     "(armctl scan; armctl doctor)",
            )
        if self._V2:
            if rx[7] != _V2_STATUS:
                raise CorruptReplyError(
                    f"servo {servo_id}: the reply is not a status packet "
                    f"(instruction 0x{rx[7]:02x}) during {what}", servo_id=servo_id)
            n = (rx[len_at] | (rx[len_at + 1] << 8)) - 4  # instruction, error, CRC
        else:
            n = rx[len_at] - 2  # error, checksum
        if n != n_data:
            kind = "short" if n < n_data else "long"
            raise CorruptReplyError(
                f"servo {servo_id}: {kind} reply ({n} data bytes, {n_data} asked for) "
                f"during {what}", servo_id=servo_id)
        return bytes(rx[data_at:data_at + n]), int(rx[err_at])

    def _end_of_exchange(self, port: Any, servo_id: int | None, what: str) -> None:
        """Nothing may follow the last expected reply: bytes already waiting are a late or
        duplicate answer, and the values just received may be one request behind."""
        if port.ser.in_waiting:
            who = f"servo {servo_id}" if servo_id is not None else "bus"
            raise CorruptReplyError(
                f"{who}: unexpected bytes after the reply during {what} (a late answer?)",
                servo_id=servo_id)

    def _exchange(self, servo_id: int, send: Any, n_data: int, what: str,
                  accept: tuple[int, ...] = ()) -> tuple[bytes, int]:
        """One request (``send(port, ph)`` returns the SDK result) and its one status reply."""
        with self._transaction():
            port = self._require_port()
            try:
                result = send(port, self._ph)
                if result != 0:
                    raise sdk_errors.comm_error(self.backend, result, servo_id, what)
                around = _V2_LAYOUT[4] if self._V2 else _V1_LAYOUT[4]
                port.expect(2 * around + 4 + 2 * n_data, 1, self._return_delay_s)
                data, error = self._receive(port, servo_id, n_data, what, accept)
                self._end_of_exchange(port, servo_id, what)
            except BusError:  # ours (an OSError too): not a vanished port
                port.is_using = False
                raise
            except PORT_ERRORS as exc:
                raise self._vanished(port, exc) from None
        return data, error

    def _raw_read_bytes(self, servo_id: int, address: int, length: int, what: str
                        ) -> tuple[bytes, int]:
        """One Read, on the hot path as a sync read is (``armctl.bus.sdk.hotpath``): the request
        built once per (id, address, length), the reply taken if it is exactly as it must be,
        else handed with its bytes to ``_receive``, which says what is wrong (or takes a good
        reply it could not place: a stuffed 2.0 reply, an error field for the caller)."""
        key = (servo_id, address, length)
        frames = self._single_reads.get(key)
        if frames is None:
            if len(self._single_reads) >= 4096:  # bounded: a scan of every id and register
                self._single_reads.clear()
            frames = self._single_reads[key] = ReadFrames.single(self._wire, servo_id,
                                                                 address, length)
        with self._transaction():
            port = self._require_port()
            try:
                buf = self._request(port, frames, servo_id, what)
                data = frames.data_of(buf)
                if data is not None:
                    self._end_of_exchange(port, servo_id, what)
                    return data, 0
                with self._replayed(port, buf):
                    data, error = self._receive(port, servo_id, length, what)
                    self._end_of_exchange(port, servo_id, what)
                return data, error
            except BusError:  # ours (an OSError too): not a vanished port
                port.is_using = False
                raise
            except PORT_ERRORS as exc:
                raise self._vanished(port, exc) from None

    @staticmethod
    @contextlib.contextmanager
    def _replayed(port: Any, buf: bytes) -> Iterator[None]:
        """The port with ``buf`` (bytes already read) put back in front, for the SDK path to
        read again and judge; the port itself again afterwards."""
        ser = port.ser
        port.ser = Replay(ser, buf)
        try:
            yield
        finally:
            port.ser = ser

    def _read_frames(self, plan: SyncPlan) -> ReadFrames:
        """``plan``'s Sync Read packet work (``armctl.bus.sdk.hotpath``), built on first use."""
        frames = plan.frames
        if frames is None:
            frames = plan.frames = ReadFrames(self._wire, plan.address, plan.size, plan.ids,
                                              plan.orders)
        return frames  # type: ignore[no-any-return]

    def _request(self, port: Any, frames: ReadFrames, servo_id: int | None, what: str) -> bytes:
        """``_send`` then ``_collect``: the reply bytes, not yet judged."""
        self._send(port, frames, servo_id, what)
        return self._collect(port, frames)

    def _send(self, port: Any, frames: ReadFrames, servo_id: int | None, what: str) -> None:
        """Send ``frames.request`` as the SDKs send (input cleared first, every byte written or
        ``COMM_TX_FAIL``) and start the reply timer."""
        port.clearPort()  # the SDKs' own step before a request (Feetech's fixed: _Port)
        request = frames.request
        if port.ser.write(request) != len(request):
            raise sdk_errors.comm_error(self.backend, self.TX_FAIL, servo_id, what)
        port.expect(frames.wire_bytes, len(frames.ids), self._return_delay_s)

    def _collect(self, port: Any, frames: ReadFrames) -> bytes:
        """Read until every reply byte expected is in or the reply timer runs out.

        On a real port (one with a file descriptor) the wait between bytes is a ``select`` on
        it, bounded by the reply timer, instead of the SDKs' spin: the loop gives its core (and
        the interpreter) back while the bytes cross the wire, and wakes as they arrive. A
        stand-in without one (the in-process emulator) is polled as the SDKs poll."""
        ser = port.ser
        total = frames.total
        buf = ser.read(total)
        if len(buf) >= total:
            return bytes(buf)
        fd = self._fd_of(ser)
        while len(buf) < total and not port.isPacketTimeout():
            if fd is not None:
                left_s = (port.packet_timeout - port.getTimeSinceStart()) / 1000.0
                if left_s > 0:
                    select.select([fd], [], [], left_s)
            buf += ser.read(total - len(buf))
        return bytes(buf)

    @staticmethod
    def _fd_of(ser: Any) -> int | None:
        """The port's file descriptor, or None (a stand-in serial object has none)."""
        fileno = getattr(ser, "fileno", None)
        if fileno is None:
            return None
        try:
            fd = fileno()
        except (OSError, ValueError, AttributeError):
            return None
        return fd if isinstance(fd, int) and fd >= 0 else None

    def _raw_sync_ask(self, plan: SyncPlan) -> None:
        """A Sync Read's request now, its replies for ``_raw_sync_take`` (see
        ``RegisterBus.sync_read_ask``). A failure to send raises here, with nothing left
        pending, so the take reads afresh."""
        if plan.mode != "sync":
            return
        with self._transaction():  # (settles an earlier ask that was not taken)
            port = self._require_port()
            try:
                self._send(port, self._read_frames(plan), None, f"sync read of {plan.name}")
            except BusError:
                port.is_using = False
                raise
            except PORT_ERRORS as exc:
                raise self._vanished(port, exc) from None
            self._pending = plan

    def _raw_sync_take(self, plan: SyncPlan) -> list[int]:
        with self._lock:
            pending, self._pending = self._pending, None
            if pending is not plan:  # nothing asked (or asked for another plan): read now
                if pending is not None:
                    self._pending = pending  # the transaction below settles it
                return self._raw_sync_read(plan)
            with self._transaction():
                port = self._require_port()
                try:
                    frames = plan.frames
                    return self._take_replies(port, plan, frames, self._collect(port, frames),
                                              f"sync read of {plan.name}")
                except BusError:
                    port.is_using = False
                    raise
                except PORT_ERRORS as exc:
                    raise self._vanished(port, exc) from None

    def _raw_sync_drop(self) -> None:
        if self._pending is not None:
            with self._transaction():  # entering it settles the read in flight
                pass

    def _settle(self) -> None:
        """A sync read was asked for and is not being taken: wait for its replies (bounded by
        its reply timer) and drop them, so that none answers the next request. Called with the
        lock held, before any other transaction."""
        plan, self._pending = self._pending, None
        port = self._port
        if plan is None or port is None:
            return
        try:
            self._collect(port, plan.frames)
            port.ser.reset_input_buffer()
        except PORT_ERRORS as exc:
            raise self._vanished(port, exc) from None

    def _raw_write_bytes(self, servo_id: int, address: int, data: bytes, what: str,
                         accept: tuple[int, ...] = ()) -> int:
        def send(port: Any, ph: Any) -> int:
            return int(ph.writeTxOnly(port, servo_id, address, len(data), list(data)))

        if servo_id == _BROADCAST:  # nobody answers a broadcast write
            with self._transaction():
                port = self._require_port()
                try:
                    result = send(port, self._ph)
                except PORT_ERRORS as exc:
                    raise self._vanished(port, exc) from None
            if result != 0:
                raise sdk_errors.comm_error(self.backend, result, None, what)
            return 0
        return self._exchange(servo_id, send, 0, what, accept)[1]

    def _ping_packet(self, servo_id: int) -> list[int]:
        """A ping instruction for the SDK's ``txPacket`` (which adds header and checksum)."""
        if self._V2:
            packet = [0] * 10
            packet[4], packet[5], packet[6], packet[7] = servo_id, 3, 0, 0x01
        else:
            packet = [0] * 6
            packet[2], packet[3], packet[4] = servo_id, 2, 0x01
        return packet

    def _raw_ping(self, servo_id: int) -> int:
        """The model number. Protocol 2.0's ping reply carries it (and the firmware version);
        1.0's and Feetech's carry nothing, so it is read from the model-number register."""
        what = "ping"
        n_data = 3 if self._V2 else 0
        packet = self._ping_packet(servo_id)
        with self._transaction():
            data, _error = self._exchange(
                servo_id, lambda port, ph: ph.txPacket(port, packet), n_data, what)
            if not self._V2:
                data, _error = self._raw_read_bytes(servo_id, self._MODEL_ADDRESS, 2,
                                                    "read of model number")
        return self._model_number(servo_id, data[:2])

    def _model_number(self, servo_id: int, data: bytes) -> int:
        return int.from_bytes(data, "little")

    def _receive_all(self, port: Any, plan: SyncPlan) -> list[int]:
        """The replies to one sync or bulk read, in ``plan.ids`` order: every one checked by
        ``_receive``, all or an exception (a nonzero error field raises once every reply is
        in, so that none is left on the line). The one reply loop for every backend; the caller
        has started the reply timer (``port.expect``)."""
        rx = plan.rx
        if rx is None:
            rx = plan.rx = self._rx_plan(plan)
        what, replies = rx[1], rx[2]
        size = plan.size
        out: list[int] = []
        fault: tuple[int, int] | None = None
        receive = self._receive
        for sid, order, after in replies:
            data, error = receive(port, sid, size, what, (), after)
            if error and fault is None:
                fault = (sid, error)
            out.append(int.from_bytes(data, order))
        self._end_of_exchange(port, None, what)
        if fault is not None:
            raise self._status_error(fault[0], fault[1], what)
        return out

    def _rx_plan(self, plan: SyncPlan
                 ) -> tuple[int, str, tuple[tuple[int, Any, tuple[int, ...]], ...]]:
        """What ``_receive_all`` needs for every read on ``plan``, once: the bytes on the wire
        (request and replies) for the reply timer, the words for errors, and for each reply its
        servo id, byte order and the ids that answer after it."""
        n = len(plan.ids)
        around = _V2_LAYOUT[4] if self._V2 else _V1_LAYOUT[4]
        ids = plan.ids
        replies = tuple((sid, order, ids[i + 1:])
                        for i, (sid, order) in enumerate(zip(ids, plan.orders, strict=True)))
        return (2 * around + 4 * n + n * (around + plan.size), f"sync read of {plan.name}",
                replies)

    def _raw_sync_read(self, plan: SyncPlan) -> list[int]:
        """The one sync/bulk read for every backend: a Sync Read (``_fast_sync_read``) or, on
        Dynamixel 1.0 MX, a Bulk Read (``_send_bulk_read``, then ``_receive_all`` takes the
        replies); where the firmware has neither, one read per servo (``_sequential_read``)."""
        mode = plan.mode
        if mode == "sequential":
            return self._sequential_read(plan)
        with self._transaction():
            port = self._require_port()
            try:
                if mode == "sync":
                    return self._fast_sync_read(plan, port)
                result = self._send_bulk_read(plan, port)
                if result != 0:
                    raise sdk_errors.comm_error(self.backend, result, None,
                                                f"sync read of {plan.name}")
                rx = plan.rx
                if rx is None:
                    rx = plan.rx = self._rx_plan(plan)
                port.expect(rx[0], len(plan.ids), self._return_delay_s)
                return self._receive_all(port, plan)
            except BusError:  # ours (an OSError too): not a vanished port
                port.is_using = False
                raise
            except PORT_ERRORS as exc:
                raise self._vanished(port, exc) from None

    def _fast_sync_read(self, plan: SyncPlan, port: Any) -> list[int]:
        """A Sync Read (``armctl.bus.sdk.hotpath``): the plan's prebuilt request, then every reply
        read at once (until all are in or the reply timer runs out) and checked in one pass.
        Replies that do not pass are read again, from the bytes already taken, by the SDK path
        (``_receive_all``), which says what is wrong with them; so is a reply the one-pass
        check cannot place (a stuffed protocol 2.0 reply, which is still good)."""
        frames = self._read_frames(plan)
        what = f"sync read of {plan.name}"
        self._send(port, frames, None, what)
        return self._take_replies(port, plan, frames, self._collect(port, frames), what)

    def _take_replies(self, port: Any, plan: SyncPlan, frames: ReadFrames, buf: bytes,
                      what: str) -> list[int]:
        """The values in ``buf`` if the one-pass check takes them, else what the SDK path
        makes of the same bytes (a value or the error that names what is wrong)."""
        values = frames.parse(buf)
        if values is None:
            with self._replayed(port, buf):
                return self._receive_all(port, plan)
        self._end_of_exchange(port, None, what)
        return values

    def _send_bulk_read(self, plan: SyncPlan, port: Any) -> int:
        """Put a Bulk Read request on the wire (backends whose firmware has one)."""
        raise NotImplementedError

    def _recover(self) -> None:
        """After a timeout or a reply that did not fit: wait until the line has been quiet for a
        while (bounded), throwing away whatever arrives, so that a late answer to the failed
        request is not taken as the answer to the next. The wait is long enough to outlast a
        late USB delivery (20 ms, or twice the adapter's latency timer and more); it costs
        nothing while the bus is healthy."""
        with self._transaction():
            port = self._port
            if port is None:
                return
            port.is_using = False
            ser = port.ser
            quiet = max(0.020, (2.0 * port.latency_ms + 4.0) / 1000.0)
            start = last = time.monotonic()
            try:
                while True:
                    waiting = ser.in_waiting
                    now = time.monotonic()
                    if waiting:
                        ser.read(waiting)
                        last = now
                    elif now - last >= quiet:
                        return
                    if now - start > 1.0:
                        raise BusError(
                            f"the line on {self.port} does not go quiet: bytes keep arriving "
                            "that nobody asked for",
                            hint="is another program or a second controller on this bus? "
                                 "(armctl doctor)")
                    time.sleep(0.001)
            except BusError:
                raise
            except PORT_ERRORS as exc:
                raise self._vanished(port, exc) from None

    def _sequential_read(self, plan: SyncPlan) -> list[int]:
        """Where there is no sync or bulk read (protocol 1.0 AX, Feetech SCS): one read per
        servo, each retried, each decoded in its servo's byte order."""
        what = f"read of {plan.name}"
        out: list[int] = []
        for sid, order in zip(plan.ids, plan.orders, strict=True):
            data, error = self._retry(
                functools.partial(self._raw_read_bytes, sid, plan.address, plan.size, what)
            )
            if error:
                raise self._status_error(sid, error, what)
            out.append(int.from_bytes(data, order))
        return out

    def _raw_sync_write(self, plan: SyncPlan, data: Sequence[bytes]) -> None:
        """One packet for all servos, no replies, framed by ``armctl.bus.sdk.hotpath`` (only the
        goals change from one control period to the next) and sent as the SDKs send it: input
        cleared, then every byte written or ``COMM_TX_FAIL``; a packet longer than the SDK's
        limit is refused as the SDK refuses it (``COMM_TX_ERROR``)."""
        frames = plan.frames
        if frames is None:
            frames = plan.frames = WriteFrames(self._wire, plan.address, plan.size, plan.ids)
        packet = frames.packet(data)
        result = 0
        with self._transaction():
            port = self._require_port()
            if packet is None:
                result = self.TX_ERROR
            else:
                try:
                    port.clearPort()
                    if port.ser.write(packet) != len(packet):
                        result = self.TX_FAIL
                except PORT_ERRORS as exc:
                    raise self._vanished(port, exc) from None
        if result != 0:
            raise sdk_errors.comm_error(self.backend, result, None, f"sync write of {plan.name}")

    def _require_port(self) -> Any:
        port = self._port
        if port is None:
            raise PortUnavailableError(
                f"bus on {self.port} is not open", hint="use `with bus:` or call bus.open()"
            )
        return port

    def _vanished(self, port: Any, exc: BaseException) -> PortUnavailableError:
        port.is_using = False  # the SDK leaves its busy flag set when the port raises mid-packet
        return sdk_errors.port_vanished(self.port, exc)
