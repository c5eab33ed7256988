"""The sampling errors of the conditions a diagnosis configures from a recording's tower."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from datas.diagnose.simsource import Nuisance, _member_config
from datas.postproc.wind import fit_shear_exponent
from datas.sim.config import SimConfig
from datas.sim.environment import L_u_esdu, S_u, U_mean, random_phase_series

HEIGHTS = (3.0, 5.0, 10.0)


def test_thirty_minutes_scatter_as_the_notes_say():
    # diagnosis-notes.md: over a 30-minute flight m scatters by about +-0.03, U10 by about 3 %
    n = Nuisance.for_duration(1800.0)
    assert n.m == pytest.approx(0.03, rel=0.2)
    assert n.U_ref_rel == pytest.approx(0.03, rel=0.2)
    # a reading high at 10 m steepens the fit: the two errors are correlated
    assert 0.6 < n.corr_U_m < 0.85
    # a quarter of the record: twice the sd (the mean of a stationary process)
    q = Nuisance.for_duration(450.0)
    assert q.U_ref_rel / n.U_ref_rel == pytest.approx(2.0, rel=0.1)


def test_a_tower_that_ran_between_segments_knows_more():
    split = Nuisance.for_recording(4.55, 0.22, 0.11, HEIGHTS, [300.0] * 3)
    whole = Nuisance.for_recording(4.55, 0.22, 0.11, HEIGHTS, [1090.0])
    assert whole.U_ref_rel < split.U_ref_rel and whole.m < split.m
    # one anemometer: no fit of m, its default carried with a wide error, uncorrelated
    one = Nuisance.for_recording(4.55, 0.22, 0.11, (10.0,), [300.0] * 3)
    assert one.U_ref_rel == pytest.approx(split.U_ref_rel, rel=1e-9)
    assert one.m == 0.05 and one.corr_U_m == 0.0


def test_the_errors_agree_with_simulated_towers():
    # 200 towers of three 300 s segments, the page's anemometers (3, 5, 10 m, each its own
    # realisation), fitted as the analysis fits them; the synthesis keeps 7/8 of the mean's
    # variance (its period is 8 records). sd of an sd from 200 draws: 5 %
    rng = np.random.default_rng(3)
    U, I, m0, dt, T = 4.55, 0.22, 0.11, 0.2, 300.0
    errs = []
    for _ in range(200):
        means = []
        for h in HEIGHTS:
            U_h = float(U_mean(h, U, m0))
            psd = partial(S_u, sigma_u=I * U, L_u=L_u_esdu(h), U=U_h)
            means.append(
                U_h + np.mean([random_phase_series(psd, T, dt, rng).mean() for _ in "abc"])
            )
        m, _ = fit_shear_exponent(list(HEIGHTS), means)
        errs.append((means[2] / U - 1.0, m - m0))
    e = np.array(errs)
    n = Nuisance.for_recording(U, I, m0, HEIGHTS, [T] * 3)
    keep = np.sqrt(7 / 8)
    assert np.std(e[:, 0]) == pytest.approx(keep * n.U_ref_rel, rel=0.18)
    assert np.std(e[:, 1]) == pytest.approx(keep * n.m, rel=0.18)
    assert np.corrcoef(e.T)[0, 1] == pytest.approx(n.corr_U_m, abs=0.12)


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
