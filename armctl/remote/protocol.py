"""The wire of a served arm: key expressions, message schemas, size bounds, errors.

Why a schema: a served arm takes commands from the network, and a malformed or oversized payload
must be refused with a clear reason while the server keeps serving; a misparsed number could move
the arm. Every payload is JSON, at most ``MAX_PAYLOAD`` bytes, decoded by ``msgspec`` straight
into the typed messages below (unknown fields, wrong types, over-long strings and lists are
refused before anything acts on them). The values themselves (a target out of reach, an angle out
of range) are then checked by the very same ``Arm``/``Planner`` as on the command line: the
schema is only the first net.

Key expressions under the arm's name (``lab/arm1``):

* ``NAME/state``  published at the control rate (``State``);
* ``NAME/info``   queryable: the arm's description (names, ranges, limits, rates);
* ``NAME/ctl``    queryable, answered at once, never queued behind a move: the lease
  (acquire, renew, release);
* ``NAME/stop``   queryable, answered at once: stop (always accepted, lease or not);
* ``NAME/time``   queryable: the server's clock (for the client's clock-offset estimate);
* ``NAME/cmd``    queryable, executed one at a time by the arm's loop: read, plan/move (joints or
  tip), jog, home, gripper, torque, follow start/end;
* ``NAME/target`` subscriber: the streamed targets of a follow, and the holder's heartbeats;
* ``NAME/alive``  liveliness token of the server; ``NAME/clients/ID`` one per client.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any, Literal

import msgspec

from armctl import errors as _errors
from armctl.errors import ArmError, BusError, PortBusyError, UsageError

#: the largest payload accepted (bytes): a command is a few hundred bytes, a state a few KiB
MAX_PAYLOAD = 16 * 1024
#: the protocol's version, in ``info``: a client refuses a server speaking another one
PROTOCOL = 1

Name = Annotated[str, msgspec.Meta(min_length=1, max_length=64)]
ClientId = Annotated[str, msgspec.Meta(min_length=1, max_length=96)]
Vec = Annotated[list[float], msgspec.Meta(max_length=8)]
Seq = Annotated[int, msgspec.Meta(ge=0, le=2**53)]
Epoch = Annotated[int, msgspec.Meta(ge=0, le=2**53)]
Joints = Annotated[dict[Name, float], msgspec.Meta(max_length=8)]


def key(name: str, leaf: str) -> str:
    return f"{name}/{leaf}"


def check_name(name: str) -> str:
    """A served arm's name: Zenoh key segments (``lab/arm1``), no wildcards or empty parts."""
    parts = name.split("/")
    ok = bool(name) and len(name) <= 128 and all(
        p and not set(p) & set("*$?#@") and p.isprintable() and " " not in p for p in parts)
    if not ok:
        raise UsageError(f"{name!r} is not a name for a served arm",
                         hint="use key segments like lab/arm1 (no spaces, *, $, ?, # or @)")
    return name


# --- control messages (NAME/ctl) -------------------------------------------------------------


class Ctl(msgspec.Struct, tag_field="op", forbid_unknown_fields=True):
    client: ClientId


class Acquire(Ctl, tag="acquire"):
    pass


class Renew(Ctl, tag="renew"):
    epoch: Epoch


class Release(Ctl, tag="release"):
    epoch: Epoch


class Stop(Ctl, tag="stop"):
    pass


class TimeQuery(Ctl, tag="time"):
    pass


CtlMsg = Acquire | Renew | Release | Stop | TimeQuery

# --- commands (NAME/cmd): carry the lease (client, epoch) and a sequence number -------------


class Cmd(msgspec.Struct, tag_field="op", forbid_unknown_fields=True):
    client: ClientId
    epoch: Epoch = 0
    seq: Seq = 0


class Read(Cmd, tag="read"):
    pass


class MoveTo(Cmd, tag="move_to"):
    target: Vec = []
    pitch: float | None = None
    elbow: Literal["up", "down", "nearest"] = "nearest"
    path: Literal["line", "joint"] = "line"
    speed: float | None = None
    duration: float | None = None
    plan_only: bool = False


class MoveJoints(Cmd, tag="move_joints"):
    targets: Joints = {}
    duration: float | None = None
    plan_only: bool = False


class Jog(Cmd, tag="jog"):
    joint: Name = "?"
    delta: float = 0.0
    plan_only: bool = False


class Home(Cmd, tag="home"):
    plan_only: bool = False


class Gripper(Cmd, tag="gripper"):
    fraction: float = 1.0


class Grasp(Cmd, tag="grasp"):
    force: float | None = None


class Torque(Cmd, tag="torque"):
    on: bool = True


class FollowStart(Cmd, tag="follow_start"):
    saturate: bool = False


class FollowEnd(Cmd, tag="follow_end"):
    pass


CmdMsg = (Read | MoveTo | MoveJoints | Jog | Home | Gripper | Grasp | Torque | FollowStart
          | FollowEnd)
#: the commands that need the control lease (a read does not)
CONTROLLED = (MoveTo, MoveJoints, Jog, Home, Gripper, Grasp, Torque, FollowStart, FollowEnd)

# --- streamed targets and heartbeats (NAME/target) -------------------------------------------


class Target(msgspec.Struct, forbid_unknown_fields=True):
    """One streamed target (``joints`` in rad, or ``tip`` in m with ``pitch``), or with
    neither a heartbeat: the holder is still there (``kind="beat"``)."""

    client: ClientId
    epoch: Epoch
    seq: Seq
    kind: Literal["joints", "tip", "beat"] = "beat"
    joints: Joints = {}
    vector: Vec = []
    tip: Vec = []
    pitch: float | None = None


