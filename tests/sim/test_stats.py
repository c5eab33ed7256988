"""Segment statistics in the page's convention (x into the wind, drop 120 s)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from datas.errors import SimulationError
from datas.sim import ensemble_stats, segment_stats


def test_convention_on_known_arrays(short_run_15):
    r = short_run_15
    n = r.t_s.size
    cg = np.tile([6.0, 1.0, 8.0], (n, 1))  # 6 m downwind, 1 m along +y_sim, 8 m up
    keep = r.t_s >= 120.0
    cg[~keep] = [1e3, 1e3, 1e3]  # dropped: must not count
    T = 150.0 + 10.0 * np.sin(2 * np.pi * 0.5 * r.t_s)
    s = segment_stats(replace(r, cg_m=cg, tension_top_n=T))
    assert (s.x, s.y, s.z) == pytest.approx((-6.0, -1.0, 8.0))
    assert s.sigma_x == pytest.approx(0.0, abs=1e-12)
    assert s.theta == pytest.approx(math.atan2(math.sqrt(37.0), 8.0))
    assert s.T == pytest.approx(150.0, abs=0.05)
    assert s.sigma_T == pytest.approx(10.0 / math.sqrt(2), rel=2e-3)
    assert s.n_samples == np.count_nonzero(keep)


def test_real_run_is_blown_downwind(short_run_15):
    s = segment_stats(short_run_15)
    assert s.x < -5.0 and 14.0 < s.z < 18.0 and 0.4 < s.theta < 0.7
    assert s.A_star == pytest.approx(math.sqrt(2) * s.sigma_y / 3.5)


def test_ensemble(short_run_15):
    a = segment_stats(short_run_15)
    b = replace(a, x=a.x + 2.0)
    e = ensemble_stats([a, b])
    assert e["x"] == pytest.approx((a.x + 1.0, math.sqrt(2.0)))
    with pytest.raises(SimulationError, match="at least 2"):
        ensemble_stats([a])


def test_too_short(short_run_15):
    with pytest.raises(SimulationError, match="fewer than 2 samples"):
        segment_stats(short_run_15, t_drop_s=500.0)
