"""``armctl init KIND [NAME]``: configs of the user's own from the packaged templates, found by
name with ``--config NAME``; and ``calibrate`` never saving into the templates."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from armctl.config import loader, locate

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def xdg(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    monkeypatch.chdir(tmp_path)  # no config/ folder here: as after a wheel install
    return tmp_path / "xdg" / "armctl"


@pytest.mark.parametrize("kind", list(locate.TEMPLATES))
def test_init_writes_a_loadable_config_with_the_port(kind: str, xdg: Path) -> None:
    res = CliRunner().invoke(app, ["init", kind, "myarm", "--port", "/dev/ttyACM7"])
    assert res.exit_code == 0, res.output
    path = xdg / "myarm.toml"
    cfg = loader.load(path)
    assert cfg.name == "myarm" and cfg.bus.port == "/dev/ttyACM7"
    template = loader.load(locate.DATA_DIR / locate.TEMPLATES[kind].file)
    assert [j.name for j in cfg.joints] == [j.name for j in template.joints]
    assert cfg.needs_calibration == template.needs_calibration
    assert "armctl --config myarm doctor" in res.stdout
    if kind == "koch-leader":  # LeRobot's koch_leader: XL330-M077 on every joint
        assert {j.model for j in cfg.joints} == {"xl330-m077"}


def test_init_default_names_and_no_port(xdg: Path) -> None:
    res = CliRunner().invoke(app, ["init", "so101-leader"])
    assert res.exit_code == 0, res.output
    assert (xdg / "leader.toml").is_file()
    assert loader.load(xdg / "leader.toml").bus.port is None
    assert "armctl find-port --unplug" in res.stdout  # the next step without a port


def test_init_refuses_to_overwrite_without_force(xdg: Path) -> None:
    runner = CliRunner()
    assert runner.invoke(app, ["init", "so101-follower"]).exit_code == 0
    path = xdg / "follower.toml"
    path.write_text(path.read_text() + "# my edit\n")
    res = runner.invoke(app, ["init", "so101-follower"])
    assert res.exit_code == 3 and "exists" in res.output and "--force" in res.output
    assert path.read_text().endswith("# my edit\n")  # untouched
    res = runner.invoke(app, ["init", "so101-follower", "--force", "--port", "/dev/ttyACM0"])
    assert res.exit_code == 0, res.output
    assert loader.load(path).bus.port == "/dev/ttyACM0"
    assert (xdg / "follower.toml.bak").read_text().endswith("# my edit\n")  # kept


@pytest.mark.parametrize(("args", "code", "words"), [
    (["init", "so100"], 2, "kinds are: so101-follower"),
    (["init", "so101-follower", "../evil"], 2, "not a plain name"),
])
def test_init_bad_input(args: list[str], code: int, words: str, xdg: Path) -> None:
    res = CliRunner().invoke(app, args)
    assert res.exit_code == code and words in res.output
    assert not xdg.exists() or not any(xdg.iterdir())


def test_config_by_name_finds_the_users_then_the_templates(xdg: Path) -> None:
    runner = CliRunner()
    assert runner.invoke(app, ["init", "planar-2link", "bench"]).exit_code == 0
    res = runner.invoke(app, ["--config", "bench", "--dry-run", "--json", "status"])
    assert res.exit_code == 0, res.output
    assert f"{xdg / 'bench.toml'} (from your config directory)" in res.output
    # a template by name works with no config/ folder around (a wheel install)
    res = runner.invoke(app, ["--config", "so101.toml", "--dry-run", "status"])
    assert res.exit_code == 0, res.output
    assert "(from the packaged templates)" in res.output
    res = runner.invoke(app, ["--config", "nosucharm", "status"])
    assert res.exit_code == 3 and "armctl init" in res.output


def test_calibrate_refuses_to_save_into_a_template(xdg: Path) -> None:
    before = (locate.DATA_DIR / "so101.toml").read_bytes()
    for config in ("so101", str(ROOT / "config" / "so101.toml")):
        res = CliRunner().invoke(app, ["--config", config, "calibrate", "--yes"], input="\n" * 5)
        assert res.exit_code == 7, res.output
        assert "packaged templates" in res.output and "armctl init so101-follower" in res.output
    assert (locate.DATA_DIR / "so101.toml").read_bytes() == before


def test_templates_are_package_data() -> None:
    """The wheel ships every template (pyproject's package-data covers data/*.toml)."""
    import tomllib

    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    patterns = data["tool"]["setuptools"]["package-data"]["armctl"]
    assert "data/*.toml" in patterns
    for t in locate.TEMPLATES.values():
        assert (locate.DATA_DIR / t.file).is_file()
