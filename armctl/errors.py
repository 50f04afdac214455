"""One exception hierarchy for everything armctl raises on purpose.

Every error a user can cause or meet (a bad target, a bad config, a servo that does not answer)
is an ``ArmError``. The CLI prints ``str(error)`` as one line and exits with ``error.exit_code``;
anything that is *not* an ``ArmError`` is a bug and keeps its traceback. Errors carry stdlib
mixins (``ValueError``, ``TimeoutError``, ``OSError``) in the python-can manner, so callers can
catch them generically too.

``hint`` is the "what to do" half of the one-line message; ``str()`` includes it.

``params``: the library speaks its own words, a front end adds its own. An error whose message
(or hint) names a parameter of the call that raised, or a setting (``episode_s``, ``force``),
carries that name (``param="episode_s"``, or a tuple of names; a class whose ``default_hint``
names one says so in ``params``); a front end that calls the
parameter something else replaces each whole-word occurrence of the name with its own spelling
(the CLI: ``episode_s`` -> ``--episode-s``, ``force=30`` -> ``--force 30``; see
``armctl.cli.app.in_cli_words``). So such a message uses the bare name exactly where a front
end's spelling belongs, and ``name=VALUE`` for an example value.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import TypeVar


class ArmError(Exception):
    """Root of every armctl error."""

    exit_code: int = 1
    default_hint: str = ""
    #: the parameters ``default_hint`` names; also for one built without __init__ (a reply)
    params: tuple[str, ...] = ()

    def __init__(self, message: str, *, hint: str | None = None,
                 param: str | Sequence[str] | None = None) -> None:
        self.message = message
        self.hint = self.default_hint if hint is None else hint
        self.params = type(self).params if param is None else _names(param)
        super().__init__(message)

    def __str__(self) -> str:
        if self.hint:
            return f"{self.message}; {self.hint}"
        return self.message


def _names(param: str | Sequence[str] | None) -> tuple[str, ...]:
    if param is None:
        return ()
    return (param,) if isinstance(param, str) else tuple(param)


_E = TypeVar("_E", bound=ArmError)


def rephrased(exc: _E, message: str) -> _E:
    """The same error (type, servo id, flags, hint) with a message that says more: where a
    layer above knows what was going on (which move, which arm) when a layer below failed."""

    new = copy.copy(exc)
    new.message = message
    new.args = (message,)
    return new


# --- the command line (and the arguments of the Python API) ----------------------------------


class UsageError(ArmError, ValueError):
    """A bad value where armctl is told what to do: an unknown choice (``--elbow sideways``,
    ``torque maybe``), a malformed ``JOINT=DEG``, the wrong number of angles, a joint name the
    arm does not have. Exit code 2, like any other bad command line (the README's table)."""

    exit_code = 2


# --- configuration -----------------------------------------------------------------------------


class ConfigError(ArmError, ValueError):
    """A config file (or its command-line overrides) is missing, malformed or inconsistent."""

    exit_code = 3

    def __init__(
        self,
        message: str,
        *,
        path: str | None = None,
        key: str | None = None,
        hint: str | None = None,
        param: str | Sequence[str] | None = None,
    ) -> None:
        self.path = path
        self.key = key
        where = ""
        if path and key:
            where = f"{path}: {key}: "
        elif path:
            where = f"{path}: "
        elif key:
            where = f"{key}: "
        super().__init__(where + message, hint=hint, param=param)


# --- kinematics and motion ---------------------------------------------------------------------


class KinematicsError(ArmError, ValueError):
    """A Cartesian target or a joint posture that cannot be used."""

    exit_code = 4


class UnreachableError(KinematicsError):
    """The target is outside the arm's workspace (too far, too close, or not a finite number)."""

    default_hint = "pick a target inside the reachable band"


class JointLimitError(KinematicsError):
    """A posture (or a target reachable only by such a posture) puts a joint outside its range."""

    default_hint = "pick a target or angle that keeps every joint inside its range"

    def __init__(self, message: str, *, joint: str | int | None = None, hint: str | None = None,
                 param: str | Sequence[str] | None = None):
        self.joint = joint
        super().__init__(message, hint=hint, param=param)


class WorkspaceError(KinematicsError):
    """A path that would take the tip or a joint between out of the arm's workspace: below its
    floor, or into a keep-out box or cylinder (``[workspace]`` in the config).

    Of the target/limit family (exit 4), like a joint-range refusal: ``point`` names which point
    of the arm ("the tip", "joint 'elbow_flex'", a link), ``limit`` what it would cross, ``time``
    the sample time (s) and ``position`` where (m).
    """

    default_hint = "pick a target or angles that keep the arm inside its workspace " \
        "([workspace] in the config)"

    def __init__(
        self,
        message: str,
        *,
        point: str | None = None,
        limit: str | None = None,
        time: float | None = None,
        position: Sequence[float] | None = None,
        hint: str | None = None,
        param: str | Sequence[str] | None = None,
    ) -> None:
        self.point = point
        self.limit = limit
        self.time = time
        self.position = None if position is None else tuple(float(v) for v in position)
        super().__init__(message, hint=hint, param=param)


class MotionError(ArmError):
    """A move that was planned but did not complete as planned (e.g. arrival timed out)."""

    exit_code = 5


class MoveInterrupted(MotionError):
    """The user interrupted a move (Ctrl-C); the arm was left holding where it was."""

    exit_code = 130


# --- servo bus ---------------------------------------------------------------------------------


class BusError(ArmError, OSError):
    """Anything that went wrong talking to servos."""

    exit_code = 6

    def __init__(
        self, message: str, *, servo_id: int | None = None, hint: str | None = None,
        param: str | Sequence[str] | None = None,
    ) -> None:
        self.servo_id = servo_id
        super().__init__(message, hint=hint, param=param)

    # OSError.__str__ would format errno/strerror; keep ArmError's one line.
    def __str__(self) -> str:
        return ArmError.__str__(self)


class PortUnavailableError(BusError):
    """The serial port does not exist, cannot be opened, or vanished (adapter unplugged)."""

    default_hint = "check the cable and the port name (armctl doctor helps)"


class PortBusyError(PortUnavailableError):
    """Another process holds the port."""

    default_hint = "stop the other program first"


class BusTimeoutError(BusError, TimeoutError):
    """A servo did not answer in time."""

    default_hint = "check its power, cable, id and baud rate (armctl scan --all-baudrates)"


class CorruptReplyError(BusError):
    """A reply came back with a bad checksum/CRC, wrong length or wrong id."""

    default_hint = "check the cable and the adapter; lower the baud rate if it persists"


class ServoError(BusError):
    """The servo answered, but reported an error (a protocol error or hardware alarm)."""

    def __init__(
        self,
        message: str,
        *,
        servo_id: int | None = None,
        flags: Sequence[str] = (),
        hint: str | None = None,
    ) -> None:
        self.flags = tuple(flags)
        super().__init__(message, servo_id=servo_id, hint=hint)


class HardwareError(ServoError):
    """The servo's hardware error status is set (overload, overheating, input voltage, ...)."""

    default_hint = "remove the cause, then power-cycle the servo or reboot it"


class UnknownModelError(BusError, ValueError):
    """A servo model that armctl has no control table for, or an unexpected model at an id."""

    default_hint = "see `armctl scan` for what is on the bus and the config's `model` keys"


class UnsupportedError(BusError):
    """The model or protocol has no such feature (e.g. a register the model lacks)."""


class ReadOnlyBusError(ArmError):
    """A write was asked of a bus opened read-only (``--dry-run`` on a real port, see
    ``armctl.bus.readonly``); it was refused before any byte was sent.

    Exit code 6 like a ``BusError``, but deliberately not one: a ``BusError`` is an ``OSError``,
    and the backends read an ``OSError`` from the serial port as a port that vanished."""

    exit_code = 6
    default_hint = "a dry run only reads the real port; run without dry_run to change it"
    params = ("dry_run",)

    def __init__(
        self, message: str, *, servo_id: int | None = None, hint: str | None = None,
        param: str | Sequence[str] | None = None,
    ) -> None:
        self.servo_id = servo_id
        super().__init__(message, hint=hint, param=param)


# --- files -------------------------------------------------------------------------------------


class StorageError(ArmError):
    """A file armctl was writing could not be written or kept: the disk or the quota full, a file
    size limit (``ulimit -f``), an I/O error. The message says what of it was kept.

    Exit code 8, its own: nothing is wrong with the config (3) or the command line (2), and a
    script should tell "free some space and run again" from "fix what you wrote". Deliberately
    not an ``OSError`` (like ``ReadOnlyBusError``): the bus code reads an ``OSError`` raised
    inside a control loop as a serial port that vanished."""

    exit_code = 8
    default_hint = "free some space (or raise the limit) and run again"

    def __init__(self, message: str, *, path: str | None = None,
                 hint: str | None = None, param: str | Sequence[str] | None = None) -> None:
        self.path = path
        self.detail = message  # without the path
        super().__init__(f"{path}: {message}" if path else message, hint=hint, param=param)


# --- calibration -------------------------------------------------------------------------------


class CalibrationError(ArmError):
    """Calibration could not be completed or verified, or an arm not calibrated was refused
    (``armctl.calibration.gate``).

    ``override``: the name of the switch that would let the refused action through (the
    gate's ``"allow_uncalibrated"``), or None if nothing may; a front end adds its own spelling
    of it (the CLI's ``--allow-uncalibrated``) to the message it prints."""

    exit_code = 7
    override: str | None = None  # also for one built without __init__ (a remote reply)

    def __init__(self, message: str, *, hint: str | None = None,
                 override: str | None = None,
                 param: str | Sequence[str] | None = None) -> None:
        self.override = override
        super().__init__(message, hint=hint, param=param)
