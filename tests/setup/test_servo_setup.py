"""New servos on the simulated bus, through the real backends: ids and baud rates are set one servo
at a time, every write verified, and refusals (taken id, two servos, wrong model) write nothing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from armctl.bus import create_bus
from armctl.bus.models import model_by_name
from armctl.cli.main import app
from armctl.config import loader as config
from armctl.doctor.servo_setup import assign_ids, find_single_servo, set_baudrate, set_id
from armctl.errors import BusError, UnknownModelError

ROOT = Path(__file__).resolve().parents[2]


def sim_bus(family: str, servos: dict[int, str], protocol: float | None = None) -> Any:
    kw: dict[str, Any] = {"family": family, "servos": servos}
    if protocol is not None:
        kw["protocol"] = protocol
    return create_bus("sim", **kw)


def eeprom_writes(wire: Any, name: str) -> list[Any]:
    return [p for p in wire.instructions()
            if p.instruction == "write" and name in getattr(p, "registers", {})]


@pytest.mark.parametrize(("family", "model", "protocol"), [
    ("dynamixel", "xl430-w250", 2.0), ("feetech", "sts3215", None), ("dynamixel", "ax-12a", 1.0)])
def test_set_id_moves_the_servo_and_verifies(family: str, model: str,
                                             protocol: float | None) -> None:
    bus = sim_bus(family, {1: model}, protocol)
    with bus:
        set_id(bus, 1, 5)
        assert bus.ping(5) == model_by_name(model).model_number
        assert 5 in bus.sim.servos and 1 not in bus.sim.servos


def test_set_id_refuses_a_taken_id_and_writes_nothing() -> None:
    bus = sim_bus("feetech", {1: "sts3215", 2: "sts3215"})
    with bus:
        bus.sim.clear_trace()
        with pytest.raises(BusError, match="already taken"):
            set_id(bus, 1, 2)
        assert not [p for p in bus.sim.instructions() if p.instruction == "write"]


def test_set_baudrate_follows_the_servo() -> None:
    bus = sim_bus("dynamixel", {1: "xl430-w250"}, 2.0)
    with bus:
        set_baudrate(bus, 1, 57_600)
        assert bus.baudrate == 57_600
        assert bus.ping(1) == 1060
        bus.set_baudrate(1_000_000)
        with pytest.raises(BusError):
            bus.ping(1)  # it really moved


def test_two_servos_at_once_are_refused() -> None:
    bus = sim_bus("feetech", {1: "sts3215", 7: "sts3215"})
    with bus, pytest.raises(BusError, match="more than one servo"):
        find_single_servo(bus, [1_000_000], likely_ids=(1, 7))


def _factory_flow(cfg: Any, wrong_model_at: str | None = None) -> tuple[Any, list[str]]:
    """A bus with no servos; each prompt 'connects' a new factory servo (id 1, factory speed)."""
    bus = sim_bus(cfg.bus.family, {}, cfg.bus.protocol)
    wire = bus.sim
    factory_baud = 57_600 if cfg.bus.family == "dynamixel" else 1_000_000
    said: list[str] = []

    def wait(prompt: str) -> None:
        name = prompt.split("'")[1]
        j = cfg.joint(name)
        for sid in list(wire.servos):
            wire.servos.pop(sid)  # the previous servo is unplugged
        model = "xl330-m288" if name == wrong_model_at else j.model
        servo = wire.add_servo(1, model)
        table = model_by_name(model)
        servo.set("baud_rate", table.baud_value(factory_baud))

    return bus, said, wait  # type: ignore[return-value]


@pytest.mark.parametrize("name", ["planar-2link.toml", "planar-3link.toml", "so101.toml"])
def test_assign_ids_sets_up_a_whole_arm(name: str) -> None:
    cfg = config.load(ROOT / "config" / name)
    bus, said, wait = _factory_flow(cfg)  # type: ignore[misc]
    kept: dict[int, Any] = {}

    def wait_and_keep(prompt: str) -> None:
        kept.update(bus.sim.servos)  # remember the set-up servos before "unplugging" them
        wait(prompt)

    with bus:
        done = assign_ids(cfg, bus, wait=wait_and_keep, say=said.append)
        kept.update(bus.sim.servos)
    # gripper first, as LeRobot's setup-motors (the config's order reversed), and said so
    assert [n for n, _ in done] == [j.name for j in reversed(cfg.joints)]
    assert said[0].startswith("order: " + cfg.joints[-1].name)
    for j in cfg.joints:
        servo = kept[j.servo_id]
        assert servo.id == j.servo_id
        assert servo.model.name == j.model
        table = model_by_name(j.model)
        assert table.baud_rates[servo.get("baud_rate")] == cfg.bus.baudrate
    assert len(said) == len(cfg.joints) + 1


def test_base_first_is_the_configs_order() -> None:
    cfg = config.load(ROOT / "config" / "so101.toml")
    bus, said, wait = _factory_flow(cfg)  # type: ignore[misc]
    with bus:
        done = assign_ids(cfg, bus, wait=wait, say=said.append, order="base-first")
    assert [n for n, _ in done] == [j.name for j in cfg.joints]


def test_the_whole_chain_connected_is_refused_before_the_first_write() -> None:
    """All six servos already on the bus (ids 1..6): the first joint's likely id (1) answers,
    but so do five others; refused before any write, not after "id 1 -> 1 ... verified"."""
    cfg = config.load(ROOT / "config" / "so101.toml")
    bus = sim_bus("feetech", {j.servo_id: j.model for j in cfg.joints})
    said: list[str] = []
    with bus, pytest.raises(BusError, match=r"more than one servo answers .*ids 1, 2, 3, 4, 5, "
                            r"6\); nothing was written"):
        assign_ids(cfg, bus, wait=lambda prompt: None, say=said.append, order="base-first")
    writes = [p for p in bus.sim.instructions() if p.instruction in ("write", "reg_write",
                                                                     "sync_write")]
    assert writes == []
    assert not any("verified" in s for s in said)


def test_assign_ids_refuses_the_wrong_model() -> None:
    cfg = config.load(ROOT / "config" / "koch.toml")
    bus, said, wait = _factory_flow(cfg, wrong_model_at="shoulder_pan")  # type: ignore[misc]
    with bus, pytest.raises(UnknownModelError, match="xl330-m288"):
        assign_ids(cfg, bus, wait=wait, say=said.append)
    assert bus.sim.servos[1].id == 1  # untouched


def test_cli_set_id_on_the_demo_arm_asks_first() -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["set-id", "2", "9"], input="n\n")
    assert res.exit_code == 1
    res = runner.invoke(app, ["set-id", "2", "9", "--yes"])
    assert res.exit_code == 0, res.output
    assert "now id 9" in res.stdout


def test_a_servo_at_an_unexpected_id_and_speed_is_found_by_the_scan() -> None:
    bus = sim_bus("dynamixel", {42: "xl430-w250"}, 2.0)
    bus.sim.servos[42].set("baud_rate", model_by_name("xl430-w250").baud_value(57_600))
    with bus:
        found = find_single_servo(bus, [1_000_000, 57_600], likely_ids=(1,))
    assert (found.servo_id, found.baudrate, found.model.name) == (42, 57_600, "xl430-w250")


@pytest.mark.parametrize("name", ["planar-3link.toml", "koch.toml"])
def test_setup_ids_dry_run_through_the_cli(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Through make_bus(cfg) (whose model map lists the finished arm) and the CLI's stdin."""
    import armctl.arm.connect as connect

    made: list[Any] = []
    real = connect.make_bus

    def spy(*a: Any, **k: Any) -> Any:
        made.append(real(*a, **k))
        return made[-1]

    monkeypatch.setattr(connect, "make_bus", spy)
    cfg = config.load(ROOT / "config" / name)
    res = CliRunner().invoke(app, ["--config", str(ROOT / "config" / name), "--dry-run",
                                   "setup-ids", "--yes"], input="\n" * len(cfg.joints))
    assert res.exit_code == 0, res.output
    assert res.stdout.count("verified") == len(cfg.joints)
    id_addr = model_by_name(cfg.joints[0].model).registers["id"].address
    ids = [p for p in made[-1].sim.instructions()
           if p.instruction == "write" and p.address == id_addr]
    assert len(ids) == sum(1 for j in cfg.joints if j.servo_id != 1)


def test_assign_ids_through_make_bus_with_the_configs_models() -> None:
    import armctl.arm.connect as connect
    from armctl.doctor.servo_setup import factory_servo_plugger

    cfg = config.load(ROOT / "config" / "so101.toml")
    bus = connect.make_bus(cfg, simulate=True)
    plug = factory_servo_plugger(cfg, bus)
    with bus:
        done = assign_ids(cfg, bus, wait=plug, say=lambda s: None)
    assert [n for n, _ in done] == [j.name for j in reversed(cfg.joints)]
    assert list(bus.sim.servos) == [1]  # the last one (shoulder_pan: gripper first), at its id
