"""Faults on the network, judged by the goals on the simulated wire: a client killed or frozen
mid-stream or mid-move (the arm holds within ``hold_after``, the default 100 ms, and a client
that comes back replays nothing), a server that dies or freezes (the client raises, naming it).

The server runs in this process (its wire is sampled here every 2 ms), each client in its own
process with its own Zenoh session. Bounds are the server's ``hold_after`` plus slack for a
loaded 2-core machine; the measured figures are printed (``pytest -s``)."""

from __future__ import annotations

import contextlib
import math
import signal
import subprocess
import sys
import threading
import time
from typing import Any

import pytest

from armctl.errors import ArmError
from armctl.remote import connect
from armctl.remote import protocol as p
from tests.remote.conftest import SO101, env, free_port, python

HOLD = 0.1  # the default bound
SLACK = 0.25  # a control period, the sampler's, and a loaded 2-core machine's scheduling

STREAM = """
import math, time
import numpy as np
from armctl.errors import ArmError
from armctl.remote import connect
arm = connect("lab/arm1")
lo = np.radians([arm.info["ranges_deg"][n][0] for n in arm.names]) + 0.01
hi = np.radians([arm.info["ranges_deg"][n][1] for n in arm.names]) - 0.01
q = np.clip(arm.read_vector(), lo, hi)
with arm.follow() as f:
    t0 = time.monotonic()
    print("streaming", flush=True)
    try:
        while True:
            q[0] = math.radians(40 * math.sin(time.monotonic() - t0))
            f.set_vector(q)
            time.sleep(0.01)
    except Exception as exc:
        print("refused:", type(exc).__name__, exc, flush=True)
"""

MOVE = """
import math
from armctl.errors import ArmError
from armctl.remote import connect
arm = connect("lab/arm1")
print("moving", flush=True)
arm.move_joints({"shoulder_pan": math.radians(60)}, duration=6.0)
"""


def _start(code: str, served: Any, ready: str) -> subprocess.Popen[str]:
    proc = python(code, served.endpoint)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert ready in line, line + (proc.stderr.read() if proc.stderr else "")
    return proc


def _moving(served: Any, timeout: float = 10.0) -> None:
    """Until the goals on the wire have changed for a while (the stream or move is on)."""
    deadline = time.monotonic() + timeout
    n = len(served.goals)
    while len(served.goals) < n + 10:
        assert time.monotonic() < deadline, "the arm never moved"
        time.sleep(0.01)
    assert not served.server.holds, f"held before the fault: {served.server.holds}"


def _held_after(served: Any, t_fault: float, quiet: float = 0.6) -> float:
    """Seconds from the fault to the last goal change; and the goals stay still after."""
    time.sleep(max(0.0, t_fault + HOLD + SLACK + quiet + 0.1 - time.monotonic()))
    changes = [t for t, _ in served.goals if t > t_fault]
    last = max(changes, default=t_fault)
    assert time.monotonic() - last >= quiet, "the goals kept changing"
    return last - t_fault


@pytest.mark.parametrize("script,ready", [(STREAM, "streaming"), (MOVE, "moving")],
                         ids=["stream", "move"])
def test_client_killed_the_arm_holds(serve_arm: Any, script: str, ready: str) -> None:
    served = serve_arm(hold_after=HOLD)
    proc = _start(script, served, ready)
    try:
        _moving(served)
        t_kill = time.monotonic()
        proc.kill()
        took = _held_after(served, t_kill)
        print(f"\nkilled mid-{ready}: last goal {took * 1000:.0f} ms after the kill "
              f"(bound {HOLD * 1000:.0f} ms + {SLACK * 1000:.0f} ms slack)")
        assert took <= HOLD + SLACK
        assert served.server.lease.holder() is None  # its lease ended with it
    finally:
        proc.kill()
        proc.wait()


def test_client_frozen_the_arm_holds_and_nothing_is_replayed(serve_arm: Any) -> None:
    """SIGSTOP keeps the client's connection open (no liveliness change): the server's own
    silence bound must hold the arm. SIGCONT: the client's old lease is over; its targets are
    refused (the arm stays still) and its next set_* raises."""
    served = serve_arm(hold_after=HOLD)
    proc = _start(STREAM, served, "streaming")
    try:
        _moving(served)
        t_stop = time.monotonic()
        proc.send_signal(signal.SIGSTOP)
        took = _held_after(served, t_stop)
        silent = served.server.holds[-1]["silent_s"]
        print(f"\nfrozen: held {took * 1000:.0f} ms after SIGSTOP; the server saw "
              f"{silent * 1000:.0f} ms of silence (bound {HOLD * 1000:.0f} ms)")
        assert HOLD < silent <= HOLD + SLACK
        assert took <= HOLD + SLACK
        held = served.goal_ticks()
        t_cont = time.monotonic()
        proc.send_signal(signal.SIGCONT)
        out, err = proc.communicate(timeout=20)
        assert "refused:" in out, out + err
        assert "LeaseLostError" in out or "MotionError" in out, out
        assert served.goal_ticks() == held
        assert not [t for t, _ in served.goals if t > t_cont]
    finally:
        proc.kill()
        proc.wait()


