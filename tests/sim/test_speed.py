"""Cost budgets of one step (as KiteModels' bench3: a slowdown fails like a bug).

Budgets are generous (about 8x what the kernels take on one core) for shared CI machines.
"""

from __future__ import annotations

import time

import numpy as np

from datas.sim import Model, SimConfig, resolve, static_equilibrium
from datas.sim import kernels as kn


def _time_steps(run, dt: float, n_steps: int) -> float:
    res = resolve(SimConfig(), 45.0)
    m = Model(res)
    X = static_equilibrium(m)
    out = np.zeros((n_steps + 2, kn.O_SIZE))
    nodes = np.zeros((n_steps + 2, 0))
    args = (dt, 1, m.P, m.W, out, nodes, 1, np.zeros(10), np.zeros(kn.RS_SIZE), np.zeros(3))
    run(X.copy(), 0, 10, *args)  # compiled already or now
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        assert run(X.copy(), 0, n_steps, *args) == kn.ST_OK
        best = min(best, (time.perf_counter() - t0) / n_steps)
    return best


def test_rk4_step_budget():
    # 4 right-hand sides of ~0.6 us each, plus the recording every step here
    assert _time_steps(kn.run_rk4, 5e-4, 20000) < 25e-6


def test_imex_step_budget():
    # 4 explicit evaluations, 3 implicit stages of ~3 Newton iterations, one factorisation
    assert _time_steps(kn.run_imex, 5e-3, 5000) < 80e-6
