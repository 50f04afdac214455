"""The benchmark figures in the manual are written by the script that measured them: the block
between the markers is replaced (the prose around it kept), or appended once."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("benchdoc", ROOT / "scripts" / "benchdoc.py")
assert spec is not None and spec.loader is not None
benchdoc = importlib.util.module_from_spec(spec)
spec.loader.exec_module(benchdoc)


def test_figures_replace_their_block_and_keep_the_prose(tmp_path: Path) -> None:
    page = tmp_path / "b.md"
    page.write_text("# B\n\nprose before\n\n<!-- bench:bench_x -->\nold\n<!-- /bench:bench_x -->"
                    "\n\nprose after\n")
    benchdoc.publish("bench_x", ["--all"], "case  1.0 us\n", page)
    text = page.read_text()
    assert "old" not in text and "case  1.0 us" in text
    assert "prose before" in text and "prose after" in text
    assert "`python scripts/bench_x.py --all`" in text
    benchdoc.publish("bench_x", [], "case  2.0 us\n", page)
    text = page.read_text()
    assert text.count("<!-- bench:bench_x -->") == 1 and "case  2.0 us" in text
    assert "case  1.0 us" not in text


def test_a_new_benchmark_gets_its_own_section(tmp_path: Path) -> None:
    page = tmp_path / "b.md"
    page.write_text("# B\n")
    benchdoc.publish("bench_y", [], "fast\n", page)
    assert "## bench_y" in page.read_text() and "fast" in page.read_text()
