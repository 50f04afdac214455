"""teleop, record and replay through the CLI (dry runs on the simulated bus, in real time)."""

from __future__ import annotations

import csv
import itertools
import json
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from tests.support.teleop import demo_text

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()


def run(*args: str) -> Any:
    return runner.invoke(app, list(args))


def calibrated(tmp_path: Path, name: str = "arm.toml", extra: str = "") -> Path:
    p = tmp_path / name
    p.write_text(demo_text() + "\n" + extra)
    return p


def test_teleop_dry_run_runs_and_stops_by_itself() -> None:
    res = run("--json", "teleop", "--dry-run", "--seconds", "0.6")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout.strip().splitlines()[-1])
    assert data["cycles"] > 10 and data["rate_hz"] > 10
    assert data["latency_p99_ms"] >= data["latency_p50_ms"] > 0
    assert "SIMULATED" in res.stderr


def test_teleop_dry_run_threaded() -> None:
    res = run("--json", "teleop", "--dry-run", "--seconds", "0.6", "--threads")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout.strip().splitlines()[-1])
    assert data["cycles"] > 10 and data["leader_holds"] == 0


def test_teleop_dry_run_with_configs_and_hz(tmp_path: Path) -> None:
    lead = calibrated(tmp_path, "leader.toml")
    foll = calibrated(tmp_path, "follower.toml")
    res = run("--json", "teleop", "--leader", str(lead), "--follower", str(foll), "--dry-run",
              "--hz", "100", "--seconds", "0.6")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout.strip().splitlines()[-1])
    assert data["rate_hz"] <= 110


@pytest.mark.parametrize(
    ("args", "code", "words"),
    [
        (("teleop", "--leader", str(ROOT / "config/so101.toml"), "--follower",
          str(ROOT / "config/so101.toml"), "--dry-run", "--seconds", "1"), 7, "calibration"),
        (("teleop", "--leader", str(ROOT / "config/so101.toml")), 3, "--follower"),
        (("--port", "/dev/null", "teleop", "--dry-run"), 3, "--leader-port"),
    ],
)
def test_bad_teleop_commands_are_one_line(args: tuple[str, ...], code: int, words: str) -> None:
    res = run(*args)
    assert res.exit_code == code, res.output
    assert words in res.stderr and "Traceback" not in res.output
    assert res.stderr.strip().splitlines()[-1].startswith("armctl: error:")


BAD_VALUES = [
    ("teleop", "--dry-run", "--seconds", "-1"), ("teleop", "--dry-run", "--seconds", "0"),
    ("teleop", "--dry-run", "--seconds", "nan"), ("teleop", "--dry-run", "--hz", "0"),
    ("teleop", "--dry-run", "--hz", "-5"), ("teleop", "--dry-run", "--hz", "inf"),
    ("teleop", "--dry-run", "--leader-timeout-ms", "0"),
    ("record", "r.csv", "--dry-run", "--leader", "L", "--follower", "F", "--seconds", "0"),
    ("record", "r.csv", "--dry-run", "--hz", "0"),
    ("record", "no-such-dir/r.csv", "--dry-run", "--seconds", "1"),
    ("record", ".", "--dry-run", "--seconds", "1"),
    ("record", "r.csv", "--dry-run", "--leader-port", "/dev/null"),
    ("record", "r.csv", "--dry-run", "--threads"),
    ("replay", "take.csv", "--speed", "0"), ("replay", "take.csv", "--speed", "-1"),
    ("replay", "take.csv", "--speed", "nan"), ("replay", "take.csv", "--speed", "100"),
    ("replay", "take.csv", "--plot", "."), ("replay", "take.csv", "--plot", "no-such-dir/p.png"),
    ("export-lerobot", "take.csv", "out", "--fps", "0"),
]


@pytest.mark.parametrize("args", BAD_VALUES, ids=" ".join)
def test_a_value_out_of_its_domain_is_a_usage_error_before_any_bus(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, captured_buses: list[Any],
    args: tuple[str, ...],
) -> None:
    # the README's exit code for a value out of its domain (2), one line, and no arm opened:
    # nothing on the bus, no torque switched off, no file left
    monkeypatch.chdir(tmp_path)
    cfg = calibrated(tmp_path)
    (tmp_path / "take.csv").write_text("t_s,elbow_flex_deg\n0,1\n0.1,2\n")
    res = run("--config", str(cfg), *args)
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    lines = [ln for ln in res.stderr.strip().splitlines() if "SIMULATED" not in ln]
    assert len(lines) == 1 and lines[0].startswith("armctl: error:"), res.stderr
    assert captured_buses == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.toml", "take.csv"]


