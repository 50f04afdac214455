"""Draw docs/architecture.md's rules from the code: the room table the layer test enforces
(``tests/architecture/test_layers.py``), as a table and a picture, between the page's markers.

    python scripts/architecture_page.py          # rewrite the page's generated parts
    python scripts/architecture_page.py --check  # exit 1 if the page is out of date (CI's test)
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.architecture.imports import all_imports, room  # noqa: E402
from tests.architecture.test_layers import MAY_IMPORT  # noqa: E402

PAGE = ROOT / "docs" / "architecture.md"
BEGIN, END = "<!-- rules:begin (scripts/architecture_page.py) -->", "<!-- rules:end -->"
# drawn bottom-up; the leaves are one box in the picture
ORDER = ["errors", "bounds", "clock", "numfmt", "interrupts", "fileio", "telemetry", "choices",
         "kinematics", "bus", "plan", "config", "physics", "calibration", "arm", "doctor",
         "teleop", "record", "remote", "view", "cli"]
LEAVES = {"errors", "bounds", "clock", "numfmt", "interrupts", "fileio", "telemetry"}


def rules() -> str:
    used: dict[str, set[str]] = {}
    for imp in all_imports():
        a, b = room(imp.source), room(imp.target)
        if a != b:
            used.setdefault(a, set()).add(b)

    def names(rs: set[str]) -> str:
        shown = sorted(rs - LEAVES) + (["the leaves"] if rs >= LEAVES else sorted(rs & LEAVES))
        return ", ".join(n if n == "the leaves" else f"`{n}`" for n in shown) or "nothing"

    rows = ["| room | may import | imports today |", "|---|---|---|"]
    for r in ORDER:
        if r not in MAY_IMPORT:
            continue
        may = MAY_IMPORT[r] - {"armctl", "__main__"}
        rows.append(f"| `{r}` | {names(may)} | {names(used.get(r, set()) - {'armctl'})} |")
    # the picture: room -> room edges in use, leaves folded into one node, transitive edges kept
    # out so it stays readable
    def node(r: str) -> str:
        return "leaves" if r in LEAVES else r

    edges = {(node(a), node(b)) for a, bs in used.items() for b in bs
             if a in ORDER and b in ORDER and node(a) != node(b)}
    reach: dict[str, set[str]] = {}
    for a, b in edges:
        reach.setdefault(a, set()).add(b)

    def reachable(a: str, seen: set[str]) -> set[str]:
        out = set()
        for b in reach.get(a, ()):
            if b not in seen:
                seen.add(b)
                out |= {b} | reachable(b, seen)
        return out

    direct = sorted((a, b) for a, b in edges
                    if not any(b in reachable(c, set()) for c in reach[a] - {b}))
    graph = ["```mermaid", "graph TD"] + [f"  {a} --> {b}" for a, b in direct] + ["```"]
    return "\n".join([*rows, "", "An arrow points from a room to a room it imports (the edge "
                      "at the top, the core at the bottom; implied arrows left out); "
                      "`leaves` are the root modules: "
                      + ", ".join(f"`{leaf}`" for leaf in sorted(LEAVES)) + ".", "", *graph])


def render(text: str) -> str:
    a, b = text.index(BEGIN) + len(BEGIN), text.index(END)
    return text[:a] + "\n" + rules() + "\n" + text[b:]


def main() -> int:
    text = PAGE.read_text(encoding="utf-8")
    new = render(text)
    if "--check" in sys.argv:
        if new != text:
            print("docs/architecture.md is out of date: run python scripts/architecture_page.py")
            return 1
        return 0
    PAGE.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
