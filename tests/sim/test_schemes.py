"""Time schemes: RK4 and IMEX agree; the kernels run without numba; determinism; errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from datas.errors import SimulationError
from datas.sim import SimConfig, TetherParams, create_time_scheme, simulate_segment
from datas.sim import kernels as kn
from datas.sim.config import resolve
from datas.sim.run import _failure


def test_rk4_and_imex_agree_on_the_same_case():
    """30 s at 15 m, same seed: trajectories agree to a few mm, tension to 0.15 N (0.04 N
    RMS, a fifth of the load cell's noise; at H = 0.5 / omega_T it was 0.07 N and 0.02 N)."""
    a = simulate_segment(SimConfig(scheme="imex"), 15.0, 30.0, seed=7)
    b = simulate_segment(SimConfig(scheme="rk4"), 15.0, 30.0, seed=7)
    assert a.dt_s > 50 * b.dt_s  # the point of the fast scheme
    assert np.max(np.abs(a.cg_m - b.cg_m)) < 1e-4
    assert np.max(np.abs(a.euler_rad - b.euler_rad)) < 1e-4
    dT = a.tension_top_n - b.tension_top_n
    assert np.max(np.abs(dT)) < 0.15
    assert np.sqrt(np.mean(dT**2)) < 0.05
    assert np.std(a.tension_top_n) > 1.0  # not a trivial case


def test_schemes_by_name():
    assert create_time_scheme("rk4").run is kn.run_rk4
    assert create_time_scheme("imex").run is kn.run_imex
    with pytest.raises(SimulationError, match="unknown time scheme 'euler'"):
        create_time_scheme("euler")


_NOJIT = r"""
import json, sys
from dataclasses import replace
import numpy as np
from datas.sim import SimConfig, TetherParams, simulate_segment
out = {}
for scheme in ("imex", "rk4"):
    dt = 0.005 if scheme == "imex" else 2e-3
    cfg = SimConfig(scheme=scheme, tether=TetherParams(n=3), dt_s=dt)
    r = simulate_segment(cfg, 45.0, 0.1, seed=1)
    out[scheme] = [r.cg_m[-1].tolist(), float(r.tension_top_n[-1])]
print(json.dumps(out))
"""


def test_kernels_without_jit_match():
    """The same tiny case with NUMBA_DISABLE_JIT=1 (pure Python) gives the same numbers."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    p = subprocess.run(
        [sys.executable, "-c", _NOJIT], env=env, capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 0, p.stderr
    nojit = json.loads(p.stdout.strip().splitlines()[-1])
    for scheme in ("imex", "rk4"):
        cfg = SimConfig(
            scheme=scheme, tether=TetherParams(n=3), dt_s=0.005 if scheme == "imex" else 2e-3
        )
        r = simulate_segment(cfg, 45.0, 0.1, seed=1)
        assert r.cg_m[-1] == pytest.approx(nojit[scheme][0], abs=1e-10)
        assert r.tension_top_n[-1] == pytest.approx(nojit[scheme][1], abs=1e-7)


def test_determinism(short_run_15):
    again = simulate_segment(SimConfig(), 15.0, 200.0, seed=3)
    assert np.array_equal(again.cg_m, short_run_15.cg_m)
    assert np.array_equal(again.tension_top_n, short_run_15.tension_top_n)
    assert np.array_equal(again.anemometers.speed_mps, short_run_15.anemometers.speed_mps)
    other = simulate_segment(SimConfig(), 15.0, 200.0, seed=4)
    assert not np.allclose(other.cg_m[-1], short_run_15.cg_m[-1])


def test_progress_callback():
    calls = []
    simulate_segment(SimConfig(), 45.0, 50.0, seed=0, progress=lambda d, t: calls.append((d, t)))
    assert [c[0] for c in calls] == [20.0, 40.0, 50.0]
    assert all(c[1] == 50.0 for c in calls)


def test_output_grid(short_run_15):
    r = short_run_15
    assert r.t_s[0] == 0.0 and r.t_s[-1] == pytest.approx(200.0)
    assert np.allclose(np.diff(r.t_s), 0.02)
    assert r.cg_m.shape == (r.t_s.size, 3)
    # the run starts from the static equilibrium
    assert r.cg_m[0] == pytest.approx(r.X0[6 * 9 : 6 * 9 + 3])
    assert 0.02 / r.dt_s == pytest.approx(round(0.02 / r.dt_s))


def test_nan_is_reported_with_time_and_node():
    res = resolve(SimConfig(), 15.0)
    X = np.zeros(66)
    X[4] = np.nan  # y of node 2
    info = np.zeros(3)
    ring, rs = np.zeros(10), np.zeros(kn.RS_SIZE)
    from datas.sim.integrator import Model

    m = Model(res)
    out = np.zeros((3, kn.O_SIZE))
    st = kn.run_rk4(X, 0, 2, 1e-4, 1, m.P, m.W, out, np.zeros((3, 0)), 1, ring, rs, info)
    assert st == kn.ST_NAN and info[0] == pytest.approx(1e-4)
    err = _failure(st, info, res, "rk4", 1e-4)
    assert "t = 0.0001 s" in str(err) and "position of tether node 1" in str(err)
    # the index names the state
    for i, where in [
        (4, "position of tether node 2"),
        (30, "velocity of tether node 2"),
        (56, "aerostat state z"),
        (65, "aerostat state r"),
    ]:
        assert where in str(_failure(kn.ST_NAN, np.array([1.0, i, 0.0]), res, "rk4", 1e-4))


def test_x_start_checked():
    with pytest.raises(Exception, match="X_start must be 66 finite values"):
        simulate_segment(SimConfig(), 15.0, 1.0, seed=0, X_start=np.zeros(5))


def test_n_elements_other_than_ten():
    r = simulate_segment(SimConfig(tether=TetherParams(n=5)), 30.0, 10.0, seed=0)
    assert r.X0.size == 36 and np.all(np.isfinite(r.cg_m))


def test_a_step_whose_newton_fails_is_taken_again_in_sub_steps():
    """A strong lateral force (gain 5) on a 15 m tether (an ensemble member of a blind case):
    some steps' implicit stages do not converge at the full step (before the retry this run
    failed at t = 268.5 s); each is taken again as sub-steps and the run goes on."""
    from dataclasses import replace

    from datas.sim.config import WindParams
    from datas.sim.effect_names import effects_from_page_params

    wind = WindParams(U_ref=4.482083292272399, I=0.21415923727714561, m=0.0843409236129021)
    cfg = replace(
        SimConfig(wind=wind), effects=effects_from_page_params({"lateral_forcing": {"gain": 5.0}})
    )
    r = simulate_segment(cfg, 15.0, 420.0, seed=2989689681)
    assert r.split_steps > 0
    assert np.all(np.isfinite(r.cg_m)) and r.t_s[-1] == pytest.approx(420.0)
    assert np.all(r.tension_top_n >= 0.0)


def test_a_step_that_fails_in_sub_steps_too_is_taken_by_rk4():
    """A 15 m member of a diagnosis under strong vertical gusts (sigma_w 1.835 m/s): the
    tether goes slack but for its top element, which the page's tension snaps from 0 to
    BA d(eps)/dt as it comes taut; some steps' implicit stages have no solution even at an
    eighth of the step (before the RK4 fallback this run failed at t = 268.8 s). RK4 at 0.6
    of its stable step takes those steps; the whole run (RK4 alone: tension SD 46.26 N over
    t >= 120 s, z within 0.1 mm of this run's) goes on."""
    from dataclasses import replace

    from datas.sim.config import WindParams
    from datas.sim.effect_names import effects_from_page_params

    wind = WindParams(U_ref=4.599991265610474, I=0.2181535968402262, m=0.16890021781599746)
    gusts = effects_from_page_params({"vertical_gusts": {"sigma_w": 1.835, "L_w": 20.0}})
    cfg = replace(SimConfig(wind=wind), effects=gusts)
    r = simulate_segment(cfg, 15.0, 420.0, seed=1357972451, flight_seed=1006)
    assert r.rk4_steps > 0 and r.split_steps >= r.rk4_steps
    assert np.all(np.isfinite(r.cg_m)) and r.t_s[-1] == pytest.approx(420.0)
    assert np.all(r.tension_top_n >= 0.0)
    assert np.std(r.tension_top_n[r.t_s >= 120.0]) == pytest.approx(46.26, rel=0.01)
