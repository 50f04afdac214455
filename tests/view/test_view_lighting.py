"""armctl's pages are lit without viser's HDRI environment map (``armctl.view.lighting``).

In a browser that paints in software (no GPU), prefiltering that map froze the page's main
thread for 20-24 s after it loaded, the Stop button included. What the page is sent decides it:
these tests read the messages a page gets, as viser's own page would."""

from __future__ import annotations

from typing import Any

from tests.support.view import Served, needs_viser
from tests.view.ws_client import connect_as, messages, send_camera


def _lighting(port: int, path: str, timeout: float = 15.0) -> dict[str, dict[str, Any]]:
    """The last environment-map and lights messages a page at ``path`` is sent."""
    ws = connect_as(port, f"http://127.0.0.1:{port}", path)
    seen: dict[str, dict[str, Any]] = {}
    try:
        send_camera(ws)
        for m in messages(ws, timeout=timeout):
            if m.get("type") in ("EnvironmentMapMessage", "EnableLightsMessage"):
                seen[m["type"]] = m
            if len(seen) == 2 and m.get("type") == "EnableLightsMessage":
                break
    finally:
        ws.close()
    return seen


@needs_viser
def test_the_arms_page_gets_no_environment_map_and_the_lights_on(served: Served) -> None:
    seen = _lighting(served.server.port, f"/?token={served.server.token}")
    assert seen["EnvironmentMapMessage"]["hdri_data"] is None  # viser's default sends its HDRI
    assert seen["EnableLightsMessage"]["enabled"] is True  # the arm is still lit


@needs_viser
def test_a_default_viser_page_keeps_its_built_in_map(served: Served) -> None:
    """The check above can fail: a viser server left as it is never tells its page to drop the
    map (the page then loads its built-in HDRI), nor sends the message armctl's pages get."""
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        seen = _lighting(int(server.get_port()), "/", timeout=5.0)
    finally:
        server.stop()
    env = seen.get("EnvironmentMapMessage")
    assert env is None or env["hdri_data"] is not None
