"""Shared helpers for the trust tests: configs written to tmp files, the CLI, the wire's writes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from typer.testing import CliRunner

from armctl.cli.main import app

ROOT = Path(__file__).resolve().parents[2]
SO101 = ROOT / "config" / "so101.toml"
KOCH = ROOT / "config" / "koch.toml"
PLANAR2 = ROOT / "config" / "planar-2link.toml"
WRITES = ("write", "sync_write", "reg_write", "bulk_write", "action")

runner = CliRunner()


def run(*args: str, input: str | None = None) -> Any:
    return runner.invoke(app, list(args), input=input)


def writes(bus: Any) -> list[Any]:
    """Every write of any kind that reached the simulated wire."""
    return [p for p in bus.sim.instructions() if p.instruction in WRITES]


def error_lines(res: Any) -> list[str]:
    return [ln for ln in res.stderr.splitlines() if ln.startswith("armctl: error")]


def variant(tmp_path: Path, src: Path, *edits: tuple[str, str], name: str = "arm.toml",
            append: str = "") -> Path:
    """A copy of ``src`` with each ``(old, new)`` text replaced (each must occur) and ``append``
    added at the end."""
    text = src.read_text(encoding="utf-8")
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new, 1)
    p = tmp_path / name
    p.write_text(text + append, encoding="utf-8")
    return p


def sim_copy(tmp_path: Path, src: Path, *edits: tuple[str, str], append: str = "") -> Path:
    """``src`` on the simulated bus (backend = "sim"), so a test needs no --dry-run."""
    text = src.read_text(encoding="utf-8")
    family = "feetech" if 'backend = "feetech"' in text else "dynamixel"
    sim = (f'backend = "{family}"', f'backend = "sim"\nfamily = "{family}"')
    return variant(tmp_path, src, sim, *edits, append=append)


def segment_so101(dest: Path | None = None) -> Path:
    """The SO-101 as armctl described it before its URDF (issue 21): segments in one plane, the
    zero pose straight out, the rest pose and ranges of that convention. For tests of the
    workspace's mechanics whose postures and keep-outs were laid out on that model; the URDF's
    own floor check is tested in tests/kinematics/test_so101_description.py."""
    import tempfile

    text = SO101.read_text(encoding="utf-8")
    edits = [
        ('urdf = "armctl:so101.urdf"      # shipped with armctl; your own: a path relative to '
         'this file\nbase_frame = "mount"            # targets, the floor and the keep-outs are '
         'in this frame\ntip_frame = "gripperframe"      # the fixed jaw\'s tip: where '
         'move-to-xy puts the target',
         "shoulder_height_mm = 116.6\nsegments_mm = [116, 135, 100]"),
        ('shoulder_lift = "min", elbow_flex = "max", wrist_flex = "max"',
         'shoulder_lift = "max", elbow_flex = "min", wrist_flex = "min"'),
        ("min_deg = -96.8\nmax_deg = 96.8", "min_deg = -97\nmax_deg = 97"),
        ("min_deg = -157.2\nmax_deg = 162.7", "min_deg = -157\nmax_deg = 157"),
    ]
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    if dest is None:
        dest = Path(tempfile.mkdtemp(prefix="armctl-so101-segments-")) / "so101.toml"
    dest.write_text(text, encoding="utf-8")
    return dest
