"""The linear model about the equilibrium (Table 5) and RK4's stable step."""

from __future__ import annotations

import numpy as np
import pytest

from datas.sim import Model, SimConfig, resolve, rk4_stable_step, static_equilibrium
from datas.sim.integrator import rk4_amplification, rk4_limit
from datas.sim.linear import linearize, rk4_stable_step_jacobian


@pytest.fixture(scope="module")
def lin():
    return linearize()  # L = 45 m, U = 1 m/s uniform, n = 10


def test_eigenvalue_count_and_stability(lin):
    assert lin.eigenvalues.size == 66
    assert len(lin.oscillatory) == 32
    assert lin.real.size == 2 and np.allclose(lin.real, 0.0, atol=1e-9)  # yaw: neutral
    assert lin.max_real_part() <= 1e-6


def test_table5_modes(lin):
    px, py = lin.pendulum()
    assert px.omega == pytest.approx(0.322, abs=0.02)
    assert px.zeta == pytest.approx(0.383, abs=0.02)
    assert py.zeta == pytest.approx(0.191, abs=0.02)
    ax = lin.axial()
    assert 7.28 * 0.97 <= ax.omega <= 7.31 * 1.03
    # analytic axial mode sqrt(EA / (L m_e)) = 7.28 rad/s
    assert ax.omega == pytest.approx(np.sqrt(6.55e4 / (45.0 * 27.47)), rel=0.01)
    s1, s2 = lin.string_modes(2)
    assert 21.05 * 0.97 <= s1.omega <= 21.14 * 1.03
    assert 41.45 * 0.97 <= s2.omega <= 42.28 * 1.03
    rock = lin.rocking()
    assert rock and all(abs(m.omega - 5.13) < 0.05 and m.zeta < 0.01 for m in rock)


def test_split_adds_up():
    res = resolve(SimConfig(), 30.0)
    m = Model(res)
    X = static_equilibrium(m) + 1e-3 * np.random.default_rng(0).standard_normal(res.n * 6 + 6)
    assert m.f_explicit(X) + m.f_implicit(X) == pytest.approx(m.f(X), rel=1e-12, abs=1e-9)


@pytest.mark.parametrize("L, page", [(15.0, 8.5e-5), (30.0, 6.4e-4), (45.0, 9.2e-4)])
def test_stable_step(L, page):
    h_j = rk4_stable_step_jacobian(SimConfig(), L)
    assert h_j == pytest.approx(page, rel=0.03)
    assert rk4_stable_step(resolve(SimConfig(), L)) == pytest.approx(h_j, rel=0.01)


def test_rk4_limit_closed_forms():
    assert rk4_limit(np.array([-1.0])) == pytest.approx(2.785293, rel=1e-5)  # real axis
    assert rk4_limit(np.array([1j])) == pytest.approx(2 * np.sqrt(2), rel=1e-5)  # imaginary
    assert rk4_amplification(-2.785293) == pytest.approx(1.0, abs=1e-5)
