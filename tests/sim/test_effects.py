"""Each effect of the baseline page's last table changes what it should (same seed)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from datas.sim import Effects, SimConfig, segment_stats, simulate_segment
from datas.sim.instruments import loadcell_tension, rover_enu

L, DUR, SEED = 15.0, 240.0, 5


def run(**effects):
    return simulate_segment(SimConfig(effects=Effects(**effects)), L, DUR, SEED)


def stats(r):
    return segment_stats(r, t_drop_s=60.0)


@pytest.fixture(scope="module")
def base():
    return run()


def test_baseline_inputs(base):
    assert np.all(base.W[2] == 0.0) and np.all(base.W[3] == 0.0)  # no w', no meander
    assert np.std(base.W[0]) > 0.5


def test_vertical_gusts_raise_sigma_z(base):
    r = run(vertical_gusts_sigma_w=1.0, vertical_gusts_L_w=20.0)
    assert np.array_equal(r.W[:2], base.W[:2])  # u', v' unchanged: common random numbers
    assert np.std(r.W[2]) == pytest.approx(1.0, rel=0.1)
    assert np.array_equal(r.anemometers.speed_mps, base.anemometers.speed_mps)
    assert stats(r).sigma_z > 1.1 * stats(base).sigma_z
    assert stats(r).sigma_T > stats(base).sigma_T


def test_drag_coefficient_changes_theta(base):
    r = run(drag_coefficient_C_D=0.7)
    assert stats(r).theta > stats(base).theta + 0.03
    assert r.lateral.zeta_y == pytest.approx(base.lateral.zeta_y * 0.7 / 0.56, rel=0.01)


def test_wind_shear_seen_by_aerostat_not_anemometers(base):
    r = run(wind_shear_m=0.2)
    assert stats(r).theta > stats(base).theta + 0.01  # more wind above 10 m
    assert np.array_equal(r.anemometers.speed_mps, base.anemometers.speed_mps)
    assert r.lateral.U_za == pytest.approx(4.55 * (r.lateral.z_a / 10) ** 0.2)


def test_turbulence_intensity(base):
    r = run(turbulence_intensity_ratio=1.5)
    np.testing.assert_allclose(r.W[:2], 1.5 * base.W[:2], rtol=1e-6, atol=1e-9)
    assert np.array_equal(r.anemometers.speed_mps, base.anemometers.speed_mps)
    assert stats(r).sigma_x > 1.2 * stats(base).sigma_x


def test_turbulence_length_scale(base):
    r = run(turbulence_length_scale_ratio=2.0)
    assert np.array_equal(r.anemometers.speed_mps, base.anemometers.speed_mps)
    # a longer scale moves the gusts' power to low frequencies: in the inertial range
    # S_u ~ sigma^2 L^(-2/3) f^(-5/3), so the 0.05 s increments shrink by 2^(-1/3)
    d_base = np.std(np.diff(base.W[0]))
    assert np.std(np.diff(r.W[0])) / d_base == pytest.approx(2 ** (-1 / 3), rel=0.03)


def test_lateral_forcing_gain(base):
    strong = run(lateral_forcing_gain=2.0)
    off = run(lateral_forcing_gain=0.0)
    assert np.all(off.lateral_force_n == 0.0)
    # F = gain min(F_0, F_max): at most gain F_max, reached once the swing has grown
    F_max = base.lateral.F_max
    assert np.max(np.abs(base.lateral_force_n)) <= F_max * (1 + 1e-9)
    assert np.max(np.abs(strong.lateral_force_n)) == pytest.approx(2.0 * F_max, rel=0.005)
    assert stats(strong).sigma_y > stats(base).sigma_y > stats(off).sigma_y


def test_tether_stiffness_stretch(base):
    r = run(tether_stiffness_EA=3.0e4)
    nodes = lambda X: np.vstack([[0, 0, 0], X[:27].reshape(-1, 3)])  # noqa: E731
    stretch = lambda X: np.sum(np.linalg.norm(np.diff(nodes(X), axis=0), axis=1))  # noqa: E731
    # the 9 lower elements stretch by T / EA each: the softer tether stretches 6.55e4/3e4 more
    s0 = stretch(base.X0) - 0.9 * L
    s1 = stretch(r.X0) - 0.9 * L
    assert s1 / s0 == pytest.approx(6.55e4 / 3.0e4, rel=0.01)


def test_added_mass_moves_omega_n(base):
    r = run(added_mass_C_a=1.0)
    m = (1.229 * 22.45 * 9.81 - 136.5) / 9.81
    assert r.lateral.omega_n == pytest.approx(math.sqrt(136.5 / ((m + 1.229 * 22.45) * L)))
    assert r.lateral.omega_n < base.lateral.omega_n


def test_tension_time_offset(base):
    r = simulate_segment(SimConfig(effects=Effects(tension_time_offset_s=0.3)), L, 30.0, SEED)
    ts = loadcell_tension(r, np.random.default_rng(0), noise_n=0.0)
    assert ts.t_s[0] == pytest.approx(0.4)  # the first stamp whose reading is in the run
    assert ts.tension_n == pytest.approx(np.interp(ts.t_s - 0.3, r.t_s, r.tension_top_n))


def test_position_noise(base):
    r = simulate_segment(SimConfig(effects=Effects(position_noise_sigma_m=0.1)), L, 60.0, SEED)
    noisy = rover_enu(r, np.random.default_rng(1))
    clean = rover_enu(
        simulate_segment(SimConfig(effects=Effects(position_noise_sigma_m=0.0)), L, 60.0, SEED),
        np.random.default_rng(1),
    )
    d = np.concatenate([noisy.east_m - clean.east_m, noisy.up_m - clean.up_m])
    assert np.std(d) == pytest.approx(0.1, rel=0.05)
    assert noisy.sigma_m == 0.02  # the file keeps saying 0.02 m


def test_wind_direction_meander(base):
    r = run(wind_direction_meander_sigma_theta_deg=10.0, wind_direction_meander_tau_s=30.0)
    beta = r.W[3]
    assert np.std(beta) > math.radians(1.0)
    # the vanes see it exactly (same anemometer streams), speeds do not change
    assert np.array_equal(r.anemometers.speed_mps, base.anemometers.speed_mps)
    np.testing.assert_allclose(
        r.anemometers.direction_deg - base.anemometers.direction_deg,
        np.degrees(beta[None, : r.anemometers.t_s.size]).repeat(3, axis=0),
        atol=1e-9,
    )
    # the static start is the baseline's rotated by the initial meander (wind heading -beta)
    iA = 54
    b0 = beta[0]
    assert math.atan2(-r.X0[iA + 1], r.X0[iA]) == pytest.approx(b0, abs=1e-6)
    # one realisation per flight: a later segment continues the same process
    later = simulate_segment(
        SimConfig(
            effects=Effects(
                wind_direction_meander_sigma_theta_deg=10.0, wind_direction_meander_tau_s=30.0
            )
        ),
        L,
        20.0,
        seed=99,
        t0_s=100.0,
        flight_seed=SEED,
    )
    k = int(round(100.0 / r.wind_dt_s))
    assert later.W[3][:50] == pytest.approx(beta[k : k + 50], abs=1e-12)
