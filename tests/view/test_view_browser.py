"""The live view in a real browser (headless Chromium, Playwright): what the page shows and what
its controls do on the simulated bus, checked on the wire's packet trace."""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from tests.support.view import (
    PAGE_SIZE,
    START_DEG,
    Page,
    Served,
    needs_browser,
    open_page,
    serve,
    shutdown,
)

pytestmark = needs_browser

LOAD_TIMEOUT_MS = 90_000  # a software-rendered page on a busy CI machine can take a while


@pytest.fixture(scope="module")
def live(browser: Any) -> Iterator[tuple[Served, Page]]:
    """One served arm and one loaded page for the tests below, in order (a page load costs
    seconds of software rendering): each starts from wherever the previous left the arm."""
    s = serve()
    p = open_page(browser, s.server.url)
    try:
        loaded(p.page)
        yield s, p
    finally:
        p.page.close()
        shutdown(s)


def wait_for(pred: Any, timeout: float = 30.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def shows(page: Any, text: str, timeout_ms: int = 20_000) -> None:
    """Wait until the page shows ``text`` (somewhere in its GUI panel)."""
    page.get_by_text(text, exact=False).first.wait_for(timeout=timeout_ms)


def joint_row(page: Any, name: str) -> str:
    return str(page.locator("tr", has_text=name).first.inner_text())


def loaded(page: Any) -> None:
    page.get_by_role("button", name="Move").wait_for(timeout=LOAD_TIMEOUT_MS)


def drawn_points(s: Served) -> np.ndarray:
    """The arm as the page draws it: the links' segment end points, as sent to the browser."""
    seg = np.asarray(s.server.links.points, dtype=float)
    return np.vstack([seg[:, 0], seg[-1:, 1]])


#: How far the slider test turns the pan, in the slider's 0.5 deg steps: 3 deg is 6 key presses
#: (each waits for a renderer busy painting in software), six times the 0.5 deg the plan's
#: check allows either side, and far enough for the drawn arm to move visibly.
NUDGE_DEG = 3.0


def nudge_slider(page: Any, index: int, presses: int) -> None:
    """Turn a joint's slider by keyboard, as a user can: ``presses`` steps of 0.5 deg."""
    page.get_by_role("slider").nth(index).focus()
    for _ in range(presses):
        page.keyboard.press("ArrowRight")


def test_page_loads_offline_and_shows_the_servos_pose(live: tuple[Served, Page]) -> None:
    from armctl.view.geometry import joint_points

    served, p = live
    # the joints table on the page: the emulated servos' angles, not zero
    for name, deg in START_DEG.items():
        wait_for(lambda name=name, deg=deg: f"{deg:.1f}" in joint_row(p.page, name),
                 what=f"{name} at {deg}")
    # the drawn arm is the forward kinematics of the servos' present positions
    present = served.arm.read_vector()
    np.testing.assert_allclose(present, served.start_q, atol=math.radians(0.2))
    np.testing.assert_allclose(drawn_points(served), joint_points(served.arm, present),
                               atol=1e-3)
    assert p.page.locator("canvas").count() >= 1
    assert p.external == [], f"the page reached outside: {p.external}"


def test_moving_a_slider_plans_without_writing_a_goal(live: tuple[Served, Page]) -> None:
    served, p = live
    served.wire.clear_trace()
    nudge_slider(p.page, 0, int(NUDGE_DEG / 0.5))  # shoulder_pan: +3 deg in 0.5 deg steps
    shows(p.page, "press Move")
    wait_for(lambda: _planned_pan(served) == pytest.approx(START_DEG["shoulder_pan"] + NUDGE_DEG,
                                                           abs=0.6),
             what="the plan to reach the slider's angle")
    assert served.server.path.visible  # the path is drawn
    time.sleep(0.3)
    assert served.wire.goal_writes() == []
    assert not any("torque_enable" in regs for inst in served.wire.instructions()
                   for regs in inst.registers.values())


def _planned_pan(served: Served) -> float | None:
    plan = served.session.snapshot().plan
    if plan is None:
        return None
    return math.degrees(plan.goal[served.arm.names.index("shoulder_pan")])


def test_move_writes_the_goal_and_the_drawn_arm_follows(live: tuple[Served, Page]) -> None:
    from armctl.view.geometry import joint_points

    served, p = live
    plan = served.session.snapshot().plan  # planned by the slider in the test before
    assert plan is not None
    before = p.page.locator("canvas").first.screenshot()
    served.wire.clear_trace()
    p.page.get_by_role("button", name="Move").click()
    shows(p.page, "arrived")
    goals = served.wire.goal_writes()
    assert goals, "Move wrote no goal"
    assert goals[-1][1] == plan.goal_ticks
    target = START_DEG["shoulder_pan"] + NUDGE_DEG
    wait_for(lambda: f"{target:.1f}" in joint_row(p.page, "shoulder_pan"),
             what="the page's table at the new angle")
    present = served.arm.read_vector()
    wait_for(lambda: np.allclose(drawn_points(served), joint_points(served.arm, present),
                                 atol=2e-3), what="the drawn arm at the new pose")
    assert p.page.locator("canvas").first.screenshot() != before


@pytest.mark.parametrize("how", ["button", "escape key"])
def test_stop_holds_the_arm_where_it_is(live: tuple[Served, Page], how: str) -> None:
    served, p = live
    i = served.arm.names.index("shoulder_pan")
    pan = served.arm.joints.ids[i]
    now = math.degrees(served.arm.read_vector()[i])
    # a long move: to the far end of the pan's range, with the arm's pan speed limit lowered to
    # 5 deg/s (the planner's own limit), so it takes tens of seconds: a click on a page that
    # software-renders a moving arm on two cores loaded 6-fold took more than 15 deg/s's 8 s
    served.arm.vmax[i] = math.radians(5)
    far = "End" if now < 0 else "Home"
    served.session.clear_plan()
    p.page.get_by_role("slider").nth(0).focus()
    p.page.keyboard.press(far)
    wait_for(lambda: (_planned_pan(served) or now) * (1 if far == "End" else -1) > 100,
             what="a plan to the far end")
    plan = served.session.snapshot().plan
    assert plan is not None and plan.path.duration > 5.0
    served.wire.clear_trace()
    p.page.get_by_role("button", name="Move").click()
    wait_for(lambda: len(served.wire.goal_writes()) > 5, what="the move under way")
    if how == "button":
        p.page.get_by_role("button", name="Stop (Esc)").click()
    else:
        p.page.keyboard.press("Escape")  # the page's hotkey for Stop
    shows(p.page, "stopped")
    wait_for(lambda: not served.session.moving, what="the move thread to end")
    last = served.wire.goal_writes()[-1][1]
    assert last[pan] != plan.goal_ticks[pan], "the move ran to its end"
    q1 = served.arm.read_vector()
    time.sleep(0.5)
    q2 = served.arm.read_vector()
    np.testing.assert_allclose(q2, q1, atol=math.radians(0.3))  # holding, not moving
    assert abs(math.degrees(q2[i])) < 100
    ticks = served.arm.bus.read_positions([pan])[pan]
    assert abs(last[pan] - ticks) <= 3  # the last goal is where it holds


def test_exposed_without_the_token_nothing_can_move_the_arm(browser: Any) -> None:
    s = serve(host="0.0.0.0")  # three page loads: see the live fixture
    try:
        token = s.server.token
        assert token and f"?token={token}" in s.server.url
        port = s.server.port
        bare = open_page(browser, f"http://127.0.0.1:{port}/")
        try:
            bare.page.get_by_text("Read only").wait_for(timeout=LOAD_TIMEOUT_MS)
            assert bare.page.get_by_role("button", name="Move").count() == 0
            assert bare.page.get_by_role("slider").count() == 0
            wait_for(lambda: any(not s.server.authorised(c) for c in s.server.server.get_clients()),
                     what="the token-less client")
            bare_id = next(c for c in s.server.server.get_clients() if not s.server.authorised(c))
            # a hand-made Move or Stop from that connection is refused as well
            s.session.plan_joints({"shoulder_pan": math.radians(50)})
            s.wire.clear_trace()
            s.server._move(bare_id, None)
            s.server._stop(bare_id, None)
            time.sleep(0.3)
            assert s.wire.goal_writes() == []
            assert not s.session.moving
            # a wrong token: still read only
            bare.page.get_by_text("Token", exact=True).first.wait_for(timeout=LOAD_TIMEOUT_MS)
            assert bare.page.get_by_role("textbox").count() == 1  # the page's one text field
            field = bare.page.get_by_role("textbox")
            field.fill("not-" + token)
            field.press("Enter")
            bare.page.get_by_role("button", name="Unlock").click()
            bare.page.get_by_text("wrong token").first.wait_for(timeout=60_000)
            assert bare.page.get_by_role("button", name="Move").count() == 0
            assert not s.server.authorised(bare_id)
            # the right one, typed into the page: its controls appear, and Move moves
            time.sleep(1.1)  # one try a second
            field.fill(token)
            field.press("Enter")
            bare.page.get_by_role("button", name="Unlock").click()
            loaded(bare.page)
            assert s.server.authorised(bare_id)
            s.session.plan_joints({"shoulder_pan": math.radians(50)})
            bare.page.get_by_role("button", name="Move").click()
            wait_for(lambda: s.wire.goal_writes() != [], what="the move with the token")
            # the browser keeps the token: a reload is let in without typing it
            bare.page.reload()
            loaded(bare.page)
            assert bare.page.get_by_role("button", name="Unlock").count() == 0  # let in
        finally:
            bare.page.close()
        # the printed URL (the token in its websocket address) opens the controls at once
        linked = open_page(browser, s.server.url.replace(socket.gethostname(), "127.0.0.1"))
        try:
            loaded(linked.page)
            assert linked.page.get_by_role("button", name="Unlock").count() == 0
            assert linked.page.get_by_role("button", name="Move").count() == 1
            assert sum(s.server.authorised(c) for c in s.server.server.get_clients()) >= 1
        finally:
            linked.page.close()
    finally:
        shutdown(s)


def test_a_page_on_another_site_cannot_use_the_view(browser: Any, served: Served) -> None:
    """The attack: a page on another site (here another port, which is another origin) that
    the user happens to visit opens a websocket to the loopback view. It is closed (1008)."""
    import http.server
    import threading

    import viser

    script = f"""<!doctype html><script>
      window.result = null;
      const ws = new WebSocket("ws://127.0.0.1:{served.server.port}/?token=guess",
                               ["viser-v{viser.__version__}"]);
      ws.onclose = (e) => {{ window.result = "closed " + e.code; }};
    </script>"""

    class Evil(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            body = script.encode()
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args: Any) -> None:
            pass

    evil = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Evil)
    threading.Thread(target=evil.serve_forever, daemon=True).start()
    served.wire.clear_trace()
    page = browser.new_page()
    try:
        page.goto(f"http://127.0.0.1:{evil.server_address[1]}/")
        page.wait_for_function("window.result !== null", timeout=60_000)
        assert page.evaluate("window.result") == "closed 1008"
        assert served.server.server.get_clients() == {}
        assert served.wire.goal_writes() == []
    finally:
        page.close()
        evil.shutdown()
        evil.server_close()