_ctl = msgspec.json.Decoder(CtlMsg)
_cmd = msgspec.json.Decoder(CmdMsg)
_target = msgspec.json.Decoder(Target)
def _enc_hook(obj: Any) -> Any:
    """numpy scalars and arrays (the Arm's numbers) as plain JSON numbers and lists."""
    tolist = getattr(obj, "tolist", None)
    if callable(tolist):
        return tolist()
    raise NotImplementedError(f"not JSON serialisable: {type(obj).__name__}")


_encoder = msgspec.json.Encoder(enc_hook=_enc_hook)


class ProtocolError(ArmError, ValueError):
    """A payload that is not a message of this protocol (malformed, wrong fields, too big).
    Exit code 2: a bad request, like a bad command line."""

    exit_code = 2
    default_hint = "send a message of armctl's remote protocol (docs/remote.md)"


def _bounded(data: bytes) -> bytes:
    if len(data) > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {len(data)} bytes refused: at most {MAX_PAYLOAD}")
    return data


def _decode(decoder: msgspec.json.Decoder[Any], data: bytes, what: str) -> Any:
    try:
        return decoder.decode(_bounded(data))
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise ProtocolError(f"malformed {what}: {str(exc)[:200]}") from None


def decode_ctl(data: bytes) -> CtlMsg:
    msg: CtlMsg = _decode(_ctl, data, "control message")
    return msg


def decode_cmd(data: bytes) -> CmdMsg:
    msg: CmdMsg = _decode(_cmd, data, "command")
    return msg


def decode_target(data: bytes) -> Target:
    msg: Target = _decode(_target, data, "target")
    return msg


def encode(obj: Any) -> bytes:
    return _encoder.encode(obj)


def decode_json(data: bytes, what: str) -> dict[str, Any]:
    """A reply, a state or an info document (from the server): bounded, and an object."""
    try:
        out = msgspec.json.decode(_bounded(data))
    except msgspec.DecodeError as exc:
        raise ProtocolError(f"malformed {what}: {str(exc)[:200]}") from None
    if not isinstance(out, dict):
        raise ProtocolError(f"malformed {what}: not a JSON object")
    return out


def finite(v: Any, what: str) -> float:
    """A number from the wire, checked finite (a NaN would pass every comparison)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ProtocolError(f"malformed {what}: {v!r} is not a finite number")
    return float(v)


# --- errors across the wire ------------------------------------------------------------------


class RemoteError(BusError):
    """A served arm could not be reached, stopped answering, or sent something unusable.
    Exit code 6, like a servo bus that vanished: the link to the arm is gone."""

    default_hint = "check that `armctl serve` runs for that name and is reachable " \
        "(ARMCTL_ZENOH_CONNECT, zenoh_config; docs/remote.md)"
    params = ("zenoh_config",)


class StaleStateError(RemoteError):
    """The served arm's latest state is older than the client's bound: acting on it could
    move the arm from where it no longer is."""

    default_hint = "check the network to the served arm; nothing was commanded"


class ControlHeldError(PortBusyError):
    """Another client holds the served arm's control lease: this one is read-only."""

    default_hint = "wait until it releases control (or its lease expires); stop is always " \
        "accepted"


class LeaseLostError(ArmError):
    """This client's control lease ended (expired, or it went silent during motion): its
    commands are refused until it acquires control again. Never replayed: a new lease is a
    new epoch, and commands of an old one are refused."""

    exit_code = 5
    default_hint = "acquire control again (a reconnect never replays old commands)"


_KNOWN: dict[str, type[ArmError]] = {
    name: cls for name, cls in vars(_errors).items()
    if isinstance(cls, type) and issubclass(cls, ArmError)
}
_KNOWN.update({c.__name__: c for c in (ProtocolError, RemoteError, StaleStateError,
                                       ControlHeldError, LeaseLostError)})


#: the parameter names an error reply may carry (anything else is dropped, not spelled)
_PARAM = re.compile(r"[a-z][a-z0-9_]{0,39}")
MAX_PARAMS = 8


def error_info(exc: ArmError) -> dict[str, Any]:
    """An armctl error as a reply: its type (by name), message, hint and exit code, and the
    parameters it names (``ArmError.params``: the client's CLI spells them as its options)."""
    out: dict[str, Any] = {"type": type(exc).__name__, "message": exc.message, "hint": exc.hint,
                           "exit_code": exc.exit_code}
    if exc.params:
        out["params"] = list(exc.params)
    for attr in ("joint", "servo_id"):
        v = getattr(exc, attr, None)
        if isinstance(v, (int, str)):
            out[attr] = v
    return out


def error_from(info: Any, server: str) -> ArmError:
    """The error a reply describes, as the same ``armctl.errors`` type with the server's
    message (an unknown type becomes a ``RemoteError``). Built without its ``__init__``: the
    subclasses' extra fields (``joint``, ``servo_id``) are set from the reply, or ``None``."""
    if not isinstance(info, dict):
        return RemoteError(f"{server}: an error reply without a description")
    cls = _KNOWN.get(str(info.get("type")), RemoteError)
    message = str(info.get("message", "error"))[:2000]
    hint = info.get("hint")
    exc = cls.__new__(cls)
    params = info.get("params")
    named = tuple(params) if isinstance(params, list) and len(params) <= MAX_PARAMS and all(
        isinstance(n, str) and _PARAM.fullmatch(n) for n in params) else ()
    ArmError.__init__(exc, message, hint=str(hint)[:1000] if isinstance(hint, str) else None,
                      param=named)
    for attr in ("joint", "servo_id", "path", "key", "point", "limit", "time", "position"):
        setattr(exc, attr, None)
    exc.__dict__.setdefault("flags", ())
    for attr in ("joint", "servo_id"):
        v = info.get(attr)
        if isinstance(v, (int, str)):
            setattr(exc, attr, v)
    return exc
