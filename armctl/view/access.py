"""Who may use the live view: the page's own origin, a per-session token, bounded guessing.

Loopback is not a security boundary for browsers: any page the user visits (on any site) can open
a websocket to ``ws://127.0.0.1:PORT``, and every other user of this machine can connect to it
too. So the view trusts neither the address nor the string it was told to listen on:

* **Origin.** A browser sends the ``Origin`` of the page that opened a websocket, and a page cannot
  forge it (RFC 6455 section 10.2: servers "that are not intended to process input from any web
  page but only for certain sites SHOULD verify the |Origin| field"). ``Access.origin_refusal``
  lets in only the view's own origin: ``http://NAME:PORT`` where NAME is a name or address that
  reaches this server (a loopback name when a loopback address is bound, an address this machine
  has, its host name on a wildcard bind) and PORT is the view's port. No Origin (not a browser) is
  refused too: the only client is viser's page.
* **Token.** Every session has one (``secrets.token_urlsafe``), on loopback as on the network: an
  allowed origin alone gets the arm to look at, the controls need the token (from the URL armctl
  printed or opened, the page's Token field, or the browser's localStorage for this origin, which
  no other origin can read). It is compared with ``hmac.compare_digest``.
* **Guessing.** After a wrong token from an address, that address gets no comparison for
  ``COOLDOWN_S``; and at most ``GLOBAL_WRONG`` wrong tokens a second are looked at in all (an
  attacker cycling source addresses gains nothing). While refused, even the right token is not
  compared: otherwise the refusal would tell a guess apart.
* **Bound, not said.** Whether the server is on loopback is decided from the addresses the
  listening sockets are bound to (resolved as asyncio's ``create_server`` does: ``getaddrinfo``
  with ``AI_PASSIVE``, and ``""`` meaning every interface), never from the ``--host`` string.
"""

from __future__ import annotations

import hmac
import ipaddress
import socket
import threading
import time
import urllib.parse
from collections import deque
from collections.abc import Callable, Sequence

IPAddress = ipaddress.IPv4Address | ipaddress.IPv6Address

COOLDOWN_S = 1.0  # after a wrong token, no comparison for this long from that address
GLOBAL_WRONG = 10  # wrong tokens a second looked at, from all addresses together
MAX_ADDRESSES = 4096  # addresses remembered in cooldown (older ones are let go first)


def bound_addresses(host: str, port: int) -> list[IPAddress]:
    """The addresses a server told to listen on ``host`` binds: as asyncio resolves them
    (``loop.create_server``: ``host=""`` or ``None`` is every interface, else ``getaddrinfo``
    with ``AI_PASSIVE``; a name can give several). Unresolvable: an empty list."""
    try:
        infos = socket.getaddrinfo(host or None, port, type=socket.SOCK_STREAM,
                                   flags=socket.AI_PASSIVE)
    except (OSError, UnicodeError):
        return []
    out: list[IPAddress] = []
    for _family, _type, _proto, _name, sockaddr in infos:
        try:
            ip = ipaddress.ip_address(str(sockaddr[0]).split("%", 1)[0])
        except ValueError:
            continue
        if ip not in out:
            out.append(ip)
    return out


def one_port(addresses: Sequence[IPAddress]) -> int:
    """A port free on every one of ``addresses``, for a server asked for "any free port" on
    several of them: asyncio would give each socket its own ephemeral port, and the URL can
    name one only. 0 if none is found (then the OS picks, per socket)."""
    for _ in range(20):
        with socket.socket(socket.AF_INET if addresses[0].version == 4 else socket.AF_INET6,
                           socket.SOCK_STREAM) as probe:
            probe.bind((str(addresses[0]), 0))
            port = int(probe.getsockname()[1])
        if all(_free(ip, port) for ip in addresses[1:]):
            return port
    return 0


def _free(ip: IPAddress, port: int) -> bool:
    family = socket.AF_INET6 if ip.version == 6 else socket.AF_INET
    try:
        with socket.socket(family, socket.SOCK_STREAM) as s:
            if family == socket.AF_INET6:
                s.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
            s.bind((str(ip), port))
    except OSError:
        return False
    return True


def is_loopback(addresses: Sequence[IPAddress]) -> bool:
    """Only loopback addresses bound (``0.0.0.0`` and ``::`` are every interface: not)."""
    return bool(addresses) and all(ip.is_loopback for ip in addresses)


def is_wildcard(ip: IPAddress) -> bool:
    return ip.is_unspecified


