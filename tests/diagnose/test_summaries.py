"""The diagnosis's summary statistics: the slow-swing correlations that show a meander."""

from __future__ import annotations

import numpy as np
import pytest

from datas.diagnose.summaries import _block_corr_z, _block_means, flight_summaries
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


def test_coherences_do_not_depend_on_when_the_load_cell_samples():
    """Motion of 2 cm in 0.2-1.5 Hz at 10 Hz with 2 cm of white noise, against a 5 Hz
    tension that follows it: sampled on the positions' own instants or 0.137 s after them,
    the coherence must read the same. Plain interpolation averages the noise by an amount
    set by the phase (and folds the noise above 2.5 Hz into the band at coincident
    samples): Fisher z 1.12 against 1.36."""
    from scipy import signal

    from datas.diagnose.summaries import _coherences, _onto_grid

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
        return _coherences(T, zt, fs_t, 100.0)[-1]  # the 0.3-1 Hz band

    same, midway = coherence(0.0, True), coherence(0.137, True)
    assert abs(same - midway) < 0.02 * same
    raw_same, raw_midway = coherence(0.0, False), coherence(0.137, False)
    assert raw_midway - raw_same > 0.15  # the defect this guards against
