"""``armctl init KIND [NAME]``: a config of the user's own for a known arm, from the packaged
templates, in the user's config directory (``$XDG_CONFIG_HOME/armctl/``).

The templates are package data (``armctl/data/``), so this works on a wheel install with no
repository around it; the copy is the user's to calibrate (``calibrate`` refuses to save into
the templates themselves). Only typer is imported at start-up.
"""

from __future__ import annotations

import os
import re
import sys

import typer

from armctl.cli.app import app, emit, state, user_errors
from armctl.config import loader, locate
from armctl.errors import ConfigError, UsageError
from armctl.fileio import atomic_write

# lazy imports: `armctl --help` must not import tomlkit (+9 ms measured, docs/benchmarks.md)

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


def _default_name(kind: str) -> str:
    """``leader`` / ``follower`` for the teleop pairs (the names the README's teleop lines
    use), else the kind itself."""
    for role in ("leader", "follower"):
        if kind.endswith("-" + role):
            return role
    return kind


def _render(kind: str, name: str, port: str | None) -> str:
    """The template for ``kind`` with this arm's name, port and (for a role whose servos
    differ from the template's) servo models; comments and layout kept (tomlkit)."""
    import tomlkit

    t = locate.TEMPLATES[kind]
    doc = tomlkit.parse(locate.template_text(kind))
    doc["name"] = name
    if port is not None:
        doc["bus"]["port"] = port  # type: ignore[index]
    models = dict(t.models)
    for joint in doc.get("joints", []):
        if joint.get("name") in models:
            joint["model"] = models[joint["name"]]
    header = (f"# {t.what}.\n# Written by `armctl init {kind} {name}` from armctl's packaged "
              f"template {t.file}; calibrate it\n# with `armctl --config {name} calibrate` (the "
              f"result is saved here). Where the lines\n# below say config/{t.file}, they mean "
              "this file.\n#\n")
    return header + tomlkit.dumps(doc)


@app.command("init")
@user_errors
def init(
    ctx: typer.Context,
    kind: str = typer.Argument(..., help="so101-follower, so101-leader, koch-follower, "
                               "koch-leader, planar-2link or planar-3link."),
    name: str | None = typer.Argument(None, help="The config's name (default: follower or "
                                      "leader for the teleop arms, else KIND); --config NAME "
                                      "finds it."),
    port: str | None = typer.Option(None, "--port", "-p", help="The arm's serial device "
                                    "(armctl find-port tells which); written as bus.port."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing config of that "
                               "name (the previous one is kept as NAME.toml.bak)."),
) -> None:
    """Write a config for your arm from a packaged template into ~/.config/armctl/."""

    st = state(ctx)
    if kind not in locate.TEMPLATES:
        raise UsageError(f"no arm kind {kind!r}", hint="kinds are: " + ", ".join(locate.TEMPLATES))
    port = port or st.port
    name = (name or _default_name(kind)).removesuffix(".toml")
    if not _NAME.match(name):
        raise UsageError(f"config name {name!r} is not a plain name",
                         hint="use letters, digits, '-', '_' or '.', e.g. follower or my-so101")
    directory = locate.config_dir()
    target = directory / f"{name}.toml"
    if target.exists() and not force:
        raise ConfigError("a config of that name exists; nothing was written", path=str(target),
                          hint=f"pick another NAME, or add --force to replace it (kept as "
                          f"{target.name}.bak): a calibrated config would lose its calibration")
    text = _render(kind, name, port)
    loader.loads(text, path=target)  # the copy must load as the template does
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create the config directory: {exc.strerror}",
                          path=str(directory), hint="set XDG_CONFIG_HOME to a writable "
                          "directory") from None
    backup = atomic_write(target, text, backup=True)
    if port is not None and not port.startswith("/dev/pts/") and not os.path.exists(port):
        typer.echo(f"armctl: warning: {port} does not exist now (plug the arm in; "
                   "armctl find-port lists the serial devices)", err=True)
    steps = []
    if port is None:
        steps.append("armctl find-port --unplug   (which serial device is the arm)")
        steps.append(f"armctl init {kind} {name} --port DEVICE --force   (or set bus.port in "
                     f"{target})")
    steps.append(f"armctl --config {name} doctor")
    steps.append(f"armctl --config {name} setup-ids   (new servos only: one at a time)")
    steps.append(f"armctl --config {name} calibrate")

    def text_out() -> str:
        lines = [f"wrote {target}" + (f" (previous version: {backup})" if backup else ""),
                 "next:"]
        lines.extend(f"  {s}" for s in steps)
        return "\n".join(lines)

    emit(st, {"written": str(target), "backup": backup, "kind": kind, "name": name,
              "port": port, "next": steps}, text_out)
    sys.stdout.flush()
