"""The built-in demo arm remembers its pose between runs (a small state file in the user's state
directory, written atomically), so ``move-to-xy 150 80`` then ``pose`` shows where it went."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from armctl.arm import demo_state as demo_state
from armctl.cli.main import app

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()


def tip(*args: str) -> list[float]:
    res = runner.invoke(app, ["--json", *args])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout.strip().splitlines()[-1])
    return data.get("final_tip_mm") or data["tip_mm"]


def near(a: list[float], b: list[float], tol: float = 1.0) -> bool:
    return all(abs(x - y) < tol for x, y in zip(a, b, strict=True))


def test_pose_after_a_move_shows_where_the_arm_went(_demo_arm_state: Path) -> None:
    assert near(tip("pose"), [220.0, 0.0])  # a fresh demo arm: straight along +x (its rest)
    assert near(tip("move-to-xy", "150", "80"), [150.0, 80.0])
    assert near(tip("pose"), [150.0, 80.0])
    # the next move starts from there too: a jog of the elbow turns it from 79 degrees
    res = runner.invoke(app, ["--json", "jog", "elbow", "-10"])
    data = json.loads(res.stdout.strip().splitlines()[-1])
    assert data["joints"]["elbow"]["start_deg"] == pytest.approx(79.2, abs=0.3)
    assert data["final_deg"]["elbow"] == pytest.approx(69.2, abs=0.5)
    saved = json.loads((_demo_arm_state / "demo-arm.json").read_text())
    assert saved["arm"] == "demo (simulated planar 2-link)"
    assert set(saved["joints"]) == {"shoulder", "elbow"}
    assert [p.name for p in _demo_arm_state.iterdir()] == ["demo-arm.json"]  # no temp file left


def test_home_brings_it_back_to_rest() -> None:
    tip("move-to-xy", "150", "80")
    tip("home")
    assert near(tip("pose"), [220.0, 0.0])


def test_a_dry_run_changes_nothing(_demo_arm_state: Path) -> None:
    tip("move-to-xy", "150", "80")
    before = (_demo_arm_state / "demo-arm.json").read_bytes()
    assert near(tip("--dry-run", "move-to-xy", "100", "-80"), [100.0, -80.0])
    assert (_demo_arm_state / "demo-arm.json").read_bytes() == before
    assert near(tip("pose"), [150.0, 80.0])
    # and the dry run says where it started: where the last run left the arm
    res = runner.invoke(app, ["--dry-run", "jog", "elbow", "5"])
    assert res.exit_code == 0, res.output
    assert "dry run: the demo arm starts where the last run left it: shoulder -7.3, elbow " \
        "79.2 deg" in res.stderr


def test_a_configs_simulated_arm_does_not_use_it(tmp_path: Path) -> None:
    tip("move-to-xy", "150", "80")
    text = (ROOT / "config" / "planar-2link.toml").read_text(encoding="utf-8")
    cfg = tmp_path / "sim.toml"
    cfg.write_text(text.replace('backend = "dynamixel"', 'backend = "sim"\nfamily = "dynamixel"'))
    assert near(tip("--config", str(cfg), "pose"), [220.0, 0.0])


def test_across_real_processes(tmp_path: Path) -> None:
    env = dict(os.environ, ARMCTL_STATE_DIR=str(tmp_path / "state"))
    run: Any = lambda *a: subprocess.run(  # noqa: E731
        [sys.executable, "-m", "armctl.cli.main", "--json", *a], capture_output=True, text=True,
        timeout=120, env=env)
    assert run("move-to-xy", "150", "80").returncode == 0
    out = run("pose")
    assert out.returncode == 0, out.stderr
    assert near(json.loads(out.stdout)["tip_mm"], [150.0, 80.0])


BAD = [
    "not json {",
    "[]",
    json.dumps({"arm": "some other arm", "joints": {"shoulder": {"id": 1, "ticks": 1965},
                                                    "elbow": {"id": 2, "ticks": 2949}}}),
    json.dumps({"arm": "demo (simulated planar 2-link)",
                "joints": {"shoulder": {"id": 1, "ticks": 1965}}}),  # a joint missing
    json.dumps({"arm": "demo (simulated planar 2-link)",
                "joints": {"shoulder": {"id": 1, "ticks": 99999},
                           "elbow": {"id": 2, "ticks": 2949}}}),  # outside the encoder
    json.dumps({"arm": "demo (simulated planar 2-link)",
                "joints": {"shoulder": {"id": 1, "ticks": 2048 + 1500},
                           "elbow": {"id": 2, "ticks": 2949}}}),  # 132 deg: outside its range
    json.dumps({"arm": "demo (simulated planar 2-link)",
                "joints": {"shoulder": {"id": 1, "ticks": True},
                           "elbow": {"id": 2, "ticks": 2949.5}}}),
    json.dumps({"arm": "demo (simulated planar 2-link)",
                "joints": {"shoulder": {"id": 7, "ticks": 1965},
                           "elbow": {"id": 2, "ticks": 2949}}}),  # wrong servo id
]


@pytest.mark.parametrize("content", BAD)
def test_a_bad_state_file_is_ignored_and_the_arm_starts_at_rest(
        _demo_arm_state: Path, content: str, caplog: pytest.LogCaptureFixture) -> None:
    (_demo_arm_state / "demo-arm.json").write_text(content)
    assert near(tip("pose"), [220.0, 0.0])
    assert "ignoring the demo arm's saved pose" in caplog.text
    # and the next move writes a good one over it
    tip("move-to-xy", "150", "80")
    assert near(tip("pose"), [150.0, 80.0])


def test_an_unwritable_state_dir_is_a_warning_not_a_failure(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        caplog: pytest.LogCaptureFixture) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("ARMCTL_STATE_DIR", str(blocker / "state"))  # under a file: cannot exist
    assert near(tip("move-to-xy", "150", "80"), [150.0, 80.0])
    assert "could not save the demo arm's pose" in caplog.text


def test_where_the_state_lives(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("ARMCTL_STATE_DIR")
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "xdg"))
    assert demo_state.state_file() == tmp_path / "xdg" / "armctl" / "demo-arm.json"
    monkeypatch.delenv("XDG_STATE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert demo_state.state_file() == tmp_path / "home" / ".local" / "state" / "armctl" / \
        "demo-arm.json"
