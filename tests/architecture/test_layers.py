"""The layers, enforced: who may import whom (the same table docs/architecture.md shows), and no
import circles between modules, at run time or under ``TYPE_CHECKING``.

Dependencies point one way, from the edge to the core. A new room, or a new edge between rooms,
is a design decision: it is made here, in this table, and explained on the architecture page."""

from __future__ import annotations

from collections import defaultdict

from tests.architecture.imports import all_imports, modules, room

LEAVES = {"errors", "bounds", "clock", "numfmt", "interrupts", "fileio", "telemetry"}
_CORE = LEAVES | {"choices", "kinematics"}
# room -> the rooms it may import (besides itself)
MAY_IMPORT: dict[str, set[str]] = {
    "errors": set(),
    **{leaf: {"errors"} for leaf in LEAVES - {"errors"}},
    "kinematics": {"errors"},
    "choices": {"errors", "kinematics"},
    "bus": LEAVES,
    "plan": _CORE | {"bus"},
    "config": _CORE | {"bus", "plan"},
    "physics": _CORE | {"bus", "plan", "config"},
    "calibration": _CORE | {"bus", "plan", "config"},
    "arm": _CORE | {"bus", "plan", "config", "physics", "calibration"},
    "doctor": _CORE | {"bus", "plan", "config", "calibration", "arm"},
    # calibration: teleop refuses an uncalibrated arm through the one gate (calibration.gate)
    "teleop": _CORE | {"bus", "plan", "config", "calibration", "arm"},
    # physics: the simulated camera renders the MuJoCo world of the arm it records
    "record": _CORE | {"bus", "plan", "config", "calibration", "physics", "arm"},
    "remote": _CORE | {"bus", "plan", "config", "physics", "calibration", "arm", "teleop"},
    "view": _CORE | {"bus", "plan", "config", "physics", "arm", "teleop", "remote"},
    "cli": {"armctl", "__main__"} | set(),  # filled below: the edge may import every room
    "armctl": {"arm", "kinematics"},  # the package's lazy face
    "__main__": {"cli"},
}
MAY_IMPORT["cli"] |= set(MAY_IMPORT) - {"cli", "__main__"}

# Known breaches being removed in this wave (issue 20); each entry must still exist, so the list
# can only shrink. Empty means the rule holds everywhere.
KNOWN_BREACHES: set[tuple[str, str]] = set()
KNOWN_CIRCLES: set[frozenset[str]] = set()


def test_every_room_is_in_the_table() -> None:
    rooms = {room(m) for m in modules()}
    assert rooms <= set(MAY_IMPORT), f"rooms without a rule: {sorted(rooms - set(MAY_IMPORT))}"


def test_imports_follow_the_layers() -> None:
    bad = []
    seen = set()
    for imp in all_imports():
        a, b = room(imp.source), room(imp.target)
        if a != b and b not in MAY_IMPORT[a]:
            seen.add((imp.source, imp.target))
            if (imp.source, imp.target) not in KNOWN_BREACHES:
                bad.append(f"{imp.source}:{imp.line} imports {imp.target} ({a} may not import {b})")
    assert not bad, "\n".join(bad)
    assert seen >= KNOWN_BREACHES, f"fixed, drop from KNOWN_BREACHES: {KNOWN_BREACHES - seen}"


def test_no_import_circles() -> None:
    known = modules()
    graph: dict[str, set[str]] = defaultdict(set)
    for imp in all_imports():
        target = imp.target
        if target not in known:
            continue
        # importing a package runs its __init__; a package's own submodules do not count as a
        # circle with it (``from armctl.bus import x`` in armctl.bus.y is the package's face)
        if imp.source.startswith(target + ".") or target.startswith(imp.source + "."):
            continue
        graph[imp.source].add(target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:  # Tarjan, iterative enough for armctl's depth
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(known):
        if v not in index:
            strong(v)
    new = [c for c in cycles if frozenset(c) not in KNOWN_CIRCLES]
    assert not new, "import circles:\n" + "\n".join(" <-> ".join(c) for c in new)
    gone = KNOWN_CIRCLES - {frozenset(c) for c in cycles}
    assert not gone, f"fixed, drop from KNOWN_CIRCLES: {gone}"


def test_the_architecture_page_shows_these_rules() -> None:
    import subprocess
    import sys

    from tests.architecture.imports import ROOT

    res = subprocess.run([sys.executable, "scripts/architecture_page.py", "--check"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr
