"""The diagnosis's summary statistics: the slow-swing correlations and the segments' mean
directions that show a meander."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy import signal, stats

from datas.diagnose.summaries import (
    _block_corr_z,
    _block_means,
    _direction_offsets_t,
    _l_kurtosis,
    direction_offsets_test,
    flight_summaries,
)
from datas.sim.config import SimConfig
from datas.sim.effect_names import effects_from_page_params
from datas.sim.output import FlightSpec, flight_in_memory, simulate_flight


def test_block_means_average_each_block_and_leave_empty_ones_nan():
    t = np.array([0.0, 1.0, 2.0, 10.5, 11.0, 35.0])
    x = np.array([1.0, 2.0, 3.0, 10.0, 20.0, 99.0])
    m = _block_means(t, x, np.array([0.0, 10.0, 20.0, 30.0]))
    np.testing.assert_allclose(m[:2], [2.0, 15.0])
    assert np.isnan(m[2])  # nothing in [20, 30); 35 s is past the last edge


def test_block_correlation_is_the_fisher_z_of_the_sample_correlation():
    rng = np.random.default_rng(5)
    common = rng.normal(size=400)
    a = common + rng.normal(size=400)
    b = common + rng.normal(size=400)
    r = np.corrcoef(a, b)[0, 1]
    assert _block_corr_z(a, b) == pytest.approx(np.arctanh(r))
    assert np.arctanh(r) == pytest.approx(np.arctanh(0.5), abs=0.12)  # half the variance shared
    assert _block_corr_z(a[:5], b[:5]) is None  # too few blocks for a correlation
    assert _block_corr_z(np.ones(20), b[:20]) is None  # a flat series has none


@pytest.fixture(scope="module")
def meander_pair():
    """One 45 m segment of 5 minutes, the same seed without and with a strong meander."""
    spec = FlightSpec(lengths_m=(45.0,), segment_s=300.0, truth_rate_hz=0.0)
    out = {}
    for name, settings in (
        ("base", {}),
        ("meander", {"wind_direction_meander": {"sigma_theta": 20.0, "tau": 150.0}}),
    ):
        cfg = SimConfig(effects=effects_from_page_params(settings))
        df = flight_summaries(flight_in_memory(simulate_flight(cfg, spec, 11), truth=False))
        out[name] = dict(zip(df["key"], df["value"], strict=True))
    return out


def test_a_meander_makes_the_vanes_and_the_aerostat_swing_together(meander_pair):
    base, meander = meander_pair["base"], meander_pair["meander"]
    for key in ("45m/y~vanes/block_corr_z", "45m/vanes~vanes/block_corr_z"):
        # independent turbulence at every vane and at the aerostat: no correlation to speak
        # of; a wandering direction that all of them follow: a strong one
        assert abs(base[key]) < 0.6, key
        assert meander[key] > 0.7, key
        assert meander[key] > base[key] + 0.5, key


def _vanes(table: np.ndarray, per_segment: int, block_s: float = 50.0) -> tuple[list, list]:
    """Vanes reading ``table[vane, block]`` deg throughout each block of ``block_s``, and
    segments of ``per_segment`` blocks each."""
    t = np.arange(table.shape[1] * block_s)
    k = (t // block_s).astype(int)
    vanes = [SimpleNamespace(t_dir_s=t, direction_deg=row[k] % 360.0) for row in table]
    seg_s = per_segment * block_s
    segs = [
        SimpleNamespace(start_s=j * seg_s, end_s=(j + 1) * seg_s, length_m=15.0 * (j + 1))
        for j in range(table.shape[1] // per_segment)
    ]
    return vanes, segs


def _by_hand(x: np.ndarray, per_segment: int) -> np.ndarray:
    """The two-way layout's t-ratios (vane x block), cube root of their mean square."""
    V, J = x.shape
    resid = x - x.mean(0) - x.mean(1)[:, None] + x.mean()
    se = np.sqrt(np.sum(resid**2) / ((V - 1) * (J - 1)) / V)
    t = (x.mean(0) - x.mean()) / se
    return np.mean(t.reshape(-1, per_segment) ** 2, axis=1) ** (1.0 / 3.0)


