"""The sampling errors of the conditions a diagnosis configures from a recording's tower."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from datas.diagnose.simsource import Nuisance, _member_config, stationary_errors
from datas.postproc.wind import fit_shear_exponent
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
