"""Simulated instruments: rates, frames, noise, interval averages."""

from __future__ import annotations

import numpy as np
import pytest

from datas.sim import anemometers, loadcell_tension, rover_enu, sim_to_enu
from datas.sim.instruments import _interval_means


def test_sim_to_enu_frames():
    # wind FROM north: downwind is south, y (right-handed with z up) is east
    assert sim_to_enu([1.0, 0.0, 0.0], 0.0) == pytest.approx([0.0, -1.0, 0.0], abs=1e-15)
    assert sim_to_enu([0.0, 1.0, 0.0], 0.0) == pytest.approx([1.0, 0.0, 0.0], abs=1e-15)
    # wind FROM east: downwind is west
    assert sim_to_enu([1.0, 0.0, 2.0], 90.0) == pytest.approx([-1.0, 0.0, 2.0], abs=1e-15)
    e = sim_to_enu(np.eye(3), 76.95)
    assert np.cross(e[0], e[1]) == pytest.approx(e[2])  # right-handed


def test_rover(short_run_15):
    r = short_run_15
    s = rover_enu(r, np.random.default_rng(0), winch_enu_m=(10.0, 20.0, 1.0))
    assert s.t_s.size == 2001 and np.allclose(np.diff(s.t_s), 0.1)
    assert s.quality == "simulated" and s.sigma_m == 0.02
    clean = sim_to_enu(r.antenna_m[::5], r.config.wind.direction_deg) + [10.0, 20.0, 1.0]
    d = np.stack([s.east_m, s.north_m, s.up_m], axis=1) - clean
    assert np.std(d) == pytest.approx(0.02, rel=0.05) and abs(np.mean(d)) < 0.002
    # the antenna hangs 1.23 m below the CG along the body axis
    assert np.linalg.norm(r.antenna_m - r.cg_m, axis=1) == pytest.approx(1.23)


def test_loadcell(short_run_15):
    r = short_run_15
    s = loadcell_tension(r, np.random.default_rng(1))
    assert s.t_s.size == 1001 and np.allclose(np.diff(s.t_s), 0.2)
    d = s.tension_n - r.tension_top_n[::10]
    assert np.std(d) == pytest.approx(0.2, rel=0.1)


def test_interval_means_exact_on_a_line():
    t = np.arange(0, 10.0001, 0.05)
    x = 3.0 + 2.0 * t
    te = np.array([0.2, 1.0, 4.4, 10.0])
    assert _interval_means(t, x, te, 0.2) == pytest.approx(3.0 + 2.0 * (te - 0.1))


def test_anemometers(short_run_15):
    r = short_run_15
    out = anemometers(r)
    assert [a.height_m for a in out] == [3.0, 5.0, 10.0]
    for a in out:
        assert a.t_speed_s[0] == pytest.approx(0.2) and np.allclose(np.diff(a.t_speed_s), 0.2)
        assert np.allclose(np.diff(a.t_direction_s), 2.0)
        U_h = 4.55 * (a.height_m / 10.0) ** 0.11
        assert np.mean(a.speed_mps) == pytest.approx(U_h, abs=0.5)
        assert np.all((a.direction_deg >= 0) & (a.direction_deg < 360))
        assert np.mean(a.direction_deg) == pytest.approx(76.95, abs=8.0)
    # averaging over 2 s smooths the direction more than 0.2 s does the speed
    raw = r.anemometers
    assert np.std(out[2].speed_mps) < np.std(raw.speed_mps[2])
