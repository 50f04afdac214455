"""The library speaks its own words; the CLI adds its own: a module outside ``armctl/cli`` does not
raise a message naming a command-line option (``--hz``), and the calibration gate has one home.

Read from the source (the AST), like the other architecture rules. A library error names what is
wrong and what to do in the library's terms (a parameter, a config key); the CLI checks its
options first with the same ``armctl.bounds`` and says ``--hz`` itself, or spells a parameter the
error carries (``ArmError.params``: ``episode_s`` -> ``--episode-s``) or a switch it names
(``CalibrationError.override`` -> ``--allow-uncalibrated``) as its option.

What this reads: the string literals (f-string parts included) inside each ``raise X(...)``
and each error class's ``default_hint`` outside ``armctl/cli``. Text built elsewhere and passed
in by a variable is not seen; the test is a floor, not a proof. The allow-list below says why
each remaining case stays; it may only shrink (an entry that no longer occurs fails, so it is
dropped when fixed).
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterator

from tests.architecture.imports import modules, room

OPTION = re.compile(r"(?<![\w-])--[a-z][a-z0-9]*(?:-[a-z0-9]+)*")

# module -> options its raises may still name, and why. Each is a hint naming a whole armctl
# command line to run; a library parameter is said by its name and carried on the error
# (``ArmError.params``), the CLI spelling it as its option (``armctl.cli.app.in_cli_words``).
_HINT = ("a hint naming the command to run (what to do is an armctl command line); not an "
         "option of the library call that raised")
ALLOWED: dict[str, dict[str, str]] = {
    "armctl.calibration.flow": {"--check": _HINT, "--import-lerobot": _HINT,
                                "--zero-only": _HINT},
    "armctl.bus.sim.hand_remote": {"--hand": _HINT},
    "armctl.config.loader": {"--config": _HINT},
    "armctl.doctor.find_port": {"--unplug": _HINT, "--timeout": _HINT},
    "armctl.doctor.servo_setup": {"--all-baudrates": _HINT},
    "armctl.errors": {"--all-baudrates": _HINT},  # BusTimeoutError: armctl scan --all-baudrates
    "armctl.fileio": {"--output": _HINT},
    "armctl.record.camera": {"--upgrade": _HINT},
    "armctl.record.lerobot": {"--config": _HINT},
    "armctl.view.row": {"--name": _HINT},
}
#: the rooms whose raises must name no option at all, whatever ALLOWED says
STRICT_ROOMS = {"teleop"}


def _strings(node: ast.AST) -> Iterator[str]:
    for sub in ast.walk(node):
        if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
            yield sub.value


def options_raised() -> dict[str, dict[str, int]]:
    """module -> option -> first line where a ``raise`` outside ``armctl/cli`` names it."""
    found: dict[str, dict[str, int]] = {}
    for name, path in modules().items():
        if room(name) in ("cli", "__main__"):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            said: ast.AST | None = None
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call):
                said = node.exc
            elif isinstance(node, ast.Assign) and any(  # an error class's default hint
                    isinstance(t, ast.Name) and t.id == "default_hint" for t in node.targets):
                said = node.value
            if said is not None:
                for text in _strings(said):
                    for opt in OPTION.findall(text):
                        found.setdefault(name, {}).setdefault(opt, node.lineno)
    return found


def test_the_library_raises_no_command_line_option() -> None:
    found = options_raised()
    bad = [f"{mod}:{line} raises a message naming {opt}"
           for mod, opts in sorted(found.items()) for opt, line in sorted(opts.items())
           if opt not in ALLOWED.get(mod, {}) or room(mod) in STRICT_ROOMS]
    assert not bad, ("say it in the library's words (the CLI names its option):\n"
                     + "\n".join(bad))
    stale = [f"{mod}: {opt}" for mod, opts in ALLOWED.items() for opt in opts
             if opt not in found.get(mod, {})]
    assert not stale, "fixed: drop from ALLOWED:\n" + "\n".join(stale)


def _params(call: ast.Call) -> list[str]:
    """The names a raise's ``param=`` gives (a string, or a tuple of them)."""
    for kw in call.keywords:
        if kw.arg == "param":
            items = kw.value.elts if isinstance(kw.value, (ast.Tuple, ast.List)) else [kw.value]
            return [i.value for i in items
                    if isinstance(i, ast.Constant) and isinstance(i.value, str)]
    return []


