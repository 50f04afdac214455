"""Telemetry: what the process holding a servo port reads and writes, for others to follow.

A serial port has one owner (``armctl.bus.sdk.lock``). While ``armctl teleop`` or ``move-to-xy``
owns it, ``armctl view`` cannot read the servos itself; instead the owner passes on what it
already reads and writes, and the view draws that, read-only. Nothing extra goes on the wire.

The transport is Zenoh, the same as for arms on the network (``armctl.remote``), here on a Unix
socket only: one transport, not two. Per port (named after the device's real path, like its
lock) everything lives in a per-user directory: ``$XDG_RUNTIME_DIR/armctl``, else
``/dev/shm/armctl-UID``, else ``/tmp/armctl-UID``, mode 0700, refused if it is anyone else's or
open to others. In it:

* ``NAME.json`` (0600), written atomically when the port is opened: who holds the port (pid,
  command line, a random session id) and, once a follower has asked for it, the Zenoh link:
  its endpoint and the owner's Zenoh id;
* ``NAME.sock`` (0600), the doorbell: a Unix datagram socket the owner's thread sleeps on. Its
  one message is ``ring`` (this session), from this user (the kernel's ``SCM_CREDENTIALS``);
  it carries no data and no command. A ring makes the owner open its Zenoh session;
* ``NAME.z`` (0600, and Zenoh's ``NAME.z.lock``), the Zenoh session's only endpoint
  (``unixsock-stream/``): peer mode, no TCP, no multicast or gossip scouting, at most
  ``MAX_FOLLOWERS`` sessions. Only this user (and root) can connect to a socket in a 0700
  directory. On it the owner publishes ``armctl/telemetry/NAME`` at most ``RATE_HZ`` times a
  second, only while a subscriber matches (Zenoh's matching status): the last values of every
  sync read (``present_position``, ``torque_enable``...), of every register block read (the
  watch's and status's health reads), the last goals written and the planned path (ticks per
  id), each with the ``time.monotonic()`` it happened at (one clock for every process on Linux
  and macOS, so a follower can tell how old it is); and answers ``armctl/telemetry/NAME/stop``.

Why a doorbell and not a Zenoh session from the start: every command that opens a port would
pay for importing zenoh and opening a session (about 15 ms and two runtime threads, measured by
``scripts/bench_follow_startup.py``) for a view that is almost never there; and Zenoh stays
an optional extra: a command without it runs as before, and only a follower is told how to
install it. With nobody following, the owner does nothing but store references (about a
microsecond a cycle); following costs one non-blocking Zenoh ``put`` (congestion control
``DROP``: a follower too slow to read loses a sample, the owner never blocks) of a few kB per
period, from the thread that read the servos.

A valid ``stop`` (this session, over the link only this user can reach) makes the owner raise
SIGINT in itself: exactly the path of Ctrl-C in its terminal, which every command already
answers by holding the arm where it is. Why a signal to itself and not a flag each loop polls:
Ctrl-C's path is the one tested everywhere (moves hold, teleop holds, calibration restores
torque, a second signal cannot cut the clean-up short: ``armctl.interrupts``), and it works in
every command, even one blocked in a read, without a line in each loop. Why through the owner
and not a ``kill`` from the view: the link lives and dies with the process that holds the port,
so a stop can never reach a pid reused after the owner exited; the session in the request must
match the one being shown; and the owner says on its own stderr who stopped it (as plain text:
the pid in it is the asker's own word).

Publishing never raises into the bus: a channel or a link that cannot be set up is logged and
skipped (the arm matters more than the view); a link that could not be opened is said in the
head file, for the follower to show. The bus layer publishes ticks by servo id only; turning
them into angles is the follower's business, with its config. The follower's side (the view's)
is ``armctl.view.channel``.
"""

from __future__ import annotations

from armctl.telemetry.base import (
    CRED,
    KEY_PREFIX,
    MAX_BYTES,
    MAX_FOLLOWERS,
    MAX_REQUEST,
    PLAN_POINTS,
    RATE_HZ,
    RENEW_S,
    STALE_S,
    VERSION,
    ZENOH_HINT,
    TelemetryError,
    channel_dir,
    channel_name,
    dir_path,
    link_config,
    link_key,
    paths,
    plain_text,
    zenoh_or_none,
)
from armctl.telemetry.publisher import Publisher, open_publisher

__all__ = ["CRED", "KEY_PREFIX", "MAX_BYTES", "MAX_FOLLOWERS", "MAX_REQUEST", "PLAN_POINTS",
           "RATE_HZ", "RENEW_S", "STALE_S", "VERSION", "ZENOH_HINT", "Publisher",
           "TelemetryError", "channel_dir", "channel_name", "dir_path", "link_config", "link_key",
           "open_publisher", "paths", "plain_text", "zenoh_or_none"]
