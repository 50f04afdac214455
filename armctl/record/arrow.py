"""pyarrow, imported when a dataset is first read or written (an optional extra: the rest of
armctl works without it), with the install command when it is missing."""

# lazy imports: pyarrow is the optional [lerobot] extra (+177 ms CPU with parquet): the
# module imports without it and says how to install it
# (scripts/bench_lazy_imports.py)

from __future__ import annotations

from typing import Any

from armctl.errors import ArmError


def pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ArmError(
            "writing a LeRobot dataset needs pyarrow (to write Parquet)",
            hint="install it: pip install -e '.[lerobot]' in a source checkout of armctl, "
            "or pip install 'armctl[lerobot]'",
        ) from None
    return pa, pq
