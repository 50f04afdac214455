"""Fuzzing what a user types and what a user's files hold (hypothesis): for any input, armctl
ends cleanly, with a code from the README's exit-code table, no traceback, within a time bound.

The command line runs in this process (typer's CliRunner): a subprocess per example would be
far too slow. The loaders are fed mutated configs and arbitrary JSON; they either return a
valid object or raise their own error type, never anything else."""

from __future__ import annotations

import json
import math
import re
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armctl.calibration import lerobot
from armctl.config import loader as config
from armctl.errors import CalibrationError, ConfigError
from tests.support.robust import DEMO, EXIT_CODES, invoke

NUMBERS = ["0", "-0", "1", "-1", "5", "-80", "150", "0.001", "1e-300", "5e-324", "1e308",
           "-1e308", "1e309", "nan", "inf", "-inf", "¹", "²³", "١٢", "1_0", "0x10", "", " ",
           "99999999999999999999999", "3600", "1e6", "12.5.1", "--", "-", "%", "50%"]
NAMES = ["shoulder", "elbow", "wrist", "knee", "1", "2", "300", "¹", "", "shoulder=",
         "shoulder=10", "elbow=-20", "shoulder=¹", "=5", "elbow=nan", "shoulder=1e308"]
OPTIONS = ["--speed", "--duration", "--step", "--z", "--pitch", "--elbow", "--path",
           "--baudrate", "--protocol", "--ids", "--plot", "--json", "--dry-run"]
COMMANDS = ["move-to-xy", "jog", "move-joints", "gripper", "torque", "ik", "fk", "pose",
            "status", "scan", "home", "calibrate"]

token = st.one_of(st.sampled_from(NUMBERS), st.sampled_from(NAMES), st.sampled_from(OPTIONS),
                  st.sampled_from(["on", "off", "up", "down", "joint", "line", "open",
                                   "/nonexistent/x.png", "--check", "--ids=1-300"]),
                  st.text(max_size=6))


@settings(max_examples=80, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(command=st.sampled_from(COMMANDS), args=st.lists(token, max_size=5))
def test_any_command_line_ends_cleanly(command: str, args: list[str]) -> None:
    if command == "scan" and "--ids" not in args:
        args = [*args, "--ids", "1-3"]  # a full scan of 253 ids is slow, not interesting
    if command == "calibrate" and "--check" not in args:
        args = [*args, "--check"]  # the interactive flow would wait for a person
    t0 = time.monotonic()
    res = invoke(command, *args, timeout=60)
    out = res.stdout + res.stderr
    assert res.exception is None or isinstance(res.exception, SystemExit), \
        (command, args, repr(res.exception))
    assert "Traceback" not in out, (command, args, out)
    assert res.exit_code in EXIT_CODES, (command, args, res.exit_code, out)
    if res.exit_code not in (0, 2):  # 2 may still be click's own usage message
        errors = [ln for ln in res.stderr.splitlines() if ln.startswith("armctl: error: ")]
        assert len(errors) == 1, (command, args, res.stderr)
    assert time.monotonic() - t0 < 60


# ------------------------------------------------------------------------------- the loaders
LINES = DEMO.read_text(encoding="utf-8").splitlines()
KEY_LINES = [i for i, ln in enumerate(LINES) if re.match(r"^[a-z_]+ = ", ln)]

toml_value = st.recursive(
    st.one_of(st.integers(), st.floats(allow_nan=True, allow_infinity=True).map(
                  lambda f: "nan" if math.isnan(f) else ("inf" if f > 0 else "-inf")
                  if math.isinf(f) else repr(f)),
              st.integers(-(2**63), 2**63 - 1).map(str), st.text(max_size=8).map(json.dumps),
              st.sampled_from(["true", "false", "1e308", "-1e308", "5e-324", "1979-05-27",
                               "{}", "[]"])),
    lambda inner: st.one_of(st.lists(inner, max_size=3).map(
                                lambda v: f"[{', '.join(map(str, v))}]"),
                            st.lists(inner, max_size=2).map(
                                lambda v: "{" + ", ".join(f"k{i} = {x}" for i, x in
                                                          enumerate(v)) + "}")),
    max_leaves=6,
).map(str)


@settings(max_examples=300, deadline=None, derandomize=True, database=None)
@given(edits=st.lists(st.tuples(st.sampled_from(KEY_LINES), toml_value), min_size=1,
                      max_size=3),
       extra=st.sampled_from(["", "\n[bus.extra]\nx = 1", "\nmax_move_s = 0.5",
                              "\n[[joints]]\nname = 1"]))
def test_any_config_loads_or_is_a_config_error(edits: list[tuple[int, str]], extra: str) -> None:
    lines = list(LINES)
    for i, value in edits:
        key = lines[i].split(" = ", 1)[0]
        lines[i] = f"{key} = {value}"
    text = "\n".join(lines) + extra
    try:
        cfg = config.loads(text, path=Path("arm.toml"))
    except ConfigError as exc:
        assert "\n" not in str(exc), str(exc)
        return
    for v in (cfg.motion.tip_speed, cfg.motion.max_speed, cfg.motion.control_hz,
              *cfg.segments, *(j.min_rad for j in cfg.joints)):
        assert math.isfinite(v)


@settings(max_examples=150, deadline=None, derandomize=True, database=None)
@given(raw=st.binary(max_size=300))
def test_any_bytes_as_a_config_file(tmp_path_factory: pytest.TempPathFactory, raw: bytes) -> None:
    p = tmp_path_factory.mktemp("cfg") / "arm.toml"
    p.write_bytes(raw)
    try:
        config.load(p)
    except ConfigError as exc:
        assert "\n" not in str(exc)


json_value = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=6)),
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=10,
)
motor = st.fixed_dictionaries({f: st.one_of(st.integers(-5000, 5000), json_value)
                               for f in lerobot.FIELDS})


@settings(max_examples=300, deadline=None, derandomize=True, database=None)
@given(data=st.one_of(json_value, st.dictionaries(st.sampled_from(["shoulder", "elbow", "x"]),
                                                  st.one_of(motor, json_value), max_size=3)))
def test_any_lerobot_json_parses_or_is_a_calibration_error(data: Any) -> None:
    cfg = config.builtin_demo()
    try:
        results, _ = lerobot.to_results(cfg, lerobot.parse(data))
    except CalibrationError as exc:
        assert "\n" not in str(exc)
        return
    for r in results.values():
        assert 0 <= r.lo_ticks < r.hi_ticks <= 4095
