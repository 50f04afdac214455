"""``armctl calibrate`` end to end: every answer and every Enter through stdin, the test's hand on
the emulated servos."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from test_flow import PLAN, assert_matches_hand, hand_script, place
from typer.testing import CliRunner

from armctl.arm.connect import make_bus
from armctl.calibration.console import ConsoleOperator
from armctl.calibration.flow import SUPPORT
from armctl.cli import commands_calibrate
from armctl.cli.app import app
from armctl.config import loader as config
from tests.support.calibration import ROOT

runner = CliRunner()


class HandOnStdin(ConsoleOperator):
    """The real console operator (reading the runner's stdin), plus a hand that turns the
    servos between samples while it waits for each Enter."""

    def __init__(self, real: ConsoleOperator, bus: list[Any], waits: list[Any],
                 interrupt_at: int | None = None) -> None:
        self.__dict__.update(real.__dict__)
        self.buses = bus
        self.waits = waits
        self.n = 0
        self.interrupt_at = interrupt_at

    def wait_for_enter(self, prompt: str, sample: Callable[[], str]) -> None:
        if prompt.endswith(SUPPORT):  # "support the arm" before torque goes off: one Enter
            super().wait_for_enter(prompt, sample)
            return
        if self.n == self.interrupt_at:
            raise KeyboardInterrupt
        self.n += 1
        moves = self.waits.pop(0)

        def sample_with_hand() -> str:
            text = sample()
            while moves:
                for sid, d in moves.pop(0).items():
                    self.buses[0].sim.servos[sid].turn_by_hand(d)
                text = sample()
            return text

        super().wait_for_enter(prompt, sample_with_hand)


def wire(monkeypatch: pytest.MonkeyPatch, interrupt_at: int | None = None) -> list[Any]:
    buses: list[Any] = []

    def open_bus(cfg: config.ArmConfig, st: Any) -> Any:
        bus = make_bus(cfg, simulate=True)
        bus.open()
        place(bus, PLAN)
        bus.set_torque([3], True)  # one servo holding when calibration starts
        bus.close()
        buses.append(bus)
        return bus

    real_make = commands_calibrate.make_operator

    def make_operator(assume_yes: bool, to_stderr: bool = False) -> Any:
        real = real_make(assume_yes, to_stderr)
        assert isinstance(real, ConsoleOperator)
        return HandOnStdin(real, buses, hand_script(PLAN), interrupt_at)

    monkeypatch.setattr(commands_calibrate, "open_bus", open_bus)
    monkeypatch.setattr(commands_calibrate, "make_operator", make_operator)
    return buses


def test_whole_flow_through_stdin(so101_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    buses = wire(monkeypatch)
    enters = "\n" * 9  # support the arm, zero pose, six directions, range
    r = runner.invoke(app, ["--config", str(so101_file), "calibrate"], input=enters + "y\n")
    assert r.exit_code == 0, r.output
    assert "Torque is now OFF" in r.output and "Saved" in r.output
    assert "min" in r.output and "present" in r.output  # the range table was shown
    assert_matches_hand(so101_file, buses[0], PLAN)
    assert buses[0].sim.servos[3].get("torque_enable") == 1  # restored as found


def test_answering_no_saves_nothing(so101_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    wire(monkeypatch)
    before = so101_file.read_bytes()
    r = runner.invoke(app, ["--config", str(so101_file), "calibrate"], input="\n" * 9 + "n\n")
    assert r.exit_code == 1 and "Not saved" in r.output
    assert so101_file.read_bytes() == before


def test_input_ending_early_is_an_error(so101_file: Path, monkeypatch: pytest.MonkeyPatch
                                        ) -> None:
    wire(monkeypatch)
    before = so101_file.read_bytes()
    r = runner.invoke(app, ["--config", str(so101_file), "calibrate"], input="\n" * 4)
    assert r.exit_code == 7 and "input ended" in r.output
    assert so101_file.read_bytes() == before


def test_ctrl_c_through_the_cli(so101_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    buses = wire(monkeypatch, interrupt_at=7)  # during the range step
    before = so101_file.read_bytes()
    r = runner.invoke(app, ["--config", str(so101_file), "calibrate"], input="\n" * 10)
    assert r.exit_code == 130 and "interrupted" in r.output
    assert so101_file.read_bytes() == before
    torque = {sid: buses[0].sim.servos[sid].get("torque_enable") for sid in range(1, 7)}
    assert torque == {1: 0, 2: 0, 3: 1, 4: 0, 5: 0, 6: 0}


def test_script_wrapper_builds_the_same_command() -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("calibrate_script",
                                                  ROOT / "scripts" / "calibrate.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.split_args(["--check", "-c", "a.toml", "--json"]) == [
        "-c", "a.toml", "--json", "calibrate", "--check"]
