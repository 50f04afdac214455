"""Opening a Zenoh session for armctl: endpoints, no multicast, and the loopback rule.

Why explicit endpoints and no multicast scouting by default: an arm must not become reachable
from a whole LAN because a laptop joined it. ``armctl serve`` listens on loopback
(``tcp/127.0.0.1:7447``) unless told otherwise, and clients connect to an endpoint they are
given (``ARMCTL_ZENOH_CONNECT``, default that same loopback one). Both run Zenoh's peer mode.

Off the loopback nothing is served without Zenoh's own authentication: a ``--zenoh-config`` file
(Zenoh's JSON5 config, ``zenoh.Config.from_file``) whose listen endpoints off loopback are all
``tls/`` or ``quic/`` with client certificates (``transport/link/tls/enable_mtls``), or which
sets user/password authentication (``transport/auth/usrpwd``) over TLS. ``check_exposure``
refuses anything else before the session opens. See docs/remote.md for what this protects.
"""

# lazy imports: zenoh (+3 ms CPU) and the protocol's msgspec (+28 ms CPU) are optional
# extras; the view's row of arms imports this module with [view] alone
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

import ipaddress
import json
import os
from pathlib import Path
from typing import Any

from armctl.errors import ConfigError, UsageError
from armctl.remote import require_remote

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
CONNECT_ENV = "ARMCTL_ZENOH_CONNECT"


def zenoh_module() -> Any:
    """``import zenoh``, or a one-line error saying how to install it."""

    require_remote()
    import zenoh

    return zenoh


def direct(callback: Any, drop: Any = None) -> Any:
    """A Zenoh callback run on Zenoh's own thread (``indirect=False``): no Python thread of its
    own, which would keep the interpreter from exiting until the session is closed. Every
    callback of armctl's is short: decode, check, store or reply."""
    return zenoh_module().handlers.Callback(callback, drop, indirect=False)


def endpoints_from_env() -> list[str]:
    raw = os.environ.get(CONNECT_ENV, "").strip()
    eps = [e.strip() for e in raw.split(",") if e.strip()] if raw else [DEFAULT_ENDPOINT]
    for e in eps:
        check_endpoint(e, CONNECT_ENV)
    return eps


def check_endpoint(ep: str, what: str) -> str:
    proto, sep, rest = ep.partition("/")
    if not sep or proto not in ("tcp", "tls", "quic", "udp", "unixsock-stream") or not rest:
        raise UsageError(f"{what}: {ep!r} is not a Zenoh endpoint",
                         hint="write e.g. tcp/127.0.0.1:7447 or tls/arm-host:7447")
    return ep


def _host(ep: str) -> str:
    rest = ep.partition("/")[2].split("#")[0].split("?")[0]
    if rest.startswith("["):
        return rest[1:rest.index("]")] if "]" in rest else rest
    return rest.rsplit(":", 1)[0]


def is_loopback(ep: str) -> bool:
    if ep.startswith("unixsock-stream/"):
        return True
    host = _host(ep)
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve anywhere


def load_config(path: Path | None) -> Any:
    zenoh = zenoh_module()
    if path is None:
        return zenoh.Config()
    if not path.is_file():
        raise ConfigError("no such Zenoh config file", path=str(path),
                          hint="give zenoh_config a Zenoh JSON5 config file",
                          param="zenoh_config")
    try:
        return zenoh.Config.from_file(str(path))
    except Exception as exc:  # zenoh.ZError: the file is not a valid Zenoh config
        raise ConfigError(f"not a valid Zenoh config: {str(exc).splitlines()[0][:200]}",
                          path=str(path)) from None


def _get(cfg: Any, key: str) -> Any:
    try:
        return json.loads(cfg.get_json(key))
    except Exception:  # the key does not exist in this zenoh version's schema
        return None


def check_exposure(cfg: Any, listen: list[str], *, from_file: bool) -> None:
    """Refuse to serve off the loopback without authentication (see the module's docstring)."""
    exposed = [e for e in listen if not is_loopback(e)]
    if not exposed:
        return
    if not from_file:
        raise UsageError(
            f"refusing to serve on {', '.join(exposed)} without authentication",
            param="zenoh_config",
            hint="serve on loopback (the default), or give zenoh_config with TLS client "
            "certificates or user/password over TLS (docs/remote.md)")
    plain = [e for e in exposed if not e.startswith(("tls/", "quic/"))]
    mtls = _get(cfg, "transport/link/tls/enable_mtls") is True
    usr = _get(cfg, "transport/auth/usrpwd") or {}
    pwd = bool(usr.get("user") and usr.get("password")) or bool(usr.get("dictionary_file"))
    if plain or not (mtls or pwd):
        why = (f"{', '.join(plain)} is not TLS" if plain
               else "it enables neither TLS client certificates nor user/password")
        raise ConfigError(
            f"refusing to serve off the loopback: {why}",
            hint="listen on tls/ or quic/ endpoints with transport/link/tls/enable_mtls = true "
            "or transport/auth/usrpwd (docs/remote.md)")


def open_session(*, listen: list[str] | None = None, connect: list[str] | None = None,
                 config_file: Path | None = None, serving: bool = False) -> Any:
    """A Zenoh peer session: ``listen`` (a server) and/or ``connect`` endpoints, multicast
    scouting off unless the config file says otherwise. A server is checked by
    ``check_exposure`` first."""
    zenoh = zenoh_module()
    cfg = load_config(config_file)
    if config_file is None:
        cfg.insert_json5("mode", '"peer"')
        cfg.insert_json5("scouting/multicast/enabled", "false")
    listen = list(listen or [])
    if serving:  # what it will listen on: --listen, else the file's own endpoints
        effective = listen
        if not listen and config_file is not None:
            file_listen = _get(cfg, "listen/endpoints") or []
            if isinstance(file_listen, dict):  # per-mode endpoints
                file_listen = [e for v in file_listen.values() for e in (v or [])]
            effective = [str(e) for e in file_listen]
        check_exposure(cfg, effective, from_file=config_file is not None)
    if listen or config_file is None:  # else the file's own listen endpoints stand
        cfg.insert_json5("listen/endpoints", json.dumps(listen))
    if connect is not None:
        cfg.insert_json5("connect/endpoints", json.dumps(connect))
    try:
        return zenoh.open(cfg)
    except Exception as exc:  # zenoh.ZError: the endpoint is taken, or unreachable
        from armctl.remote.protocol import RemoteError

        where = ", ".join(listen) or ", ".join(connect or []) or "the configured endpoints"
        raise RemoteError(f"could not open a Zenoh session on {where}: "
                          f"{str(exc).splitlines()[0][:200]}",
                          hint="is the port in use by another server? pick another "
                          "(listen=tcp/127.0.0.1:PORT)" if serving else None,
                          param="listen") from None