def _serve_process(endpoint: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "armctl", "--config", str(SO101), "--dry-run", "serve",
         "--name", "lab/arm1", "--listen", endpoint], env=env(endpoint), text=True,
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    assert proc.stderr is not None
    for line in proc.stderr:
        if "serving" in line:
            return proc
    raise AssertionError("the server did not start")


def test_a_server_that_dies_mid_move_is_named() -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    server = _serve_process(ep)
    try:
        with connect("lab/arm1", endpoints=[ep]) as arm:
            errors: list[BaseException] = []

            def move() -> None:
                try:
                    arm.move_joints({"shoulder_pan": math.radians(60)}, duration=6.0)
                except BaseException as exc:
                    errors.append(exc)

            t = threading.Thread(target=move)
            t.start()
            time.sleep(0.8)
            t_kill = time.monotonic()
            server.kill()
            t.join(timeout=10)
            took = time.monotonic() - t_kill
            assert len(errors) == 1 and isinstance(errors[0], p.RemoteError), errors
            assert "lab/arm1" in errors[0].message and errors[0].exit_code == 6
            print(f"\nserver killed: the client raised after {took * 1000:.0f} ms")
            assert took < 3.0
            time.sleep(arm.max_state_age + 0.1)  # its last state was fresh a moment ago
            with pytest.raises(p.RemoteError, match="lab/arm1"):
                arm.read_joints()
    finally:
        server.kill()
        server.wait()


def test_a_frozen_server_state_is_not_acted_on() -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    server = _serve_process(ep)
    try:
        with connect("lab/arm1", endpoints=[ep], max_state_age=0.3) as arm:
            assert arm.read_joints()
            server.send_signal(signal.SIGSTOP)
            time.sleep(0.5)
            t0 = time.monotonic()
            with pytest.raises(p.StaleStateError, match="old"):
                arm.read_joints()
            assert time.monotonic() - t0 < 3.0
            server.send_signal(signal.SIGCONT)
            deadline = time.monotonic() + 10
            while True:  # fresh again once it runs
                try:
                    assert arm.read_joints()
                    break
                except p.StaleStateError:
                    assert time.monotonic() < deadline
    finally:
        server.send_signal(signal.SIGCONT)
        server.kill()
        server.wait()


def test_a_cut_connection_holds_and_a_restored_one_replays_nothing(serve_arm: Any) -> None:
    """The client reaches the arm through a relay; cutting it mid-stream closes the
    connection (the server's side notices the client's liveliness token vanish, or its
    silence): the arm holds. Restored, Zenoh reconnects by itself; the stream stays over, the
    old lease is refused, and a fresh command acquires a new one."""
    from tests.remote.relay import Relay

    served = serve_arm(hold_after=HOLD)
    relay = Relay(int(served.endpoint.rsplit(":", 1)[1]))
    try:
        with connect("lab/arm1", endpoints=[f"tcp/127.0.0.1:{relay.port}"]) as arm:
            import numpy as np

            lo = np.radians([arm.info["ranges_deg"][n][0] for n in arm.names]) + 0.01
            hi = np.radians([arm.info["ranges_deg"][n][1] for n in arm.names]) - 0.01
            q = np.clip(arm.read_vector(), lo, hi)
            old_epoch = 0
            with arm.follow() as f:
                old_epoch = arm.epoch
                t0 = time.monotonic()
                stop = threading.Event()

                def stream() -> None:
                    while not stop.is_set():
                        q[0] = math.radians(40 * math.sin(time.monotonic() - t0))
                        with contextlib.suppress(ArmError):
                            f.set_vector(q)
                        time.sleep(0.01)

                t = threading.Thread(target=stream, daemon=True)
                t.start()
                _moving(served)
                t_cut = time.monotonic()
                relay.cut()
                took = _held_after(served, t_cut)
                print(f"\ncut: last goal {took * 1000:.0f} ms after the cut")
                assert took <= HOLD + SLACK
                held = served.goal_ticks()
                relay.restore()
                deadline = time.monotonic() + 20
                while arm.gone is not None or time.monotonic() - t_cut < 1.0:
                    assert time.monotonic() < deadline, "zenoh did not reconnect"
                    time.sleep(0.05)
                time.sleep(0.5)
                stop.set()
                t.join()
                assert served.goal_ticks() == held  # nothing the stream sent was taken
                with pytest.raises(ArmError):
                    f.set_vector(q)
            assert old_epoch and served.server.lease.epoch == old_epoch  # none granted since
            arm.move_joints({"shoulder_pan": 0.1}, duration=1.0)  # a new lease, fresh
            assert arm.epoch > old_epoch
            assert served.goal_angles()[0] == pytest.approx(0.1, abs=0.005)
    finally:
        relay.close()
