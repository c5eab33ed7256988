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
