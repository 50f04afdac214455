"""SIGTERM and SIGHUP stop armctl like Ctrl-C; a second signal never skips the hold or the torque
restore, and never ends in a traceback.

In-process tests send real signals to this process at the exact moment that matters (inside the
hold write, inside the torque restore); a few subprocess tests run ``armctl`` against
``armctl sim-bus`` on a pseudo-terminal, in real time, and signal it mid-move."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from armctl import interrupts
from armctl.arm.core import Arm
from armctl.config import loader as config
from armctl.errors import BusTimeoutError, MoveInterrupted
from tests.support.calibration import ScriptedOperator
from tests.support.robust import DEMO, ROOT
from tests.support.wirecheck import goal_writes_since

posix = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals and pseudo-terminals")


def _send(sig: int) -> None:
    os.kill(os.getpid(), sig)
    time.sleep(0.01)  # the handler runs in the main thread at the next bytecode


@pytest.fixture
def installed() -> Any:
    """The CLI's handlers, installed for one test and taken away after."""
    old = {s: signal.getsignal(s) for s in interrupts.SIGNALS}
    interrupts._stopping = False  # an in-process CLI run before this one has "exited"
    interrupts.install()
    yield
    for s, h in old.items():
        signal.signal(s, h)
    interrupts._installed = False


def _interrupted_move(arm: Arm, first: int, second: int | None) -> tuple[Any, int, Any]:
    """Signal ``first`` at step 5; ``second`` arrives inside the hold's goal write."""
    wire: Any = arm.bus.sim
    mark: dict[str, int] = {}

    def on_step(k: int, q: Any) -> None:
        if k == 5:
            mark["at"] = len(wire.trace)
            _send(first)

    real_write = arm.bus.write_goals

    def write_goals(goals: dict[int, int]) -> None:
        if "at" in mark and second is not None and "second" not in mark:
            mark["second"] = 1
            _send(second)  # Ctrl-C again, just as the hold is being written
        real_write(goals)

    arm.on_step = on_step
    arm.bus.write_goals = write_goals  # type: ignore[method-assign]
    with pytest.raises(MoveInterrupted) as info:
        arm.move_to([0.15, 0.05])
    return wire, mark["at"], info.value


@posix
@pytest.mark.parametrize(("first", "second"), [
    (signal.SIGINT, signal.SIGINT),
    (signal.SIGTERM, None),
    (signal.SIGHUP, None),
    (signal.SIGTERM, signal.SIGINT),
], ids=["double Ctrl-C", "SIGTERM", "SIGHUP", "SIGTERM then Ctrl-C"])
def test_a_signal_mid_move_holds_and_a_second_one_cannot_skip_the_hold(
        installed: Any, first: int, second: int | None) -> None:
    with Arm.from_config(None) as arm:
        wire, at, err = _interrupted_move(arm, first, second)
        writes = goal_writes_since(wire, at)
        assert len(writes) == 1, writes  # the hold, written whole, and nothing after it
        assert err.exit_code == 130 and "holding" in str(err)
        if first != signal.SIGINT:
            assert interrupts.signal_name(first) in str(err)
        assert all(s.get("torque_enable") == 1 for s in wire.servos.values())
        arm.read_joints()  # the bus still works


@posix
def test_without_install_a_second_ctrl_c_still_cannot_skip_the_hold() -> None:
    """A Python program using armctl.Arm (Python's own SIGINT handler): the shield takes SIGINT
    over just for the hold."""
    # Python's own handler, as a program started from a terminal has it (a shell's background
    # job starts with SIGINT ignored, and Python then keeps it ignored)
    was = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        interrupts._stopping = False
        with Arm.from_config(None) as arm:
            wire, at, _ = _interrupted_move(arm, signal.SIGINT, signal.SIGINT)
            assert len(goal_writes_since(wire, at)) == 1
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, was)


@posix
def test_limp_policy_goes_fully_limp_despite_a_second_signal(installed: Any,
                                                             tmp_path: Path) -> None:
    cfg = config.loads(DEMO.read_text().replace('on_exit = "hold"', 'on_exit = "limp"'))
    arm = Arm.from_config(cfg)
    real = arm.bus.set_torque

    def set_torque(ids: Any, on: bool) -> None:
        if not on:
            _send(signal.SIGINT)  # arrives while the servos are switched off
        real(ids, on)

    arm.bus.set_torque = set_torque  # type: ignore[method-assign]
    with pytest.raises(MoveInterrupted), arm:
        _, _, err = _interrupted_move(arm, signal.SIGTERM, None)
        raise err  # leaves the arm's context as the CLI does
    assert all(s.get("torque_enable") == 0 for s in arm.bus.sim.servos.values())


# ------------------------------------------------------------------------------ calibration
def _calibration(cfg_path: Path) -> tuple[Any, Any, Any]:
    from armctl.arm.connect import make_bus
    from armctl.calibration.flow import Calibration

    cfg = config.load(cfg_path)
    bus = make_bus(cfg, simulate=True)
    bus.open()
    for s in bus.sim.servos.values():
        s.set("torque_enable", 1)  # found holding: must end holding
    return cfg, bus, Calibration


