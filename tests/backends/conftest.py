"""Shared fixtures of the backend tests: the fake pyk4a, imported once per process."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

FAKE_ROOT = Path(__file__).parent / "fake_pyk4a"
_FAKE: list = []  # the fake module, imported once (its lens tables are slow to build)


@pytest.fixture
def k4a(monkeypatch):
    """The fake pyk4a as ``pyk4a``, one healthy device plugged in (a test may replace it)."""
    if not _FAKE:
        monkeypatch.syspath_prepend(str(FAKE_ROOT))
        monkeypatch.delitem(sys.modules, "pyk4a", raising=False)
        _FAKE.append(importlib.import_module("pyk4a"))
    fake = _FAKE[0]
    monkeypatch.setitem(sys.modules, "pyk4a", fake)
    fake.DEVICES[:] = [fake.FakeDevice()]
    fake.INSTANCES.clear()
    return fake
