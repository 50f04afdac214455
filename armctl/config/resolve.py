"""``--config``: which arm description a command runs with.

Its own module, apart from ``armctl.arm.connect`` (which builds buses), so that a command that
only reads a config (``armctl fk``) does not load the bus stack; and apart from ``loader``, which
``locate`` must not import.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from armctl.config import locate
from armctl.errors import ConfigError

# lazy imports: the config reader loads numpy (+100 ms measured), which a bus tool that reads no
# config (scan, ping, status without --config) must not pay

if TYPE_CHECKING:
    from armctl.config.loader import ArmConfig


def resolve_config(path: Path | str | None) -> ArmConfig:
    """The config ``--config`` names: the built-in demo arm without one; a path; or a bare
    name found in the user's config directory or the packaged templates
    (``armctl.config.locate.find``), which is said on stderr so the file used is never a
    guess."""
    from armctl.config import loader as config  # here: +100 ms measured (numpy)


    if path is None:
        return config.builtin_demo()
    found, where = locate.find(path)
    try:
        cfg = config.load(found)
    except ConfigError as exc:
        if exc.message.endswith(": config file not found"):
            exc.hint = locate.not_found_hint(path)
        raise
    if where is not None:
        print(f"armctl: --config {path}: {found} (from {where})", file=sys.stderr)
    return cfg
