"""Shared fixtures of the recorder tests: no thread may outlive its test."""

from __future__ import annotations

import functools
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
GNSS_DEMO = ROOT / "fixtures" / "gnss-demo"

#: The time a machine of normal speed takes for :func:`_slowness`'s loop, about 0.05 s (where
#: a 10^7-step loop at module level takes about 0.6 s). A slow CI machine took 3-4 times as
#: long, and its 10-20x replays broke their fixture-time tolerances: every ms of latency
#: there is 10-20 ms of fixture time.
_LOOP_S = 0.05


@functools.cache
def _slowness() -> float:
    """How many times slower than normal this machine runs a fixed piece of Python (measured
    once a session)."""
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        s = 0
        for i in range(2_000_000):
            s += i
        best = min(best, time.perf_counter() - t0)
    return best / _LOOP_S


def paced(speed: float) -> float:
    """A replay ``speed`` set on a machine of normal speed, slowed on a slower one (at most
    4 times), so that the fixture-time tolerances of stamps and gaps mean the same wall-time
    latency everywhere."""
    return speed / min(max(_slowness(), 1.0), 4.0)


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
