"""The page that hands the browser the token (``armctl.view.opener``): only this user can read
it, it sends the browser on to the URL and nowhere else, and it does not outlive the view."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from armctl.view.opener import PREFIX, remove_opener, write_opener
from tests.support.view_follow import short_dir

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="Unix modes")


def test_the_opener_is_private_and_goes_to_the_url_only(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(short_dir(tmp_path)))
    url = "http://127.0.0.1:8111/?websocket=ws://127.0.0.1:8111/?token=abc&x=</script><b>"
    path = write_opener(url)
    try:
        assert path.stat().st_mode & 0o777 == 0o600 and path.stat().st_uid == os.getuid()
        assert path.parent.stat().st_mode & 0o777 == 0o700
        page = path.read_text()
        assert page.count("</script>") == 1  # the URL cannot end the script early
        assert "url=http://127.0.0.1:8111/?websocket=ws://127.0.0.1:8111/?token=abc&amp;x=" in page
        assert "\\u003c/script>\\u003cb>" in page
        assert 'content="no-referrer"' in page
        assert path.as_uri().startswith("file:///") and "abc" not in path.as_uri()
    finally:
        remove_opener(path)
    assert not path.exists()
    remove_opener(path)  # twice: harmless


def test_a_dead_views_opener_is_swept(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(short_dir(tmp_path)))
    first = write_opener("http://127.0.0.1:1/")
    dead = first.with_name(f"{PREFIX}999999999-abcd.html")  # a view that was killed
    dead.write_text("old token")
    second = write_opener("http://127.0.0.1:2/")
    try:
        assert not dead.exists()
        assert first.exists() and second.exists()  # this process's own are kept
    finally:
        remove_opener(first)
        remove_opener(second)
