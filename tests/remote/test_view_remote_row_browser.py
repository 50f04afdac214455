"""The row of served arms in a real browser (headless Chromium, Playwright): the page lists each
arm with its state, a page with the token gets the arm dropdown and Stop, and Stop stops the
chosen arm (checked on its simulated wire); nothing is fetched from outside the view's server."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

from armctl.arm.connect import assumed_start
from armctl.arm.core import Arm
from armctl.clock import RealClock
from armctl.config.resolve import resolve_config
from armctl.remote import connect
from tests.remote.conftest import SO101
from tests.support.view import (
    CHROMIUM_ARGS,
    chromium_path,
    needs_browser,
    open_page,
)

pytestmark = needs_browser
LOAD_TIMEOUT_MS = 90_000


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=chromium_path(), args=CHROMIUM_ARGS)
        yield b
        b.close()


def _row_shows(page: Any, name: str, state: str, timeout: float = 30.0) -> None:
    """Wait until the page's table has a row of ``name`` saying ``state``."""
    deadline = time.monotonic() + timeout
    rows = page.locator("tr").filter(has_text=name).filter(has_text=state)
    while rows.count() == 0:
        assert time.monotonic() < deadline, f"the page shows no row {name} {state}"
        time.sleep(0.2)


def test_the_row_in_the_browser_lists_the_arms_and_stops_the_chosen_one(
        browser: Any, serve_arm: Any) -> None:
    from armctl.remote.net import open_session
    from armctl.view.row import ServedRow
    from armctl.view.row_page import RowServer

    served = [serve_arm(name=f"lab/b{k}") for k in (1, 2)]
    z = open_session(connect=[s.endpoint for s in served])

    def make_arm() -> Arm:
        return Arm.from_config(SO101, dry_run=True, start=assumed_start(resolve_config(SO101)),
                               clock=RealClock())

    row = ServedRow(z, "lab/*", make_arm, poll_hz=20.0)
    row.start()
    server = RowServer(row, port=0)
    p = open_page(browser, server.url)
    errors: list[BaseException] = []
    try:
        page = p.page
        page.get_by_role("button", name="Stop (Esc)").wait_for(timeout=LOAD_TIMEOUT_MS)
        for name in ("lab/b1", "lab/b2"):
            _row_shows(page, name, "live")
        with connect("lab/b2", endpoints=[served[1].endpoint]) as driver:
            def move() -> None:
                try:
                    driver.move_joints({"shoulder_pan": math.radians(60)}, duration=60.0)
                except BaseException as exc:
                    errors.append(exc)

            t = threading.Thread(target=move)
            t.start()
            deadline = time.monotonic() + 20
            while served[1].goal_angles()[0] < math.radians(5):
                assert time.monotonic() < deadline
                time.sleep(0.05)
            (cid,) = [c for c in server.server.get_clients() if server.authorised(c)]
            server._choice[cid].value = "lab/b2"  # as picking it in the dropdown does
            # a software-rendered page on a loaded machine answers input in seconds: patient
            page.get_by_role("button", name="Stop (Esc)").click(timeout=90_000)
            t.join(timeout=30)
            assert not t.is_alive(), "the move did not stop"
        assert errors and "stop" in str(errors[0])
        assert served[1].goal_angles()[0] < math.radians(55)
        _row_shows(page, "lab/b1", "live")  # the other arm untouched
        deadline = time.monotonic() + 30
        while "lab/b2: stopped" not in page.content():  # the page says what Stop did
            assert time.monotonic() < deadline, "the page does not say the arm stopped"
            time.sleep(0.2)
        assert p.external == []
    finally:
        p.page.close()
        server.close()
        row.close()
        z.close()
