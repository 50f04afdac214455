"""The README's exit-code table, walked: every row is produced by running armctl, and every bad
value on the command line gets the code its row says (usage errors 2, target or joint 4, ...).

Each case runs the real CLI on the simulated bus (a fault, where one is needed, is switched on
the emulated wire; nothing is mocked) and checks the code and the one error line.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from armctl.cli.main import app
from tests.support.cli import sim_config

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()


def readme_table() -> dict[int, str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Exit codes", 1)[1].split("\n\n", 2)[1]
    rows = re.findall(r"^\| (\d+) \| (.+) \|$", section, flags=re.M)
    return {int(code): meaning for code, meaning in rows}


@pytest.fixture
def on_wire(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[Callable[[Any], None]]]:
    """Functions applied to the emulated wire of every bus the CLI builds."""
    import armctl.arm.connect as connect

    real = connect.make_bus
    hooks: list[Callable[[Any], None]] = []

    def make_bus(*args: Any, **kwargs: Any) -> Any:
        bus = real(*args, **kwargs)
        for hook in hooks:
            hook(bus.sim)
        return bus

    monkeypatch.setattr(connect, "make_bus", make_bus)
    yield hooks


def run(args: list[str], stdin: str | None = None) -> Any:
    return runner.invoke(app, args, input=stdin)


def error_lines(res: Any) -> list[str]:
    assert "Traceback" not in res.output, res.output
    return [ln for ln in res.stderr.splitlines() if ln.startswith("armctl: error:")]


def _interrupt_on_read(n: int) -> Callable[[Any], None]:
    """Ctrl-C while the SDK waits for the n-th reply (where a control loop spends its time)."""

    def inject(wire: Any) -> None:
        real = wire.read
        count = [0]

        def read(size: int = 1) -> bytes:
            count[0] += 1
            if count[0] == n:
                raise KeyboardInterrupt
            return bytes(real(size))

        wire.read = read

    return inject


def _elbow_stops_short(wire: Any) -> None:
    """The elbow's STS firmware stops at a position limit 20 degrees out: an obstruction."""
    wire.servos[2].set("max_position_limit", 2048 + 227)


def _disk_fills_up(wire: Any) -> None:
    """The disk full once the arm is open (the recording's header is written): a file size
    limit, as ``ulimit -f``; the test restores it after the command."""
    import resource

    resource.setrlimit(resource.RLIMIT_FSIZE,
                       (3000, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))


def _horn_slipped(wire: Any) -> None:
    wire.servos[2].turn_by_hand(2000)  # the elbow reads far outside its recorded range


