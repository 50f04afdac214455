"""Bad input through the command line: one line saying what is wrong, a non-zero exit code, no
traceback, and nothing changed on the bus (no goal written, no torque switched on), read from the
simulated wire's trace of every bus the CLI built."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from tests.support.cli import sim_config
from tests.support.wirecheck import goal_writes_since, torque_writes_since, writes_since

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()


@pytest.fixture
def buses(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[Any]]:
    """Every bus the CLI builds (the real factory, recorded)."""
    import armctl.arm.connect as connect

    real = connect.make_bus
    made: list[Any] = []

    def make_bus(*args: Any, **kwargs: Any) -> Any:
        bus = real(*args, **kwargs)
        made.append(bus)
        return bus

    monkeypatch.setattr(connect, "make_bus", make_bus)
    yield made


def one_error_line(res: Any) -> str:
    assert res.exit_code not in (0, None), res.output
    assert "Traceback" not in res.output and "Traceback" not in res.stderr, res.stderr
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    lines = [ln for ln in res.stderr.splitlines() if "error" in ln.lower()]
    assert len(lines) == 1, res.stderr
    return lines[0]


def assert_bus_untouched(buses: list[Any]) -> None:
    for bus in buses:
        wire = getattr(bus, "sim", None)
        assert wire is not None, "a bad-input test must run on the simulated bus"
        assert not goal_writes_since(wire, 0)
        assert not torque_writes_since(wire, 0)
        assert not writes_since(wire, 0)
        assert not bus.is_open


ARMS = ["planar-2link", "planar-3link"]

# (arguments, words the one error line must contain, exit code)
BAD = [
    (["move-to-xy", "500", "0"], ["beyond the arm's reach", "reachable band"], 4),
    (["move-to-xy", "nan", "100"], ["not a finite number"], 4),
    (["move-to-xy", "100", "inf"], ["not a finite number"], 4),
    (["move-to-xy", "-1e309", "0"], ["not a finite number"], 4),
    (["jog", "elbow", "500"], ["elbow", "range"], 4),
    (["jog", "elbow", "nan"], ["elbow", "finite"], 4),
    (["jog", "shoulder", "-120"], ["shoulder", "range"], 4),
    (["jog", "knee", "10"], ["knee"], 2),
    (["move-to-xy", "150", "50", "--elbow", "sideways"], ["elbow"], 2),
    (["move-to-xy", "150", "50", "--duration", "-2"], ["duration"], 2),
    (["move-to-xy", "150", "50", "--duration", "0.001"], ["at least"], None),
    (["move-to-xy", "150", "50", "--speed", "0"], ["speed"], 2),
]


@pytest.mark.parametrize("which", ARMS)
@pytest.mark.parametrize(("args", "words", "code"), BAD, ids=lambda v: " ".join(v)
                         if isinstance(v, list) else None)
def test_bad_command_is_one_line_and_touches_nothing(
    tmp_path: Path, buses: list[Any], which: str, args: list[str], words: list[str],
    code: int | None,
) -> None:
    res = runner.invoke(app, ["--config", str(sim_config(tmp_path, which)), *args])
    line = one_error_line(res)
    for w in words:
        assert w in line, line
    if code is not None:
        assert res.exit_code == code
    assert_bus_untouched(buses)


@pytest.mark.parametrize("which", ARMS)
def test_dry_run_of_a_real_config_refuses_the_same_way(buses: list[Any], which: str) -> None:
    res = runner.invoke(app, ["--config", str(ROOT / "config" / f"{which}.toml"), "--dry-run",
                              "jog", "elbow", "500"])
    assert "elbow" in one_error_line(res)
    assert_bus_untouched(buses)


@pytest.mark.parametrize("which", ARMS)
def test_negative_coordinates_are_numbers(tmp_path: Path, buses: list[Any], which: str) -> None:
    res = runner.invoke(app, ["--config", str(sim_config(tmp_path, which)), "--json",
                              "move-to-xy", "100", "-80"])
    assert res.exit_code == 0, res.stderr
    import json

    data = json.loads(res.stdout)
    assert data["target_mm"] == [100.0, -80.0]
    tip = data["final_tip_mm"]
    assert abs(tip[0] - 100.0) < 1.0 and abs(tip[1] + 80.0) < 1.0
    assert goal_writes_since(buses[0].sim, 0)  # it did move


def test_negative_jog_is_a_number(tmp_path: Path, buses: list[Any]) -> None:
    res = runner.invoke(app, ["--config", str(sim_config(tmp_path, "planar-2link")), "--json",
                              "jog", "elbow", "-20"])
    assert res.exit_code == 0, res.stderr
    import json

    assert abs(json.loads(res.stdout)["final_deg"]["elbow"] + 20.0) < 2.0


def _broken(tmp_path: Path, edit: str) -> Path:
    text = (ROOT / "config" / "planar-2link.toml").read_text(encoding="utf-8")
    if edit == "unknown-key":
        text = text.replace("[geometry]", "[geometry]\nsegment_mm = [1, 2]", 1)
    elif edit == "bad-type":
        text = text.replace("max_deg = 90", 'max_deg = "ninety"', 1)
    elif edit == "bad-range":
        text = text.replace("min_deg = -150", "min_deg = 170", 1)
    elif edit == "not-toml":
        text = text.replace("[geometry]", "[geometry", 1)
    elif edit == "bad-model":
        text = text.replace('model = "xl430-w250"', 'model = "xl999"', 1)
    path = tmp_path / "broken.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(("edit", "key"), [
    ("unknown-key", "geometry.segment_mm"),
    ("bad-type", "joints[0].max_deg"),
    ("bad-range", "joints[1].min_deg"),
    ("not-toml", "TOML"),
    ("bad-model", "joints[0].model"),
])
def test_malformed_config_names_file_and_key(
    tmp_path: Path, buses: list[Any], edit: str, key: str
) -> None:
    path = _broken(tmp_path, edit)
    res = runner.invoke(app, ["--config", str(path), "--dry-run", "move-to-xy", "150", "50"])
    line = one_error_line(res)
    assert str(path) in line and key in line, line
    assert res.exit_code == 3
    assert not buses  # refused before any bus existed


def test_missing_config_file(tmp_path: Path, buses: list[Any]) -> None:
    missing = tmp_path / "nope.toml"
    res = runner.invoke(app, ["--config", str(missing), "home"])
    line = one_error_line(res)
    assert str(missing) in line and "not found" in line
    assert not buses


@pytest.mark.parametrize("which", ARMS)
def test_missing_port_for_real_hardware_never_falls_back_to_sim(
    buses: list[Any], which: str
) -> None:
    res = runner.invoke(app, ["--config", str(ROOT / "config" / f"{which}.toml"),
                              "move-to-xy", "150", "50"])
    line = one_error_line(res)
    assert "no serial port" in line and "--port" in line
    assert res.exit_code == 6  # PortUnavailableError
    assert not buses  # no bus at all: in particular, no simulated one
    assert "SIMULATED" not in res.stderr


def test_nonexistent_port_is_port_unavailable(tmp_path: Path) -> None:
    res = runner.invoke(app, ["--config", str(ROOT / "config" / "planar-2link.toml"),
                              "--port", str(tmp_path / "ttyUSB9"), "home"])
    line = one_error_line(res)
    assert "ttyUSB9" in line
    assert res.exit_code == 6


@pytest.mark.parametrize("which", ARMS)
def test_servo_that_does_not_answer(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                    which: str) -> None:
    import armctl.arm.connect as connect

    real = connect.make_bus
    made: list[Any] = []

    def make_bus(*args: Any, **kwargs: Any) -> Any:
        bus = real(*args, **kwargs)
        bus.sim.faults.mute(1)
        made.append(bus)
        return bus

    monkeypatch.setattr(connect, "make_bus", make_bus)
    res = runner.invoke(app, ["--config", str(sim_config(tmp_path, which)), "home"])
    line = one_error_line(res)
    assert "'shoulder'" in line and "servo id 1" in line
    assert res.exit_code == 6
    assert_bus_untouched(made)