def test_a_raise_names_the_parameters_it_carries() -> None:
    """``param="episode_s"`` is what the CLI spells as ``--episode-s``: the raise's text says
    ``episode_s`` where the option belongs, or the CLI would have nothing to spell (and the
    library's reader no name to look for)."""
    bad, seen = [], 0
    for name, path in modules().items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call):
                text = " ".join(_strings(node.exc))
                for p in _params(node.exc):
                    seen += 1
                    if not re.search(rf"(?<![\w./-]){re.escape(p)}(?![\w/-]|\.\w)", text):
                        bad.append(f"{name}:{node.lineno} carries {p!r} but does not say it")
    assert seen >= 30, "the library no longer carries its parameters on its errors?"
    assert not bad, "\n".join(bad)


def test_the_check_sees_a_raise_naming_an_option() -> None:
    """The detector itself: an option in an f-string of a raise is found, a negative number and
    a word with dashes are not."""
    tree = ast.parse('raise ValueError(f"--hz must be a rate, not {hz}", hint="-5 or a-b")')
    raise_node = next(n for n in ast.walk(tree) if isinstance(n, ast.Raise))
    assert raise_node.exc is not None
    assert [o for t in _strings(raise_node.exc) for o in OPTION.findall(t)] == ["--hz"]


# --------------------------------------------------------------------- the calibration gate

GATE = "armctl.calibration.gate"
#: modules that may read ``.needs_calibration`` besides the gate, and why
READS_ALLOWED = {
    "armctl.remote.report": "reports the flag to remote clients (the served arm's info); it "
                            "refuses nothing (remote/ is another helper's in this wave)",
}


def _reads_needs_calibration(tree: ast.AST) -> list[int]:
    return [n.lineno for n in ast.walk(tree)
            if isinstance(n, ast.Attribute) and n.attr == "needs_calibration"
            and isinstance(n.ctx, ast.Load)]


def test_only_the_gate_reads_needs_calibration() -> None:
    """Every refusal of an uncalibrated arm, and every report of one, asks the gate
    (``require_calibrated``, ``needs_calibrating``): one wording, one exit code, one answer to
    "which command calibrates it"."""
    reads = {}
    for name, path in modules().items():
        lines = _reads_needs_calibration(ast.parse(path.read_text(encoding="utf-8")))
        if lines:
            reads[name] = lines
    assert GATE in reads, "the gate itself no longer reads the flag: is it still the gate?"
    bad = {m: ls for m, ls in reads.items() if m != GATE and m not in READS_ALLOWED}
    assert not bad, ("read armctl.calibration.gate instead of .needs_calibration: "
                     + ", ".join(f"{m}:{ls[0]}" for m, ls in sorted(bad.items())))
    assert set(READS_ALLOWED) <= set(reads), "fixed: drop from READS_ALLOWED"


#: modules that may still word a refusal of an uncalibrated arm themselves, and why
SAYS_ALLOWED = {
    "armctl.remote.teleop": "a served leader's flag comes over the network (its info), not from "
                            "a config the gate can read (remote/ is another helper's in this "
                            "wave)",
}


def test_only_the_gate_says_not_calibrated() -> None:
    """The gate's refusal, in words: no other module raises "not calibrated" itself."""
    bad = []
    for name, path in modules().items():
        if name == GATE or name in SAYS_ALLOWED:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call) and any(
                    "not calibrated" in t.lower() or "needing calibration" in t.lower()
                    for t in _strings(node.exc)):
                bad.append(f"{name}:{node.lineno}")
    assert not bad, "refuse through armctl.calibration.gate.require_calibrated: " + ", ".join(bad)
