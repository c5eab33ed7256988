"""The sampling errors of the conditions a diagnosis configures from a recording's tower."""

from __future__ import annotations

from dataclasses import replace
from functools import partial

import numpy as np
import pytest

from datas.diagnose.simsource import (
    Nuisance,
    _member_config,
    intensity_estimate_ratio,
    pooled_intensity,
    stationary_errors,
)
from datas.postproc.wind import WindStats, fit_shear_exponent
from datas.sim.config import SimConfig
from datas.sim.environment import L_u_esdu, S_u, U_mean, random_phase_series

HEIGHTS = (3.0, 5.0, 10.0)


def test_thirty_minutes_of_a_stationary_wind_scatter_as_the_notes_say():
    # diagnosis-notes.md: over a 30-minute flight m scatters by about +-0.03, U10 by about 3 %
    sd_U, sd_m, corr = stationary_errors(4.55, 0.22, 0.11, HEIGHTS, [600.0] * 3)
    assert sd_m == pytest.approx(0.03, rel=0.2)
    assert sd_U == pytest.approx(0.03, rel=0.2)
    # a reading high at 10 m steepens the fit: the two errors are correlated
    assert 0.6 < corr < 0.85
    # a quarter of the record: twice the sd (the mean of a stationary process)
    assert stationary_errors(4.55, 0.22, 0.11, HEIGHTS, [150.0] * 3)[0] / sd_U == pytest.approx(
        2.0, rel=0.1
    )


def test_the_nuisance_covers_both_syntheses():
    n = Nuisance.for_recording(4.55, 0.22, 0.11, HEIGHTS, [300.0] * 3)
    sd_U, sd_m, corr = stationary_errors(4.55, 0.22, 0.11, HEIGHTS, [300.0] * 3)
    # at least 3/4 of a stationary process's, and at least this simulator's own (2.25 %,
    # 0.021 for 3 x 5 min) widened by 25 %
    assert n.U_ref_rel >= 0.75 * sd_U - 1e-12 and n.m >= 0.75 * sd_m - 1e-12
    assert n.U_ref_rel >= 1.25 * 0.0225 * 0.95 and n.m >= 1.25 * 0.021 * 0.95
    assert n.corr_U_m == corr
    # a tower that ran between the segments knows more
    whole = Nuisance.for_recording(4.55, 0.22, 0.11, HEIGHTS, [1090.0])
    assert whole.U_ref_rel < n.U_ref_rel and whole.m < n.m
    # one anemometer: no fit of m, its default carried with a wide error, uncorrelated
    sd_U1, sd_m1, corr1 = stationary_errors(4.55, 0.22, 0.11, (10.0,), [300.0] * 3)
    assert sd_U1 == pytest.approx(sd_U, rel=0.05) and sd_m1 == 0.05 and corr1 == 0.0


def test_the_errors_agree_with_simulated_towers():
    # 200 towers of three 300 s segments, the page's anemometers (3, 5, 10 m, each its own
    # realisation), fitted as the analysis fits them; a synthesis with a period of 8 records
    # keeps 7/8 of the mean's variance. sd of an sd from 200 draws: 5 %
    rng = np.random.default_rng(3)
    U, I, m0, dt, T = 4.55, 0.22, 0.11, 0.2, 300.0
    errs = []
    for _ in range(200):
        means = []
        for h in HEIGHTS:
            U_h = float(U_mean(h, U, m0))
            psd = partial(S_u, sigma_u=I * U, L_u=L_u_esdu(h), U=U_h)
            segments = [random_phase_series(psd, T, dt, rng, period_factor=8) for _ in range(3)]
            means.append(U_h + np.mean([x.mean() for x in segments]))
        m, _ = fit_shear_exponent(list(HEIGHTS), means)
        errs.append((means[2] / U - 1.0, m - m0))
    e = np.array(errs)
    sd_U, sd_m, corr = stationary_errors(U, I, m0, HEIGHTS, [T] * 3)
    keep = np.sqrt(7 / 8)
    assert np.std(e[:, 0]) == pytest.approx(keep * sd_U, rel=0.18)
    assert np.std(e[:, 1]) == pytest.approx(keep * sd_m, rel=0.18)
    assert np.corrcoef(e.T)[0, 1] == pytest.approx(corr, abs=0.12)


def test_members_draw_correlated_conditions():
    n = Nuisance(U_ref_rel=0.04, m=0.05, I_rel=0.1, corr_U_m=0.75)
    cfg = SimConfig()
    w = np.array(
        [
            (c.wind.U_ref, c.wind.m, c.wind.I)
            for c in (_member_config(cfg, n, seed) for seed in range(2000))
        ]
    )
    assert np.std(w[:, 0] / cfg.wind.U_ref) == pytest.approx(0.04, rel=0.1)
    assert np.std(w[:, 1]) == pytest.approx(0.05, rel=0.1)
    assert np.corrcoef(w[:, 0], w[:, 1])[0, 1] == pytest.approx(0.75, abs=0.05)
    assert abs(np.corrcoef(w[:, 0], w[:, 2])[0, 1]) < 0.1
    # the same seed, the same draw (common random numbers across candidate effects)
    assert _member_config(cfg, n, 7) == _member_config(cfg, n, 7)


