"""Wind synthesis: sigma_u and the von Karman spectra (Welch), the meander process."""

from __future__ import annotations

import math
from functools import partial

import numpy as np
import pytest
from scipy.signal import welch

from datas.sim.environment import (
    L_u_esdu,
    S_u,
    S_v,
    U_mean,
    gauss_markov,
    random_phase_series,
)

DT = 0.05
SIGMA, LU, U = 1.0, 100.0, 5.0


def test_power_law_and_length_scale():
    assert U_mean(39.0, 4.55, 0.11) == pytest.approx(4.55 * 3.9**0.11)
    assert U_mean(0.01, 4.55, 0.11) == U_mean(0.1, 4.55, 0.11)  # floored at 0.1 m
    assert L_u_esdu(39.0, 0.03) == pytest.approx(25 * 39.0**0.35 * 0.03**-0.063)
    assert L_u_esdu(39.0) == pytest.approx(112.5, abs=0.2)


@pytest.fixture(scope="module")
def series():
    rng = np.random.default_rng(11)
    u = [
        random_phase_series(partial(S_u, sigma_u=SIGMA, L_u=LU, U=U), 3600, DT, rng)
        for _ in range(6)
    ]
    v = [
        random_phase_series(partial(S_v, sigma_v=0.78, L_v=0.5 * LU, U=U), 3600, DT, rng)
        for _ in range(6)
    ]
    return np.array(u)[:, :-1], np.array(v)[:, :-1]


def test_sigma_u_reproduced(series):
    u, v = series
    # the series' variance is the spectrum integrated over its resolved band (1/T .. 10 Hz),
    # within 2 % of sigma_u^2 for a 3600 s period; deterministic amplitudes: exact per record
    assert np.std(u, axis=1) == pytest.approx(np.full(6, SIGMA), rel=0.02)
    assert np.std(v, axis=1) == pytest.approx(np.full(6, 0.78), rel=0.02)
    assert abs(np.mean(u)) < 0.02


def test_a_record_mean_scatters_as_a_stationary_process():
    # a period of 8 records: a record's mean is not zero by construction: its
    # variance is S(0) / (2 T) (1 - T / P) for a spectrum flat over 1 / T (L / U = 20 s,
    # T = 1200 s: S falls 2 % by f = 1 / T); 300 records, sd of the estimate 8 %
    rng = np.random.default_rng(5)
    T, dt = 1200.0, 0.2
    psd = partial(S_u, sigma_u=SIGMA, L_u=LU, U=U)
    means = [random_phase_series(psd, T, dt, rng, period_factor=8).mean() for _ in range(300)]
    expected = psd(0.0) / (2 * T) * (1 - 1 / 8)
    assert np.var(means) == pytest.approx(expected, rel=0.25)
    # the default, periodic on its record, has none of it
    flat = [random_phase_series(psd, T, dt, rng)[:-1].mean() for _ in range(20)]
    assert np.max(np.abs(flat)) < 1e-9


@pytest.mark.parametrize("which", ["u", "v"])
def test_von_karman_shape_welch(series, which):
    x = series[0] if which == "u" else series[1]
    f, P = welch(x, fs=1 / DT, nperseg=8192, axis=1)
    P = P.mean(axis=0)
    S = S_u(f, SIGMA, LU, U) if which == "u" else S_v(f, 0.78, 0.5 * LU, U)
    edges = np.logspace(np.log10(0.01), np.log10(5.0), 9)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        band = (f >= lo) & (f < hi)
        assert P[band].mean() / S[band].mean() == pytest.approx(1.0, rel=0.06), (lo, hi)


def test_spectra_shapes_differ():
    # S_v has its peak away from zero frequency; S_u is monotonic
    f = np.logspace(-4, 1, 400)
    su, sv = S_u(f, 1.0, 100.0, 5.0), S_v(f, 1.0, 100.0, 5.0)
    assert np.all(np.diff(su) < 0)
    assert np.argmax(f * sv) > 0 and sv[0] == pytest.approx(4 * 100 / 5.0, rel=1e-3)


def test_gauss_markov_sigma_and_correlation():
    rng = np.random.default_rng(2)
    tau, sigma, dt = 10.0, 0.2, 0.5
    x = np.array([gauss_markov(sigma, tau, 40000, dt, rng) for _ in range(8)])
    assert np.std(x) == pytest.approx(sigma, rel=0.04)
    k = int(tau / dt)
    r = np.mean(x[:, :-k] * x[:, k:]) / np.var(x)
    assert r == pytest.approx(math.exp(-1.0), abs=0.03)
    assert np.all(gauss_markov(0.0, tau, 10, dt, rng) == 0.0)


def test_the_wind_params_period_reaches_the_aerostat_and_the_vanes():
    # WindParams.period_factor 2: the aerostat's u', v' and each vane's reading have record
    # means of variance S(0) / (2 T) (1 - T / P) (here within 35 %, 60 segments); periodic
    # (the default) they have none
    from datas.sim.config import SimConfig, WindParams, resolve
    from datas.sim.environment import Streams, anemometer_inputs, wind_inputs

    T, dt, z_a = 600.0, 0.2, 28.0
    means: dict[float, list[np.ndarray]] = {1.0: [], 2.0: []}
    for pf in means:
        res = resolve(SimConfig(wind=WindParams(period_factor=pf)), 30.0)
        for seed in range(60 if pf > 1 else 5):
            st = Streams.from_seed(seed, 1)
            W = wind_inputs(res, z_a, T, dt, st, period_factor=pf)[:2, :-1]
            beta = np.zeros(W.shape[1] + 1)
            vane = anemometer_inputs(res, (10.0,), T, dt, st, beta, 0.0, True, pf)
            d = np.radians(vane.direction_deg[0, :-1])
            means[pf].append(np.r_[W.mean(axis=1), np.arctan2(np.sin(d), np.cos(d)).mean()])
    assert np.max(np.abs(np.array(means[1.0])[:, :2])) < 1e-9
    res = resolve(SimConfig(), 30.0)
    U_za = U_mean(z_a, res.U_ref, res.m_shear)
    sigma_u = res.I * res.U_ref
    L_u = L_u_esdu(z_a)
    S0 = S_u(np.array([0.0]), sigma_u, L_u, U_za)[0]
    var = np.var(np.array(means[2.0]), axis=0, ddof=1)
    assert var[0] == pytest.approx(S0 / (2 * T) * 0.5, rel=0.35)
    S0_v = S_v(np.array([0.0]), 0.78 * sigma_u, 0.5 * L_u, U_za)[0]
    assert var[1] == pytest.approx(S0_v / (2 * T) * 0.5, rel=0.35)
    U10, L10 = res.U_ref, 0.5 * L_u_esdu(10.0)
    S0_10 = S_v(np.array([0.0]), 0.78 * sigma_u, L10, U10)[0]
    assert var[2] == pytest.approx(S0_10 / (2 * T) * 0.5 / U10**2, rel=0.35)
    assert WindParams().period_factor == 1.0


@pytest.mark.parametrize("bad", [0.5, float("nan"), 100.0])
def test_a_nonsense_period_is_refused_by_name(bad):
    from datas.errors import ConfigError
    from datas.sim.config import WindParams

    with pytest.raises(ConfigError, match="period_factor"):
        WindParams(period_factor=bad)