def test_on_loopback_the_opened_file_gives_the_controls_and_a_bare_page_looks(
        browser: Any, served: Served) -> None:
    """``armctl view`` hands the browser a 0600 file that sends it on to the URL with the
    token: the page opens with its controls. The same page without the token only looks."""
    from armctl.view.opener import remove_opener, write_opener

    port = served.server.port
    bare = open_page(browser, f"http://127.0.0.1:{port}/")
    try:
        bare.page.get_by_text("Read only").wait_for(timeout=LOAD_TIMEOUT_MS)
        assert bare.page.get_by_role("button", name="Move").count() == 0
        assert bare.page.get_by_role("slider").count() == 0
    finally:
        bare.page.close()
    opener = write_opener(served.server.url)
    page = browser.new_page(viewport={"width": PAGE_SIZE[0], "height": PAGE_SIZE[1]})
    try:
        assert opener.stat().st_mode & 0o777 == 0o600
        page.goto(opener.as_uri())
        loaded(page)
        assert page.url.startswith(f"http://127.0.0.1:{port}/")
        assert sum(served.server.authorised(c) for c in served.server.server.get_clients()) == 1
        # the status, escaped as markdown, reads as the plain text it is
        page.get_by_text("nothing planned: move a slider or drag the tip target").first.wait_for(
            timeout=20_000)
    finally:
        page.close()
        remove_opener(opener)
    assert not opener.exists()