# (row, arguments (CFG: a simulated planar 2-link, CFG3: a simulated STS 3-link), words the
#  error line must contain, wire hooks, stdin)
CASES: list[tuple[int, list[str], list[str], list[Callable[[Any], None]], str | None]] = [
    (0, ["fk", "30", "-45"], [], [], None),
    (0, ["--config", "CFG", "move-to-xy", "150", "80"], [], [], None),
    (1, ["--config", "CFG", "set-id", "1", "5"], [], [], "n\n"),  # declined at the prompt
    # 2: usage. Unknown choices, malformed values, wrong counts, unknown names, options
    (2, ["--config", "CFG", "move-to-xy", "150", "50", "--elbow", "sideways"], ["--elbow"], [],
     None),
    (2, ["--config", "CFG", "move-to-xy", "150", "50", "--path", "curvy"], ["--path"], [], None),
    (2, ["--config", "CFG", "move-to-xy", "150", "50", "--speed", "0"], ["--speed"], [], None),
    (2, ["--config", "CFG", "move-to-xy", "150", "50", "--duration", "-2"], ["--duration"], [],
     None),
    (2, ["--config", "CFG", "move-to-xy", "150", "50", "--z", "10"], ["--z"], [], None),
    (2, ["--config", "CFG", "ik", "150", "50", "--elbow", "sideways"], ["--elbow"], [], None),
    (2, ["--config", "CFG", "torque", "maybe"], ["on or off"], [], None),
    (2, ["--config", "CFG", "torque", "off", "wrist"], ["'wrist'"], [], None),
    (2, ["--config", "CFG3", "gripper", "half"], ["'half'"], [], None),
    (2, ["--config", "CFG3", "gripper", "150"], ["0..100"], [], None),
    (2, ["--config", "CFG", "gripper", "open"], ["no gripper"], [], None),
    (2, ["--config", "CFG", "move-joints", "shoulder"], ["JOINT=DEGREES"], [], None),
    (2, ["--config", "CFG", "move-joints", "shoulder=abc"], ["JOINT=DEGREES"], [], None),
    (2, ["--config", "CFG", "move-joints", "shoulder=3", "shoulder=4"], ["twice"], [], None),
    (2, ["--config", "CFG", "move-joints", "knee=10"], ["'knee'"], [], None),
    (2, ["--config", "CFG", "jog", "knee", "10"], ["'knee'", "shoulder, elbow"], [], None),
    (2, ["--config", "CFG", "jog", "elbow", "--step", "100"], ["--step"], [], None),
    (2, ["--config", "CFG", "fk", "1", "2", "3"], ["2 kinematic joints", "got 3"], [], None),
    (2, ["--config", "CFG", "calibrate", "--check", "--joint", "knee"], ["'knee'"], [], None),
    (2, ["--config", "CFG", "scan", "--ids", "x"], ["--ids"], [], None),
    (2, ["--config", "CFG", "set-id", "1", "300", "--yes"], ["300"], [], None),
    (2, ["--config", "CFG", "set-baud", "1", "12345", "--yes"], ["12345"], [], None),
    (2, ["scan", "--backend", "can", "--port", "/dev/null"], ["--backend"], [], None),
    (2, ["--config", "CFG", "home", "--plot", "/nonexistent-dir/plan.png"], ["--plot"], [],
     None),
    (2, ["move-to-xy", "150"], ["missing argument"], [], None),
    (2, ["move-to-xy", "150", "80", "--dry-rn"], ["did you mean --dry-run"], [], None),
    (2, ["no-such-command"], ["no such command"], [], None),
    # 3: bad config
    (3, ["--config", "BROKEN", "pose"], ["BROKEN", "geometry.segment_mm"], [], None),
    (3, ["--config", "MISSING", "pose"], ["not found"], [], None),
    # 4: target out of reach, joint out of range
    (4, ["--config", "CFG", "move-to-xy", "500", "0"], ["reach"], [], None),
    (4, ["--config", "CFG", "ik", "500", "0"], ["reach"], [], None),
    (4, ["--config", "CFG", "jog", "elbow", "500"], ["elbow", "range"], [], None),
    (4, ["--config", "CFG", "move-joints", "elbow=200"], ["elbow", "range"], [], None),
    (4, ["--config", "CFG", "fk", "500", "0"], ["shoulder", "range"], [], None),
    # 5: a move that did not complete as planned
    (5, ["--config", "CFG3", "jog", "elbow", "40"], ["did not arrive"], [_elbow_stops_short],
     None),
    # 6: the servo bus
    (6, ["--config", "REAL", "move-to-xy", "150", "50"], ["no serial port"], [], None),
    (6, ["--config", "REAL", "--port", "/dev/armctl-no-such-tty", "home"], ["no-such-tty"], [],
     None),
    (6, ["--config", "CFG", "home"], ["servo id 1"], [lambda w: w.faults.mute(1)], None),
    # 7: calibration
    (7, ["--config", "CFG", "calibrate", "--check"], ["do not match"], [_horn_slipped], None),
    # 8: a file could not be written
    (8, ["--config", "CFG", "record", "TAKE", "--seconds", "30", "--hz", "200"],
     ["File too large", "TAKE"], [_disk_fills_up], None),
    # 130: Ctrl-C
    (130, ["--config", "CFG", "move-to-xy", "150", "50"], ["interrupted"],
     [_interrupt_on_read(150)], None),
]


def _ids(case: Any) -> str:
    return f"{case[0]}: {' '.join(case[1])}"


def test_every_row_of_the_readme_table_has_a_case() -> None:
    table = readme_table()
    assert set(table) == {0, 1, 2, 3, 4, 5, 6, 7, 8, 130}, table
    assert {c[0] for c in CASES} == set(table)


@pytest.mark.parametrize("case", CASES, ids=[_ids(c) for c in CASES])
def test_exit_code_matches_the_table(case: Any, tmp_path: Path,
                                     on_wire: list[Callable[[Any], None]]) -> None:
    code, args, words, hooks, stdin = case
    broken = tmp_path / "broken.toml"
    broken.write_text((ROOT / "config" / "planar-2link.toml").read_text(encoding="utf-8")
                      .replace("[geometry]", "[geometry]\nsegment_mm = [1, 2]", 1),
                      encoding="utf-8")
    subst = {"CFG": str(sim_config(tmp_path)), "CFG3": str(sim_config(tmp_path, "planar-3link")),
             "REAL": str(ROOT / "config" / "planar-2link.toml"), "BROKEN": str(broken),
             "MISSING": str(tmp_path / "missing.toml"), "TAKE": str(tmp_path / "take.csv")}
    args = [subst.get(a, a) for a in args]
    words = [subst.get(w, w) for w in words]
    on_wire.extend(hooks)
    import resource

    fsize = resource.getrlimit(resource.RLIMIT_FSIZE)  # a hook may fill the disk
    try:
        res = run(args, stdin)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, fsize)
    assert res.exit_code == code, (res.stdout, res.stderr)
    lines = error_lines(res)
    if code == 0 or code == 1:
        assert lines == [], res.stderr
        return
    assert len(lines) == 1, res.stderr
    for w in words:
        assert w in lines[0], lines[0]


def test_json_error_object_carries_the_code_of_its_row(tmp_path: Path) -> None:
    import json

    res = run(["--json", "--config", str(sim_config(tmp_path)), "jog", "knee", "10"])
    assert res.exit_code == 2
    assert json.loads(res.stdout) == {
        "error": "no joint named 'knee'; joints are: shoulder, elbow", "exit_code": 2}