def test_a_conditions_shift_moves_a_member_by_its_sampling_errors():
    """The engine's nuisance directions: the same draw (the same seed), shifted by one
    standard deviation of one condition, the others untouched."""
    n = Nuisance(U_ref_rel=0.04, m=0.03, I_rel=0.05, corr_U_m=0.7)
    cfg = SimConfig()
    w0 = _member_config(cfg, n, 7).wind
    wU = _member_config(cfg, n, 7, {"U_ref": 1.0}).wind
    wm = _member_config(cfg, n, 7, {"m": 1.0}).wind
    wI = _member_config(cfg, n, 7, {"I": 1.0}).wind
    assert wU.U_ref - w0.U_ref == pytest.approx(0.04 * cfg.wind.U_ref)
    assert (wU.m, wU.I) == (w0.m, w0.I)
    assert wm.m - w0.m == pytest.approx(0.03) and wm.U_ref == w0.U_ref
    assert wI.I - w0.I == pytest.approx(0.05 * cfg.wind.I) and wI.U_ref == w0.U_ref


def _tower_wind(rng: np.random.Generator, period_factor: float, T: float = 300.0) -> WindStats:
    """The wind statistics of one tower of the page (3, 5, 10 m, each height its own
    realisation of sigma_u = I U_ref) over three segments of ``T``, as the analysis makes them."""
    U, I, m0, dt = 4.55, 0.22, 0.11, 0.2
    means, sigmas = {}, {}
    for h in HEIGHTS:
        U_h = float(U_mean(h, U, m0))
        psd = partial(S_u, sigma_u=I * U, L_u=L_u_esdu(h), U=U_h)
        u = U_h + np.concatenate(
            [random_phase_series(psd, T, dt, rng, period_factor=period_factor) for _ in range(3)]
        )
        means[h], sigmas[h] = float(u.mean()), float(u.std(ddof=1))
    m, _ = fit_shear_exponent(list(HEIGHTS), list(means.values()))
    return WindStats(
        u10_mps=means[10.0],
        sigma_u10_mps=sigmas[10.0],
        intensity=sigmas[10.0] / means[10.0],
        direction_deg=None,
        sigma_direction_deg=None,
        shear_exponent=m,
        mean_speed_by_height=means,
        reference_height_m=10.0,
        sigma_speed_by_height=sigmas,
    )


@pytest.mark.parametrize("period_factor", [2.0, 8.0])
def test_every_anemometer_s_sd_pools_into_a_better_intensity(period_factor):
    # 150 towers of 3 x 5 min: the configured sigma_u (I U10) from the three heights against
    # the 10 m anemometer's alone (both corrected for the short record). Syntheses of a
    # period of twice the record (bench.pageflight's) and of eight (nearly stationary); a
    # synthesis periodic on the record reads every sd exactly. sd of an sd from 150
    # draws: 6 %; of a mean: sd / 12
    rng = np.random.default_rng(11)
    ten, pooled = [], []
    for _ in range(150):
        w = _tower_wind(rng, period_factor)
        true = 0.22 * 4.55 / w.u10_mps  # the intensity the tower's own U10 implies
        ten.append(np.log(w.intensity / intensity_estimate_ratio(900.0) / true))
        pooled.append(np.log(pooled_intensity(w, 900.0) / true))
    # at most 2/3 of the single anemometer's scatter (measured: 0.59 and 0.53)
    assert np.std(pooled) < 0.67 * np.std(ten)
    # biased no more than the 10 m one (the correction for the record's missing low band
    # is this simulator's; a longer period misses less: +0.6 and +2.2 %, against 0.0, +3.0 %)
    assert abs(np.mean(pooled)) < max(abs(np.mean(ten)), 0.01) + 0.005
    if period_factor == 2.0:  # the nuisance the ensemble then draws covers the error
        n = Nuisance.for_recording(4.55, 0.22, 0.11, HEIGHTS, [300.0] * 3, pooled_I=True)
        assert np.sqrt(np.mean(np.square(pooled))) < n.I_rel
        assert n.I_rel < Nuisance.for_recording(4.55, 0.22, 0.11, HEIGHTS, [300.0] * 3).I_rel


def test_one_anemometer_s_intensity_is_the_reference_one_s():
    w = _tower_wind(np.random.default_rng(5), 1.0)
    one = replace(w, sigma_speed_by_height={10.0: w.sigma_u10_mps})
    assert pooled_intensity(one, 900.0) == w.intensity / intensity_estimate_ratio(900.0)


def test_members_of_a_recording_see_a_wind_longer_than_their_record():
    # a recording is a window of a longer process: the members configured from it repeat
    # their wind after two segments (a member's means then scatter as a window's), unless
    # asked otherwise; the simulator's own default stays periodic on the record
    from pathlib import Path

    from datas.diagnose.simsource import RECORD_PERIOD_FACTOR, configure_from_recording
    from datas.postproc import analyze

    a = analyze(Path(__file__).parents[2] / "fixtures" / "flight9-demo.mcap")
    assert configure_from_recording(a)[0].wind.period_factor == RECORD_PERIOD_FACTOR == 2.0
    assert configure_from_recording(a, period_factor=1.0)[0].wind.period_factor == 1.0
    assert SimConfig().wind.period_factor == 1.0
