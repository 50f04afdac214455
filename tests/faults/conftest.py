"""Fixtures for the fault tests (helpers in ``faultkit``)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from tests.support.faults import FaultHook


@pytest.fixture
def fault_hook(monkeypatch: pytest.MonkeyPatch) -> Iterator[FaultHook]:
    import armctl.arm.connect as connect

    real = connect.make_bus
    hook = FaultHook()

    def make_bus(*args: Any, **kwargs: Any) -> Any:
        bus = real(*args, **kwargs)
        hook.buses.append(bus)
        wire = getattr(bus, "sim", None)
        if hook.inject is not None and wire is not None:
            hook.inject(wire)
        return bus

    monkeypatch.setattr(connect, "make_bus", make_bus)
    yield hook