def page_host(host: str, addresses: Sequence[IPAddress]) -> str:
    """The host part of the URL to print: a name that reaches the server, never ``""``."""
    if any(is_wildcard(ip) for ip in addresses):
        name = socket.gethostname()
    elif host and not _is_ip(host):
        name = host  # a name the user gave (and that resolved): theirs to print
    elif addresses:
        name = str(addresses[0])
    else:
        name = host or "127.0.0.1"
    return f"[{name}]" if ":" in name else name


def _is_ip(text: str) -> bool:
    try:
        ipaddress.ip_address(text)
    except ValueError:
        return False
    return True


def _local_address(ip: IPAddress) -> bool:
    """Does this machine have ``ip``? (a socket can be bound to it only if so)"""
    family = socket.AF_INET6 if ip.version == 6 else socket.AF_INET
    try:
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.bind((str(ip), 0))
    except OSError:
        return False
    return True


class Access:
    """The view's door: which origins may connect and whether a token opens the controls."""

    def __init__(self, token: str, *, host: str, port: int,
                 addresses: Sequence[IPAddress] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not token:
            raise ValueError("the view needs a token")
        self._token = token.encode()
        self.port = port
        self.host = host
        self.addresses = list(bound_addresses(host, port) if addresses is None else addresses)
        self.loopback = is_loopback(self.addresses)
        wildcard = any(is_wildcard(ip) for ip in self.addresses)
        names = set()
        if wildcard or any(ip.is_loopback for ip in self.addresses):
            names.add("localhost")
        if wildcard:
            names.update({socket.gethostname().lower(), socket.getfqdn().lower()})
        if host and not _is_ip(host):
            names.add(host.lower().rstrip("."))
        self._names = frozenset(n for n in names if n)
        self._clock = clock
        self._lock = threading.Lock()
        self._cooling: dict[str, float] = {}  # address -> end of its cooldown (monotonic)
        self._wrong: deque[float] = deque()  # times of the last wrong tokens, all addresses

    # ------------------------------------------------------------------ origin
    def origin_refusal(self, origin: str | None) -> str | None:
        """Why a websocket with this ``Origin`` header is refused, or None (it is the view's
        own origin)."""
        if not origin:
            return "no Origin header (not the view's page)"
        shown = origin[:80]
        try:
            parts = urllib.parse.urlsplit(origin)
            port = parts.port
        except ValueError:
            return f"Origin {shown!r} is not an origin"
        if parts.scheme != "http" or parts.path or parts.query or not parts.hostname:
            return f"Origin {shown!r} is not this view's page"
        if not self._reaches_us(parts.hostname):
            return f"Origin {shown!r} is another site's page"
        if (port or 80) != self.port:
            return f"Origin {shown!r} is another port's page"
        return None

    def _reaches_us(self, hostname: str) -> bool:
        name = hostname.lower().rstrip(".")
        if name in self._names:
            return True
        try:
            ip = ipaddress.ip_address(name.split("%", 1)[0])
        except ValueError:
            return False  # a DNS name that is not ours (e.g. a rebinding attacker's)
        if ip in self.addresses:
            return True
        # a wildcard bind listens on every address of its family (asyncio sets IPV6_V6ONLY on
        # its IPv6 sockets, so "::" alone does not take IPv4)
        if any(is_wildcard(a) and a.version == ip.version for a in self.addresses):
            return ip.is_loopback or _local_address(ip)
        return False

    # ------------------------------------------------------------------ token
    def remembered(self) -> int:
        """How many addresses are remembered for their wrong tokens (bounded)."""
        with self._lock:
            return len(self._cooling)

    def check(self, given: str, address: str) -> bool | None:
        """Is ``given`` the token? None: not compared (``address``, or everyone, guessed wrong
        too recently; try again in a second)."""
        now = self._clock()
        with self._lock:
            while self._wrong and now - self._wrong[0] >= 1.0:
                self._wrong.popleft()
            if self._cooling.get(address, -1.0) > now or len(self._wrong) >= GLOBAL_WRONG:
                return None
            if hmac.compare_digest(given.encode(), self._token):
                return True
            self._wrong.append(now)
            self._cooling.pop(address, None)
            self._cooling[address] = now + COOLDOWN_S
            if len(self._cooling) > MAX_ADDRESSES:  # bounded: the oldest cooldowns go first
                for key in [k for k, end in self._cooling.items() if end <= now]:
                    del self._cooling[key]
                while len(self._cooling) > MAX_ADDRESSES:
                    del self._cooling[next(iter(self._cooling))]
            return False
