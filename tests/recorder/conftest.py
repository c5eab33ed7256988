"""Shared fixtures of the recorder tests: no thread may outlive its test."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
GNSS_DEMO = ROOT / "fixtures" / "gnss-demo"


@pytest.fixture(autouse=True)
def no_leftover_threads():
    """Fail a test that leaves a thread running (reader, writer, fake device...)."""
    before = set(threading.enumerate())
    yield
    deadline = time.monotonic() + 2.0
    while True:
        left = [t for t in threading.enumerate() if t not in before and t.is_alive()]
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert not left, f"threads left running: {[t.name for t in left]}"


@pytest.fixture(scope="session")
def gnss_demo():
    """The bundled fixture, read once."""
    from datas.fixtures_format import load_fixture

    return load_fixture(GNSS_DEMO)
