#!/usr/bin/env python3
"""Calibrate an arm: the same code as ``armctl calibrate``, for checkouts without the entry point.

    python scripts/calibrate.py --config config/so101.toml            # the interactive flow
    python scripts/calibrate.py --config config/so101.toml --check    # compare only
    python scripts/calibrate.py -c config/koch.toml --import-lerobot koch.json

Global options (--config/-c, --port/-p, --dry-run/-n, --json, --trace) may appear anywhere; they
are moved in front of the ``calibrate`` command.
"""

from __future__ import annotations

import sys

_GLOBAL_WITH_VALUE = {"--config", "-c", "--port", "-p"}
_GLOBAL_FLAGS = {"--dry-run", "-n", "--json", "--trace"}


def split_args(argv: list[str]) -> list[str]:
    front: list[str] = []
    rest: list[str] = []
    it = iter(argv)
    for a in it:
        name = a.split("=", 1)[0]
        if name in _GLOBAL_WITH_VALUE:
            front.append(a)
            if "=" not in a:
                front.append(next(it, ""))
        elif a in _GLOBAL_FLAGS:
            front.append(a)
        else:
            rest.append(a)
    return [*front, "calibrate", *rest]


def main(argv: list[str] | None = None) -> None:
    from armctl.cli import commands_calibrate  # noqa: F401  (registers the command)
    from armctl.cli.app import app

    app(args=split_args(sys.argv[1:] if argv is None else argv), prog_name="calibrate.py")


if __name__ == "__main__":
    main()