def test_replay_of_another_arms_recording_is_refused_before_any_bus(
    tmp_path: Path, captured_buses: list[Any]
) -> None:
    cfg = calibrated(tmp_path)
    take = tmp_path / "planar.csv"
    take.write_text("t_s,shoulder_deg,elbow_deg\n0,1,2\n0.1,2,3\n")
    res = run("--config", str(cfg), "replay", str(take))
    assert res.exit_code == 3, res.output
    assert res.stderr.count("\n") == 1 and "shoulder_pan" in res.stderr
    assert "its joints are: shoulder, elbow" in res.stderr
    assert captured_buses == []


def test_hand_guided_recording_of_an_uncalibrated_arm_is_refused_before_any_bus(
    tmp_path: Path, captured_buses: list[Any]
) -> None:
    bad = tmp_path / "arm.toml"
    bad.write_text(demo_text().replace('backend = "sim"', 'backend = "feetech"').replace(
        "kind = ", "needs_calibration = true\nkind = ", 1))
    take = tmp_path / "take.csv"
    res = run("--config", str(bad), "--port", "/dev/null", "record", str(take), "--seconds", "1")
    assert res.exit_code == 7, res.output
    assert res.stderr.strip().splitlines()[-1].startswith("armctl: error:")
    assert "not calibrated" in res.stderr and "calibrate" in res.stderr
    assert captured_buses == [] and not take.exists()


def test_uncalibrated_follower_is_refused_before_any_port(tmp_path: Path) -> None:
    lead = calibrated(tmp_path, "leader.toml")
    bad = tmp_path / "follower.toml"
    bad.write_text(demo_text().replace("kind = ", "needs_calibration = true\nkind = ", 1))
    res = run("teleop", "--leader", str(lead), "--follower", str(bad), "--seconds", "1")
    assert res.exit_code == 7
    assert "follower" in res.stderr and "calibrate" in res.stderr


def test_record_during_teleop_then_replay(tmp_path: Path) -> None:
    lead = calibrated(tmp_path, "leader.toml")
    foll = calibrated(tmp_path, "follower.toml")
    take = tmp_path / "take.csv"
    res = run("record", str(take), "--leader", str(lead), "--follower", str(foll), "--dry-run",
              "--seconds", "1.0")
    assert res.exit_code == 0, res.output
    rows = list(csv.reader(take.open()))
    assert rows[0][0] == "t_s" and "elbow_flex_deg" in rows[0]
    assert "leader_elbow_flex_deg" in rows[0]
    assert len(rows) > 10
    # the README's 30 rows a second (the follower's read-back rate)
    gaps = sorted(float(b[0]) - float(a[0]) for a, b in itertools.pairwise(rows[1:]))
    assert 1 / 36 < gaps[len(gaps) // 2] < 1 / 26
    res = run("--config", str(foll), "--dry-run", "--json", "replay", str(take), "--speed", "2")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout.strip().splitlines()[-1])
    assert data["arrived"] is True and data["samples"] == len(rows) - 1