def test_direction_offsets_are_t_ratios_free_of_the_vanes_bias_and_error_size():
    rng = np.random.default_rng(8)
    offset = np.repeat([-3.0, 0.5, 2.5], 2)  # three segments' common direction, about north
    x = offset[None, :] + 0.4 * rng.standard_normal((3, 6))  # 3 vanes' own errors
    vanes, segs = _vanes(359.0 + x, per_segment=2)
    t = _direction_offsets_t(vanes, segs, block_s=50.0)
    assert list(t) == [15.0, 30.0, 45.0]
    np.testing.assert_allclose(list(t.values()), _by_hand(x, 2), rtol=1e-9)  # across north
    assert t[15.0] > 5.0 ** (2 / 3)  # a 3 deg swing against errors of a few tenths
    # a vane set 6 deg off reads the same; so does a flight whose errors are all twice
    biased = _direction_offsets_t(*_vanes(359.0 + x + [[6.0], [0.0], [0.0]], 2), 50.0)
    np.testing.assert_allclose(list(biased.values()), list(t.values()), rtol=1e-9)
    doubled = _direction_offsets_t(*_vanes(359.0 + 2.0 * x, 2), 50.0)
    np.testing.assert_allclose(list(doubled.values()), list(t.values()), rtol=1e-9)
    # blocks as long as the segments (the default): one t-ratio per segment
    whole = _direction_offsets_t(vanes, segs)
    np.testing.assert_allclose(
        list(whole.values()), _by_hand(x.reshape(3, 3, 2).mean(axis=2), 1), rtol=1e-9
    )
    assert _direction_offsets_t(vanes[:1], segs) == {}  # one vane: no error to compare with
    assert _direction_offsets_t(vanes, segs[:1]) == {}  # one block


@pytest.fixture(scope="module")
def meander_flights():
    """Three 2-minute segments, the same seed without and with a wandering direction."""
    spec = FlightSpec(segment_s=120.0, truth_rate_hz=0.0)
    out = {}
    for name, settings in (
        ("base", {}),
        ("meander", {"wind_direction_meander": {"sigma_theta": 12.0, "tau": 150.0}}),
    ):
        cfg = SimConfig(effects=effects_from_page_params(settings))
        flight = flight_in_memory(simulate_flight(cfg, spec, 4), truth=False)
        df = flight_summaries(flight)
        out[name] = df[df["statistic"] == "offset_t2_cbrt"]["value"].to_numpy() ** 1.5
        out[name + " test"] = direction_offsets_test(flight)
    return out


def test_a_meander_moves_the_segments_mean_directions_apart(meander_flights):
    # the baseline's direction is one for the flight: its segments' vane means differ by
    # the vanes' own sampling errors (|t| under about 3 over 25 blind flights of 3 x 5 min);
    # a wander of 12 deg with a time scale near the segments' moves them apart together
    base, meander = meander_flights["base"], meander_flights["meander"]
    assert len(base) == len(meander) == 3
    assert np.max(base) < 3.0
    assert np.max(meander) > 4.5
    assert np.max(meander) > 2.0 * np.max(base)


def test_the_vanes_exact_test_is_the_segments_f_and_finds_the_meander(meander_flights):
    from scipy import stats

    for name in ("base", "meander"):
        t, test = meander_flights[name], meander_flights[name + " test"]
        assert test.dof == (2, 4)  # 3 segments, 3 vanes
        assert test.F == pytest.approx(np.sum(t**2) / 2, rel=1e-9)  # the summaries' t-ratios
        assert test.p == pytest.approx(stats.f.sf(test.F, 2, 4), rel=1e-9)
    assert meander_flights["base test"].p > 0.05
    assert meander_flights["meander test"].p < 0.01


def test_coherences_do_not_depend_on_when_the_load_cell_samples():
    """Motion of 2 cm in 0.2-1.5 Hz at 10 Hz with 2 cm of white noise, against a 5 Hz
    tension that follows it: sampled on the positions' own instants or 0.137 s after them,
    the coherence must read the same. Plain interpolation averages the noise by an amount
    set by the phase (and folds the noise above 2.5 Hz into the band at coincident
    samples): Fisher z 1.12 against 1.36."""
    from scipy import signal

    from datas.diagnose.summaries import _coherences, _cross_spectra, _onto_grid

    rng = np.random.default_rng(3)
    fs, fs_t, n = 10.0, 5.0, 36000
    t = np.arange(n) / fs
    sos = signal.butter(4, [0.2, 1.5], btype="band", fs=fs, output="sos")
    motion = signal.sosfilt(sos, rng.standard_normal(n))
    motion *= 0.02 / motion.std()
    z = motion + 0.02 * rng.standard_normal(n)

    def coherence(offset: float, filtered: bool) -> float:
        grid = np.arange(offset, t[-1], 1 / fs_t)
        T = 100 * np.interp(grid, t, motion) + 0.2 * rng.standard_normal(len(grid))
        zt = _onto_grid(grid, 0.0, z, fs, fs_t) if filtered else np.interp(grid, t, z)
        return _coherences(_cross_spectra(T, zt, fs_t, 100.0), fs_t)[-1]  # the 0.3-1 Hz band

    same, midway = coherence(0.0, True), coherence(0.137, True)
    assert abs(same - midway) < 0.02 * same
    raw_same, raw_midway = coherence(0.0, False), coherence(0.137, False)
    assert raw_midway - raw_same > 0.15  # the defect this guards against


