"""A dry run with a port reads where the real arm is, through the read-only bus, and starts its
simulation exactly there; the real arm sees only pings and reads."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from armctl.arm.connect import assumed_start, dry_run_port, dry_run_start, make_bus, read_start
from armctl.arm.core import Arm
from armctl.bus.readonly import READ_INSTRUCTIONS
from armctl.cli.main import app
from armctl.config import loader as config
from armctl.errors import BusError, PortUnavailableError, UnknownModelError
from tests.support.dryrun import ROOT

PLANAR = ROOT / "config" / "planar-2link.toml"
SO101 = ROOT / "config" / "so101.toml"
runner = CliRunner()


def real_arm(cfg: config.ArmConfig) -> Any:
    """A bus of the config's backend on an emulated arm: the "real" port of these tests."""
    return make_bus(cfg, simulate=True)


def host_names(wire: Any) -> set[str]:
    return {i.instruction for i in wire.instructions()}


@pytest.mark.parametrize("path", [PLANAR, SO101], ids=lambda p: p.stem)
def test_reads_the_pose_and_writes_nothing(path: Path) -> None:
    cfg = config.load(path)
    real = real_arm(cfg)
    wire = real.sim
    for k, servo in enumerate(wire.servos.values()):
        servo.set("present_position", servo.get("present_position") + 37 * (k + 1) - 60)
    present = {i: s.get("present_position") for i, s in wire.servos.items()}
    memory = {i: bytes(s.memory) for i, s in wire.servos.items()}
    start = read_start(cfg, bus=real)
    assert start.source == "port"
    assert dict(start.ticks) == present
    assert host_names(wire) <= READ_INSTRUCTIONS and "ping" in host_names(wire)
    assert {i: bytes(s.memory) for i, s in wire.servos.items()} == memory
    # and the simulated arm built from it reads exactly those positions
    with Arm.from_config(cfg, dry_run=True, start=start) as arm:
        assert arm.bus.read_positions(list(arm.joints.ids)) == present
        q = arm.read_vector()
    assert [round(v, 9) for v in q] == [round(start.angles[n], 9) for n in arm.names]


def test_the_real_homing_offset_is_carried_over() -> None:
    cfg = config.load(SO101)
    real = real_arm(cfg)
    servo = real.sim.servos[2]
    servo.set("homing_offset", 300)
    servo.set("present_position", 1900)
    start = read_start(cfg, bus=real)
    assert start.homing_offsets[2] == 300 and start.ticks[2] == 1900
    sim = make_bus(cfg, simulate=True, start=start)
    assert sim.sim.servos[2].get("homing_offset") == 300
    assert sim.sim.servos[2].get("present_position") == 1900


def test_a_wrong_model_is_refused_without_writing() -> None:
    cfg = config.load(PLANAR)
    joints = list(cfg.joints)
    joints[1] = dataclasses.replace(joints[1], model="xm430-w350")
    real = real_arm(cfg)  # the arm as built: xl430s
    with pytest.raises(UnknownModelError, match="elbow"):
        read_start(dataclasses.replace(cfg, joints=tuple(joints)), bus=real)
    assert host_names(real.sim) <= READ_INSTRUCTIONS


def test_a_silent_servo_names_the_joint() -> None:
    cfg = config.load(PLANAR)
    real = real_arm(cfg)
    real.sim.faults.mute(2)
    with pytest.raises(BusError, match="dry run: joint 'elbow'"):
        read_start(cfg, bus=real)
    assert host_names(real.sim) <= READ_INSTRUCTIONS


def test_which_port_a_dry_run_reads() -> None:
    cfg = config.load(PLANAR)
    assert dry_run_port(cfg) is None
    assert dry_run_port(cfg, "/dev/ttyUSB3") == "/dev/ttyUSB3"
    with_port = dataclasses.replace(cfg, bus=dataclasses.replace(cfg.bus, port="/dev/ttyUSB1"))
    assert dry_run_port(with_port) == "/dev/ttyUSB1"
    assert dry_run_port(with_port, "/dev/ttyUSB3") == "/dev/ttyUSB3"
    sim = dataclasses.replace(cfg, bus=dataclasses.replace(cfg.bus, backend="sim"))
    assert dry_run_port(sim, "/dev/ttyUSB3") is None
    assert dry_run_start(cfg).source in ("rest pose", "zero")
    with pytest.raises(PortUnavailableError):
        read_start(sim, "/dev/ttyUSB3")  # a simulated config has no real arm to read


def test_a_missing_port_is_an_error_not_a_guess(tmp_path: Path) -> None:
    res = runner.invoke(app, ["--config", str(PLANAR), "--port", str(tmp_path / "nope"),
                              "--dry-run", "move-to-xy", "150", "80"])
    assert res.exit_code == 6, res.output
    assert "no such port" in res.stderr and "Traceback" not in res.output


def test_assumed_start_is_the_rest_pose_clamped() -> None:
    cfg = config.load(PLANAR)
    rest = {"shoulder": 0.3, "elbow": -0.5}
    cfg = dataclasses.replace(cfg, motion=dataclasses.replace(cfg.motion, rest_pose=rest))
    start = assumed_start(cfg)
    assert start.source == "rest pose" and dict(start.angles) == rest
    with Arm.from_config(cfg, dry_run=True) as arm:
        q = arm.read_vector()
    assert abs(q[0] - 0.3) < 2e-3 and abs(q[1] + 0.5) < 2e-3


@pytest.mark.parametrize("args", [("set-id", "1", "5"), ("set-baud", "1", "57600"),
                                  ("torque", "on", "1")])
def test_backend_tools_under_dry_run_write_nothing(pty_arm: Any, args: tuple[str, ...]) -> None:
    """No config to simulate: --dry-run then means the real port, read-only."""
    cfg = config.load(PLANAR)
    path, wire = pty_arm(cfg)
    res = runner.invoke(app, ["--dry-run", *args, "--backend", "dynamixel", "--port", path,
                              "--yes"] if args[0] != "torque" else
                        ["--dry-run", *args, "--backend", "dynamixel", "--port", path])
    assert res.exit_code == 6, res.output
    assert "read-only" in res.stderr
    assert host_names(wire) <= READ_INSTRUCTIONS
    assert all(s.writes == [] for s in wire.servos.values())


def test_backend_scan_under_dry_run_still_reads(pty_arm: Any) -> None:
    cfg = config.load(PLANAR)
    path, wire = pty_arm(cfg)
    # its own process: a scan does not retry a servo that is slow to answer
    res = subprocess.run([sys.executable, "-m", "armctl", "--dry-run", "--json", "scan",
                          "--backend", "dynamixel", "--port", path], capture_output=True,
                         text=True, timeout=60, env=os.environ.copy())
    assert res.returncode == 0, res.stderr
    found = json.loads(res.stdout)
    assert [(s["id"], s["model"]) for s in found] == [(1, "xl430-w250"), (2, "xl430-w250")]
    assert host_names(wire) <= READ_INSTRUCTIONS
