"""Where configs live: the packaged templates (``armctl/data/*.toml``, in the wheel), the user's
own configs (``$XDG_CONFIG_HOME/armctl/``, by default ``~/.config/armctl/``), and what
``--config NAME`` means.

A wheel install has no repository ``config/`` folder, and the package directory may be
read-only or shared by every user of a machine: the templates are only ever copied (by ``armctl
init``) and read, never written. ``is_packaged`` is how ``calibrate`` tells them apart from the
user's files and refuses to save into them.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from armctl.errors import ConfigError

#: the directory of the packaged templates (a real directory: setuptools installs package data
#: as files, and armctl is never run from a zip)
DATA_DIR = Path(__file__).resolve().parent.parent / "data"


@dataclass(frozen=True)
class Template:
    """What ``armctl init KIND`` writes: a packaged file, and the changes for this role."""

    kind: str
    file: str
    what: str
    #: joint name -> servo model, where the role's servos differ from the template's
    models: tuple[tuple[str, str], ...] = ()


_KOCH_LEADER_MODELS = tuple((j, "xl330-m077") for j in (
    "shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper"))

#: ``armctl init`` kinds. The SO-101 leader has the follower's STS3215s (with other gear ratios
#: inside, which the bus does not see: LeRobot's so101_leader uses the same "sts3215" model), so
#: it shares the template; the Koch leader has XL330-M077s everywhere (LeRobot's koch_leader).
TEMPLATES: dict[str, Template] = {t.kind: t for t in (
    Template("so101-follower", "so101.toml", "SO-101 follower (6 x Feetech STS3215)"),
    Template("so101-leader", "so101.toml", "SO-101 leader (6 x Feetech STS3215)"),
    Template("koch-follower", "koch.toml", "Koch v1.1 follower (Dynamixel XL430 + XL330-M288)"),
    Template("koch-leader", "koch.toml", "Koch v1.1 leader (6 x Dynamixel XL330-M077)",
             _KOCH_LEADER_MODELS),
    Template("planar-2link", "planar-2link.toml", "planar 2-link arm (Dynamixel)"),
    Template("planar-3link", "planar-3link.toml", "planar 3-link arm (Feetech)"),
)}


def config_dir() -> Path:
    """``$XDG_CONFIG_HOME/armctl`` (the XDG base directory spec: an unset or relative value
    means ``~/.config``)."""
    base = os.environ.get("XDG_CONFIG_HOME", "")
    root = Path(base) if base and os.path.isabs(base) else Path.home() / ".config"
    return root / "armctl"


def is_packaged(path: Path | str) -> bool:
    """Whether ``path`` is (or links to) one of the packaged templates: never to be written."""
    try:
        real = Path(path).resolve()
    except OSError:
        return False
    return real.parent == DATA_DIR


def _is_name(text: str) -> bool:
    return os.sep not in text and "/" not in text and not text.startswith((".", "~"))


def find(path: Path | str) -> tuple[Path, str | None]:
    """The file ``--config`` means, and how it was found (None: as given).

    An existing path is itself. A bare name (no directory part) is looked up in the user's
    config directory (``NAME``, ``NAME.toml``), then in the packaged templates, so ``--config
    follower`` finds ``~/.config/armctl/follower.toml`` and ``--config so101.toml`` works on a
    wheel install. Anything else is returned as given (the loader says it is missing).
    """
    p = Path(path).expanduser()
    if p.exists() or not _is_name(str(path)):
        return p, None
    name = str(path)
    names = [name] if name.endswith(".toml") else [name + ".toml", name]
    for where, label in ((config_dir(), "your config directory"),
                         (DATA_DIR, "the packaged templates")):
        for n in names:
            candidate = where / n
            if candidate.is_file():
                return candidate, label
    return p, None


def not_found_hint(path: Path | str) -> str:
    """What to say when ``--config`` names nothing: where armctl looked, and how to make one."""
    if not _is_name(str(path)):
        return "check the path given to --config"
    return (f"no file of that name here, in {config_dir()} or in the packaged templates; make "
            "one with `armctl init so101-follower NAME` (kinds: " + ", ".join(TEMPLATES) + ")")


def template_text(kind: str) -> str:
    """The packaged template for ``kind``, as text (comments and layout kept)."""
    t = TEMPLATES.get(kind)
    if t is None:
        raise ConfigError(f"no template for {kind!r}",
                          hint="kinds are: " + ", ".join(TEMPLATES))
    return (DATA_DIR / t.file).read_text(encoding="utf-8")


__all__ = ["DATA_DIR", "TEMPLATES", "Template", "config_dir", "find", "is_packaged",
           "not_found_hint", "template_text"]