def test_record_by_hand_then_replay_with_plot(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib", reason="pip install -e '.[plot]'")
    cfg = calibrated(tmp_path)
    take = tmp_path / "hand.csv"
    res = run("--config", str(cfg), "--dry-run", "record", str(take), "--seconds", "0.5",
              "--hz", "40")
    assert res.exit_code == 0, res.output
    rows = list(csv.reader(take.open()))
    assert rows[0] == ["t_s", "shoulder_pan_deg", "shoulder_lift_deg", "elbow_flex_deg",
                       "wrist_flex_deg", "wrist_roll_deg", "gripper_deg"]
    assert 10 <= len(rows) - 1 <= 25
    png = tmp_path / "replay.png"
    res = run("--config", str(cfg), "--dry-run", "replay", str(take), "--plot", str(png))
    assert res.exit_code == 0, res.output
    assert png.stat().st_size > 1000 and "arrived" in res.stdout


def test_replay_of_a_bad_sample_refuses_naming_it(tmp_path: Path) -> None:
    cfg = calibrated(tmp_path)
    take = tmp_path / "bad.csv"
    cols = "shoulder_pan_deg,shoulder_lift_deg,elbow_flex_deg,wrist_flex_deg,wrist_roll_deg"
    take.write_text(f"t_s,{cols},gripper_deg\n0,0,0,0,0,0,10\n0.02,0,0,130,0,0,10\n")
    res = run("--config", str(cfg), "--dry-run", "replay", str(take))
    assert res.exit_code == 4, res.output
    assert "sample 2" in res.stderr and "elbow_flex" in res.stderr


def test_status_line_shows_rate_latency_and_held_joints(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from armctl.cli.pairs import StatusLine as _StatusLine

    monkeypatch.setenv("COLUMNS", "160")
    from armctl.arm.follow import Held
    from armctl.teleop.loop import Status

    line = _StatusLine()
    line.tty = True
    held = [Held("elbow_flex", 96.0, 110.3, "above its max 97.0 deg less the 1.0 deg margin")]
    line(Status(10, 812.0, 0.41, 1.37, held))
    line(Status(20, 0.0, 0.41, 1.37, [], leader_silent_ms=180.0))
    monkeypatch.setenv("COLUMNS", "60")  # narrow: the held joint stays, the latency is cut
    line(Status(10, 812.0, 0.41, 1.37, held))
    line.end()
    err = capsys.readouterr().err
    first, second, narrow = err.strip("\n").split("\r")[1:]
    assert narrow.startswith("teleop   812 Hz | elbow_flex held at 96.0") and len(narrow) < 60
    assert "812 Hz" in first and "p50 0.41 ms" in first and "p99 1.37 ms" in first
    assert "elbow_flex held at 96.0 deg (max edge; leader 110.3)" in first
    assert "HOLDING: leader silent 180 ms" in second


def scripted_hand_that(after: int, then: Any, captured: list[Any]) -> type:
    """The dry run's scripted hand, which ``then(follower_wire)`` after that many leader reads
    (inside the teleop loop, where a Ctrl-C or a fault lands). The follower's wire keeps its
    trace (a dry run switches it off), so the test reads its goals."""
    from armctl.teleop.hand import ScriptedHand

    class Hand(ScriptedHand):
        calls = 0

        def __call__(self, t: float) -> None:
            super().__call__(t)
            follower = captured[1].sim  # the leader's bus is made first, then the follower's
            Hand.calls += 1
            if Hand.calls == 1:
                follower.record_trace = True
            if Hand.calls == after:
                then(follower)

    return Hand


def test_ctrl_c_in_a_recorded_teleop_leaves_the_follower_holding_and_saves(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, captured_buses: list[Any]
) -> None:
    import armctl.teleop.loop

    seen: dict[str, int] = {}

    def ctrl_c(wire: Any) -> None:
        seen["goals"] = len(wire.goal_writes())
        raise KeyboardInterrupt

    monkeypatch.setattr(armctl.teleop.loop, "ScriptedHand",
                        scripted_hand_that(400, ctrl_c, captured_buses))
    lead = calibrated(tmp_path, "leader.toml")
    foll = calibrated(tmp_path, "follower.toml")
    take = tmp_path / "take.csv"
    res = run("record", str(take), "--leader", str(lead), "--follower", str(foll), "--dry-run",
              "--hz", "200")
    assert res.exit_code == 130, res.output
    assert "teleop:" in res.stdout and "recording:" in res.stdout  # the summary, then 130
    assert res.stderr.strip().splitlines()[-1].startswith("armctl: error: interrupted")
    wire = captured_buses[1].sim
    goals = wire.goal_writes()
    assert seen["goals"] > 50 and len(goals) == seen["goals"]  # nothing written after Ctrl-C
    last = goals[-1][1]
    for sid, tick in last.items():  # holding its last goal: torque on, there
        servo = wire.servo(sid)
        assert servo.get("torque_enable") == 1 and servo.get("goal_position") == tick
    rows = list(csv.reader(take.open()))
    assert rows[0][0] == "t_s" and len(rows) > 5  # saved, Ctrl-C included
    assert sorted(p.name for p in tmp_path.iterdir()) == ["follower.toml", "leader.toml",
                                                         "take.csv"]


def test_a_follower_fault_stops_teleop_naming_the_servo(
    monkeypatch: pytest.MonkeyPatch, captured_buses: list[Any]
) -> None:
    import armctl.teleop.loop

    monkeypatch.setattr(armctl.teleop.loop, "ScriptedHand", scripted_hand_that(
        200, lambda wire: wire.faults.mute(3), captured_buses))
    res = run("teleop", "--dry-run", "--seconds", "5")
    assert res.exit_code == 6, res.output
    err = [ln for ln in res.stderr.splitlines() if ln.startswith("armctl: error:")]
    assert len(err) == 1 and "servo 3" in err[0] and "elbow_flex" in err[0], res.stderr
    assert "Traceback" not in res.output


def test_sigterm_ends_a_recorded_teleop_with_130_and_the_file_saved(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys
    import time

    lead = calibrated(tmp_path, "leader.toml")
    foll = calibrated(tmp_path, "follower.toml")
    take = tmp_path / "take.csv"
    proc = subprocess.Popen([sys.executable, "-m", "armctl", "record", str(take), "--leader",
                             str(lead), "--follower", str(foll), "--dry-run"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path)
    import threading

    lines: list[str] = []
    started = threading.Event()

    def read_stderr() -> None:
        assert proc.stderr is not None
        for ln in proc.stderr:
            lines.append(ln)
            if ln.startswith("teleop: leader torque off"):
                started.set()

    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    try:
        assert started.wait(60), "".join(lines)  # however loaded the machine: in the session
        time.sleep(1.5)  # the approach, then some following
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)
        assert proc.stdout is not None
        out = proc.stdout.read()  # a few lines: never enough to fill the pipe meanwhile
        reader.join(5)
        err = "".join(lines)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err.strip().splitlines()[-1]
    assert "teleop:" in out and "recording:" in out  # the summary
    rows = list(csv.reader(take.open()))
    assert rows[0][0] == "t_s" and "leader_elbow_flex_deg" in rows[0] and len(rows) > 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["follower.toml", "leader.toml",
                                                         "take.csv"]


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (None, "recording not found"),
        ("garbage\x00,,\n1,2\n", "a binary file, not UTF-8 text"),
        ("garbage,,\n1,2\n", "first column must be 't_s'"),
        ("t_s,elbow_flex_deg\n0,abc\n", "sample 1 has a value that is not a number"),
        ("t_s,elbow_flex_deg\n0,1\n0,2\n", "is not later than the one before"),
        ("", "empty"),
        ("t_s,shoulder_pan_deg,shoulder_lift_deg,elbow_flex_deg,wrist_flex_deg,wrist_roll_deg,"
         "gripper_deg\n0,1,2,3,4,5,6\n", "one sample"),
    ],
    ids=["missing", "binary", "garbage", "not-a-number", "time-backwards", "empty", "one-sample"],
)
def test_a_bad_recording_is_one_line_exit_3_before_any_bus(
    tmp_path: Path, captured_buses: list[Any], text: str | None, words: str
) -> None:
    cfg = calibrated(tmp_path)
    take = tmp_path / "take.csv"
    if text is not None:
        take.write_text(text)
    res = run("--config", str(cfg), "replay", str(take), "--speed", "0.5")
    assert res.exit_code == 3, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("armctl: error:") and words in lines[0]
    assert str(take) in lines[0] and "Traceback" not in res.output
    assert captured_buses == []


def test_hand_guided_recording_of_an_uncalibrated_arm_passes_in_a_dry_run(
    tmp_path: Path,
) -> None:
    bad = tmp_path / "arm.toml"
    bad.write_text(demo_text().replace("kind = ", "needs_calibration = true\nkind = ", 1))
    take = tmp_path / "take.csv"
    res = run("--config", str(bad), "--dry-run", "record", str(take), "--seconds", "0.3")
    assert res.exit_code == 0, res.output
    assert len(list(csv.reader(take.open()))) > 3


def hardware(tmp_path: Path, name: str) -> Path:
    """A calibrated SO-101 config for real servos (no port in it)."""
    p = tmp_path / name
    p.write_text(demo_text().replace('backend = "sim"', 'backend = "feetech"'))
    return p


@pytest.mark.parametrize("given", ["none", "leader", "both-missing"])
def test_a_port_problem_names_the_arm_and_its_option(
    tmp_path: Path, captured_buses: list[Any], given: str
) -> None:
    lead, foll = hardware(tmp_path, "leader.toml"), hardware(tmp_path, "follower.toml")
    args = ["teleop", "--leader", str(lead), "--follower", str(foll), "--seconds", "1"]
    if given == "leader":  # the follower has no port: refused before the leader's is opened
        args += ["--leader-port", str(tmp_path / "ttyLEADER")]
    if given == "both-missing":  # the leader's is opened first, and is not there
        args += ["--leader-port", str(tmp_path / "ttyL"), "--follower-port", str(tmp_path / "ttyF")]
    res = run(*args)
    assert res.exit_code == 6, res.output
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("armctl: error:"), res.stderr
    role = "follower" if given == "leader" else "leader"
    assert f"the {role} arm" in err[0] and f"--{role}-port" in err[0]
    assert "--port " not in err[0] and "Traceback" not in res.output
    if given != "both-missing":
        assert captured_buses == []  # refused before any port is opened


def test_a_follower_fault_keeps_the_recording_made_until_then(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, captured_buses: list[Any]
) -> None:
    import armctl.teleop.loop

    monkeypatch.setattr(armctl.teleop.loop, "ScriptedHand", scripted_hand_that(
        400, lambda wire: wire.faults.mute(3), captured_buses))
    lead = calibrated(tmp_path, "leader.toml")
    foll = calibrated(tmp_path, "follower.toml")
    take = tmp_path / "take.csv"
    res = run("record", str(take), "--leader", str(lead), "--follower", str(foll), "--dry-run",
              "--hz", "200")
    assert res.exit_code == 6, res.output
    assert res.stderr.strip().splitlines()[-1].startswith("armctl: error:")
    assert "servo 3" in res.stderr and "recording up to the fault is kept" in res.stderr
    rows = list(csv.reader(take.open()))
    assert rows[0][0] == "t_s" and len(rows) > 5  # a whole, shorter recording
    assert all(len(r) == len(rows[0]) for r in rows)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["follower.toml", "leader.toml",
                                                         "take.csv"]


def test_replay_shows_its_plan_before_the_first_goal(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # as every move: an interrupted replay has already said what it planned
    from armctl.arm.core import Arm

    cfg = calibrated(tmp_path)
    take = tmp_path / "take.csv"
    cols = "shoulder_pan_deg,shoulder_lift_deg,elbow_flex_deg,wrist_flex_deg,wrist_roll_deg"
    take.write_text(f"t_s,{cols},gripper_deg\n0,0,0,0,0,0,10\n0.5,10,0,0,0,0,10\n")
    real = Arm.execute
    calls = []

    def execute(self: Arm, plan: Any, *a: Any, **k: Any) -> Any:
        calls.append(plan.kind)
        if plan.kind == "replay":
            raise KeyboardInterrupt
        return real(self, plan, *a, **k)

    monkeypatch.setattr(Arm, "execute", execute)
    res = run("--config", str(cfg), "--dry-run", "replay", str(take))
    assert res.exit_code == 130, res.output
    assert calls[-1] == "replay" and "replay of" in res.stdout and "approach" in res.stdout


def test_an_existing_recording_is_not_overwritten_unless_asked(
    tmp_path: Path, captured_buses: list[Any]
) -> None:
    cfg = calibrated(tmp_path)
    take = tmp_path / "take.csv"
    take.write_text("t_s,a_deg\n0,1\n0.1,2\n")
    res = run("--config", str(cfg), "--dry-run", "record", str(take), "--seconds", "0.3")
    assert res.exit_code == 3, res.output
    assert "already exists" in res.stderr and "--overwrite" in res.stderr
    assert take.read_text() == "t_s,a_deg\n0,1\n0.1,2\n" and captured_buses == []
    res = run("--config", str(cfg), "--dry-run", "record", str(take), "--seconds", "0.3",
              "--overwrite")
    assert res.exit_code == 0, res.output
    assert next(csv.reader(take.open()))[1] == "shoulder_pan_deg"


def test_the_summary_tells_a_workspace_hold_from_a_range_edge(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from armctl.cli.app import State
    from armctl.cli.commands_teleop import _summary
    from armctl.teleop.loop import Summary

    _summary(State(), Summary(100, 1.0, 100.0, 0.4, 0.9, 0, {"elbow_flex": 30, "workspace": 5}))
    out = capsys.readouterr().out
    assert "held at a range edge: elbow_flex (30 cycles)" in out
    assert "held at the workspace edge (5 cycles)" in out and "workspace (5" not in out


def test_a_missing_follower_config_names_its_option(tmp_path: Path) -> None:
    lead = calibrated(tmp_path, "leader.toml")
    res = run("teleop", "--leader", str(lead), "--follower", str(tmp_path / "nope.toml"),
              "--dry-run", "--seconds", "1")
    assert res.exit_code == 3, res.output
    assert "not found" in res.stderr and "--follower" in res.stderr
    assert "--config" not in res.stderr


def test_ctrl_c_before_the_first_sample_leaves_no_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, captured_buses: list[Any]
) -> None:
    import armctl.teleop.loop

    def ctrl_c(wire: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(armctl.teleop.loop, "ScriptedHand", scripted_hand_that(1, ctrl_c,
                                                                         captured_buses))
    lead = calibrated(tmp_path, "leader.toml")
    foll = calibrated(tmp_path, "follower.toml")
    take = tmp_path / "take.csv"
    res = run("record", str(take), "--leader", str(lead), "--follower", str(foll), "--dry-run")
    assert res.exit_code == 130, res.output
    assert "no file written" in res.stdout and not take.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["follower.toml", "leader.toml"]
