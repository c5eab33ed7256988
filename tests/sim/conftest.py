"""Shared fixtures of the simulator's tests: short runs, computed once per session."""

from __future__ import annotations

import pytest

from datas.sim import SimConfig, simulate_segment


@pytest.fixture(scope="session")
def short_run_15():
    """A 200 s Flight 9 segment at L = 15 m (IMEX, seed 3)."""
    return simulate_segment(SimConfig(), 15.0, 200.0, seed=3)
