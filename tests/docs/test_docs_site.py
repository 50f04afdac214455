"""The manual builds: MkDocs in strict mode, so a broken link, a page missing from the
navigation or a missing page fails the suite (and so CI), not a reader."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_the_docs_site_builds_strictly(tmp_path: Path) -> None:
    pytest.importorskip("mkdocs", reason="needs the docs extra: pip install -e '.[docs]'")
    pytest.importorskip("material", reason="needs the docs extra: pip install -e '.[docs]'")
    res = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
        env={"NO_MKDOCS_2_WARNING": "1", "PATH": "/usr/bin:/bin"},
    )
    assert res.returncode == 0, res.stderr[-4000:]
    assert (tmp_path / "site" / "safety" / "index.html").exists()


def test_every_readme_link_to_the_manual_exists() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\((docs/[^)#]+)", readme)
    assert links, "the README links its manual pages"
    for link in links:
        assert (ROOT / link).is_file(), link


def test_the_readme_stays_short() -> None:
    # the manual lives in docs/; the README is what it is, the two commands, a tour, the promise
    assert len((ROOT / "README.md").read_text(encoding="utf-8").splitlines()) <= 200