def _delayed(b: np.ndarray, fs: float, tau: float) -> np.ndarray:
    """``b`` late by ``tau`` (s), a fraction of a sample included (a Fourier shift)."""
    f = np.fft.rfftfreq(len(b), 1 / fs)
    return np.fft.irfft(np.fft.rfft(b) * np.exp(-2j * np.pi * f * tau), len(b))


def test_the_quadrature_coherency_of_a_delayed_copy_is_the_mean_sine_of_its_phase():
    """A tension late by tau on white motion: in each band the coherency is exp(i 2 pi f
    tau), so its quadrature part is the band's mean of sin(2 pi f tau), whatever the gain;
    and it moves smoothly with tau (a sixth of a sample moves it by under 0.07)."""
    from datas.diagnose.summaries import (
        QUADRATURE_BANDS_HZ,
        _cross_spectra,
        _quadrature_coherencies,
    )

    def quadrature(a, b, fs):
        return _quadrature_coherencies(_cross_spectra(a, b, fs, 100.0), fs)

    rng = np.random.default_rng(11)
    fs, n = 5.0, 9000  # 30 min of 5 Hz tension
    b = rng.standard_normal(n)
    for tau in (0.15, -0.3, 0.4):
        q = quadrature(40.0 * _delayed(b, fs, tau), b, fs)
        for (lo, hi), v in zip(QUADRATURE_BANDS_HZ, q, strict=True):
            f = np.linspace(lo, hi, 200)
            assert v == pytest.approx(np.mean(np.sin(2 * np.pi * f * tau)), abs=0.03)
    # a sweep of tau in sixths of a sample: each step moves it by what the sine moves,
    # never by a jump (the cross-correlation peak's lag moves in steps or changes side)
    taus = np.arange(0.1, 0.5, 0.2 / 6)
    q = np.array([quadrature(_delayed(b, fs, t), b, fs) for t in taus])
    want = np.array(
        [
            [
                np.mean(np.sin(2 * np.pi * np.linspace(lo, hi, 200) * t))
                for lo, hi in QUADRATURE_BANDS_HZ
            ]
            for t in taus
        ]
    )
    assert np.max(np.abs(np.diff(q, axis=0) - np.diff(want, axis=0))) < 0.02
    # independent series: near 0 in every band (a few hundredths of sampling error)
    q = quadrature(rng.standard_normal(n), b, fs)
    assert np.max(np.abs(q)) < 0.1
    # the top band lies above the Nyquist frequency of slower tension: no value
    assert quadrature(b[::2], b[::2], fs / 2)[-1] is None


def test_the_l_kurtosis_knows_its_shapes_and_scatters_near_gaussian_where_gusts_skew_the_moment():
    """tau_4 of a Gaussian record is 0.123 and of a sinusoid -0.079 (Hosking 1990). Over
    10 min records of red noise (10 s correlation), the moment kurtosis scatters with a
    skewness near 2 (a record's largest excursion sets it), tau_4 near 0.4; a 30 s gust of
    3.5 sd moves the moment kurtosis by 2 of its sd, tau_4 by 1.2 of its own."""
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 600.0, 0.2)
    assert _l_kurtosis(rng.standard_normal(200_000)) == pytest.approx(0.1226, abs=0.003)
    assert _l_kurtosis(np.sin(2 * np.pi * t / 7.3)) == pytest.approx(-0.079, abs=0.003)
    assert _l_kurtosis(np.full(100, 3.0)) is None
    k, tau, dk, dtau = [], [], [], []
    for _ in range(150):
        x = signal.lfilter([1.0], [1.0, -np.exp(-0.2 / 10.0)], rng.standard_normal(t.size))
        x /= x.std()
        gust = x + 3.5 * np.exp(-0.5 * ((t - 400.0) / 8.0) ** 2)
        k.append(stats.kurtosis(x))
        tau.append(_l_kurtosis(x))
        dk.append(stats.kurtosis(gust) - k[-1])
        dtau.append(_l_kurtosis(gust) - tau[-1])
    assert stats.skew(k) > 1.3
    assert abs(stats.skew(tau)) < 0.8
    assert np.mean(dk) / np.std(k) > 1.4 * np.mean(dtau) / np.std(tau)
