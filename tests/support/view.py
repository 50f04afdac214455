"""Helpers for the live view tests: an arm on the simulated bus, served; a headless browser.

The browser is the distribution's Chromium (``apt-get install chromium``) driven by Playwright;
Playwright's own browser download is never used. Every request the page makes to anything but
the view's own server is recorded and refused: the page must work offline.
"""

from __future__ import annotations

import importlib.util
import math
import os
import shutil
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

NEEDS = "needs the view extra and chromium: pip install -e '.[view]' and apt-get install chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]
SO101 = os.path.join(os.path.dirname(__file__), "..", "..", "config", "so101.toml")
# the emulated servos' pose before the page opens: nothing like the zero pose
START_DEG = {"shoulder_pan": 30.0, "shoulder_lift": -20.0, "elbow_flex": 35.0,
             "wrist_flex": 10.0}


def chromium_path() -> str | None:
    for p in (os.environ.get("ARMCTL_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
              shutil.which("chromium-browser")):
        if p and os.path.exists(p):
            return p
    return None


def have_viser() -> bool:
    return importlib.util.find_spec("viser") is not None


needs_viser = pytest.mark.skipif(not have_viser(),
                                 reason="needs the view extra: pip install -e '.[view]'")
needs_browser = pytest.mark.skipif(
    not (have_viser() and importlib.util.find_spec("playwright") is not None
         and chromium_path() is not None),
    reason=NEEDS,
)


def place(arm: Any, degrees: dict[str, float]) -> np.ndarray:
    """Put the emulated servos at ``degrees`` (as if turned there by hand); the joint vector."""
    q = np.zeros(len(arm.names))
    for name, deg in degrees.items():
        q[arm.names.index(name)] = math.radians(deg)
    ticks = arm.joints.to_ticks(q[None, :])[0]
    for sid, t in zip(arm.joints.ids, ticks, strict=True):
        arm.bus.sim.servos[sid].set("present_position", int(t))
    return q


@dataclass
class Served:
    arm: Any
    session: Any
    server: Any
    start_q: np.ndarray

    @property
    def wire(self) -> Any:
        return self.arm.bus.sim


def serve(host: str = "127.0.0.1", config: str = SO101) -> Served:
    """An arm on the simulated bus, its view served, lit as every armctl page is
    (``armctl.view.lighting``: no environment map, so the page answers at once)."""
    from armctl.arm.core import Arm
    from armctl.clock import RealClock
    from armctl.view import start

    # real time, as `armctl view` runs it: the page sees the move happen
    arm = Arm.from_config(config, dry_run=True, clock=RealClock())
    arm.open()
    q = place(arm, START_DEG) if config == SO101 else np.zeros(len(arm.names))
    session, server = start(arm, host=host, port=0)
    return Served(arm, session, server, q)


def shutdown(s: Served) -> None:
    s.server.close()
    s.session.close()
    s.arm.close()


@dataclass
class Page:
    page: Any
    external: list[str] = field(default_factory=list)


#: The page's size. Chromium paints the 3-D scene in software here, and the view repaints on
#: every 10 Hz pose update: at 1024x700 a keyboard press on a slider took 0.5-1 s to be taken
#: (the renderer busy painting), at 800x560 (0.62 the pixels, still above the GUI's narrow
#: "mobile" layout, Mantine's xs = 576 px) about half that.
PAGE_SIZE = (800, 560)


def open_page(browser: Any, url: str, size: tuple[int, int] = PAGE_SIZE) -> Page:
    """A fresh page on ``url`` that may talk only to the view's own server."""
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    out = Page(page)
    own = url.split("/")[2]

    def route(r: Any) -> None:
        if r.request.url.split("/")[2] == own:
            r.continue_()
        else:
            out.external.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    page.goto(url)
    return out