@posix
def test_ctrl_c_during_the_torque_restore_after_a_bus_error_still_restores(
        tmp_path: Path) -> None:
    interrupts._stopping = False
    path = tmp_path / "arm.toml"
    path.write_text(DEMO.read_text())
    cfg, bus, calibration = _calibration(path)

    class FaultyOperator(ScriptedOperator):
        def wait_for_enter(self, prompt: str, sample: Any) -> None:
            from armctl.calibration.flow import SUPPORT

            if prompt.endswith(SUPPORT):
                sample()
                return
            raise BusTimeoutError("servo 2 did not answer", servo_id=2)

    real = bus.engage

    def engage(goals: dict[int, int]) -> None:
        if 1 in goals:
            _send(signal.SIGINT)  # Ctrl-C while servo 1's torque is being restored
        real(goals)

    bus.engage = engage
    op = FaultyOperator(bus, [])
    with pytest.raises(BusTimeoutError):  # the first error stands; the Ctrl-C did not cut in
        calibration(cfg, bus, op, source_text=path.read_text(), output=path).run()
    assert all(s.get("torque_enable") == 1 for s in bus.sim.servos.values())
    assert any("Torque restored on servo(s) 1, 2" in t for t in op.said), op.said


def test_an_interrupted_restore_goes_on_and_names_the_servo_left_limp(tmp_path: Path) -> None:
    """An interrupt no shield could hold back (not a signal: raised inside the bus) on servo 1:
    servo 2 is still restored, servo 1 is named as left limp, and the interrupt goes on."""
    path = tmp_path / "arm.toml"
    path.write_text(DEMO.read_text())
    cfg, bus, calibration = _calibration(path)
    real = bus.engage

    def engage(goals: dict[int, int]) -> None:
        if 1 in goals:
            raise KeyboardInterrupt
        real(goals)

    bus.engage = engage
    op = ScriptedOperator(bus, [], interrupt_at=0)
    with pytest.raises(KeyboardInterrupt):
        calibration(cfg, bus, op, source_text=path.read_text(), output=path).run()
    assert bus.sim.servos[2].get("torque_enable") == 1
    assert any("servo 1" in t and "may be limp" in t and "torque on shoulder" in t
               for t in op.said), op.said


# ------------------------------------------------------------------------ real processes
def _armctl(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "armctl", *args], capture_output=True,
                          text=True, timeout=60, env=env)


@pytest.fixture
def sim_port(tmp_path: Path) -> Any:
    """``armctl sim-bus`` serving the planar 2-link arm's servos on a pseudo-terminal."""
    env = {**os.environ, "ARMCTL_LOCK_DIR": str(tmp_path)}
    cfg = ROOT / "config" / "planar-2link.toml"
    server = subprocess.Popen([sys.executable, "-m", "armctl", "--config", str(cfg), "sim-bus"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    assert server.stdout is not None
    path = server.stdout.readline().strip()
    assert path.startswith("/dev/"), path
    yield cfg, path, env
    server.send_signal(signal.SIGTERM)  # sim-bus stops on SIGTERM too, cleanly
    _, err = server.communicate(timeout=10)
    assert "stopped" in err and "Traceback" not in err


def _pose(cfg: Path, port: str, env: dict[str, str]) -> list[float]:
    res = _armctl("--config", str(cfg), "--port", port, "--json", "pose", env=env)
    assert res.returncode == 0, res.stderr
    return [float(v) for v in json.loads(res.stdout)["joints_deg"].values()]


def _started_moving(proc: subprocess.Popen[str], timeout: float = 60.0) -> list[str]:
    """Wait until ``proc`` has printed its plan (the move starts right after), however long
    its start-up takes on a loaded machine; the stdout lines read so far."""
    assert proc.stdout is not None
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if line.startswith("plan:"):
            return lines
    raise AssertionError(f"no plan printed: {''.join(lines)}")


@posix
@pytest.mark.parametrize("signals", [[signal.SIGTERM], [signal.SIGHUP],
                                     [signal.SIGINT, signal.SIGINT]],
                         ids=["SIGTERM", "SIGHUP", "double Ctrl-C"])
def test_a_signalled_armctl_process_holds_the_arm(sim_port: Any, signals: list[int]) -> None:
    cfg, port, env = sim_port
    start = _pose(cfg, port, env)
    mover = subprocess.Popen([sys.executable, "-m", "armctl", "--config", str(cfg), "--port",
                              port, "move-to-xy", "150", "80", "--speed", "10"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    out_lines = _started_moving(mover)
    time.sleep(1.0)  # a second or so of a ten-second move
    for sig in signals:
        mover.send_signal(sig)
        time.sleep(0.02)
    rest, err = mover.communicate(timeout=30)
    out = "".join(out_lines) + rest
    assert mover.returncode == 130, (out, err)
    assert "Traceback" not in out + err, err
    errors = [ln for ln in err.splitlines() if ln.startswith("armctl: error")]
    assert len(errors) == 1 and "holding" in errors[0], err
    if signals[0] != signal.SIGINT:
        assert interrupts.signal_name(signals[0]) in errors[0], err
    held = _pose(cfg, port, env)
    assert held != start  # it had moved ...
    time.sleep(0.5)
    assert _pose(cfg, port, env) == held  # ... and holds there, not drifting on to the target
    status = _armctl("--config", str(cfg), "--port", port, "--json", "status", env=env)
    assert all(r["torque"] for r in json.loads(status.stdout)), status.stdout
