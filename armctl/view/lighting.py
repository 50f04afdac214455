"""The view's lighting: viser's directional lights, without its image-based environment map.

viser lights a scene by default with an HDRI environment map ("warehouse"), which the browser
prefilters on the page's main thread a second after the page loads. With a GPU that is quick; in
a browser that paints in software (no GPU: a Raspberry Pi, a virtual machine, a remote desktop,
headless Chromium) it blocked the main thread for 20-24 s (measured on 2 cores), and the page's
Stop button, sliders and keys waited that long to answer. The view of an arm must answer Stop at
once, so its pages light the arm with the directional lights alone (the lighting is all that
changes: the drawn arm, the GUI and the page's requests are the same).
"""

from __future__ import annotations

from typing import Any


def light(server: Any) -> None:
    """Light ``server``'s scene (a ``viser.ViserServer``) so that its page answers at once."""
    server.scene.configure_environment_map(hdri=None)
    server.scene.configure_default_lights(enabled=True, cast_shadow=False)
