"""Static equilibrium against a hand-computed force balance; pendulum frequency (eq. 5)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from datas.sim import (
    LateralForceParams,
    Model,
    SimConfig,
    resolve,
    simulate_segment,
    state_index,
    static_equilibrium,
)
from datas.sim.body import rotation_matrix

RHO, A, C_D, F_L = 1.229, math.pi * 3.5**2 / 4, 0.56, 136.5


@pytest.fixture(scope="module")
def eq45():
    res = resolve(SimConfig(), 45.0)
    model = Model(res)
    return model, static_equilibrium(model)


class TestStatic:
    def test_force_balance_by_hand(self, eq45):
        model, X0 = eq45
        res = model.res
        ix = state_index(res.n)
        cg = X0[ix["cg"]]
        R = rotation_matrix(*X0[ix["euler"]])
        z_D = cg[2] + 0.52 * R[2, 2]
        D = 0.5 * RHO * A * C_D * (4.55 * (z_D / 10.0) ** 0.11) ** 2  # drag at U(z_D)
        assert 92.0 < D < 95.0  # 5.3 m/s at the aerostat: about 93 N without turbulence
        T = model.tensions(X0)
        # the aerostat at rest: the top element carries its drag and net lift (the half
        # drag of element n that also acts at r_T is below 0.1 N)
        assert T[-1] == pytest.approx(math.hypot(D, F_L), rel=2e-3)
        # the top element's angle from the vertical: tan = D / F_L
        top = X0[ix["cg"]] + res.r_Tz * R[:, 2] - X0[ix["node_r"]][-3:]
        assert top[0] / top[2] == pytest.approx(D / F_L, rel=3e-3)
        # the CG's angle from the winch: the same within the tether's sag and the body
        assert cg[0] / cg[2] == pytest.approx(D / F_L, rel=0.03)
        assert abs(cg[1]) < 1e-9 and np.allclose(X0[ix["node_v"]], 0.0)

    def test_winch_tension_less_by_tether_weight(self, eq45):
        model, X0 = eq45
        T = model.tensions(X0)
        weight = 1.49e-3 * 45.0 * 9.81  # 0.66 N, of which (n-1)/n on free nodes
        assert 0.0 < T[-1] - T[0] < weight
        assert np.all(np.diff(T) > 0)  # tension grows up the tether

    def test_residual_is_zero(self, eq45):
        model, X0 = eq45
        res = model.res
        dX = model.f(X0)
        ix = state_index(res.n)
        assert np.max(np.abs(dX[ix["node_v"]])) * res.m_node < 1e-6
        assert np.max(np.abs(dX[ix["vb"]])) * res.m_e < 1e-6

    def test_stretch(self, eq45):
        model, X0 = eq45
        T = model.tensions(X0)
        res = model.res
        # each element stretched by T / EA
        nodes = np.vstack([[0, 0, 0], X0[: 3 * (res.n - 1)].reshape(-1, 3)])
        l = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
        assert l == pytest.approx(res.l0 * (1 + T[:-1] / res.EA), rel=1e-9)

    def test_yaw_neutral(self, eq45):
        model, X0 = eq45
        ix = state_index(model.res.n)
        assert model.f(X0)[ix["omega"]][2] == 0.0


def test_pendulum_frequency_eq5():
    """Wind off, a small lateral swing: omega near eq. 5, and equal to the two-degree-of-freedom
    pendulum of a rigid body (confluence point 3.66 m below the CG, buoyancy 0.52 m above it)
    on a massless tether of length L."""
    L = 45.0
    wind = replace(SimConfig().wind, U_ref=0.0, turbulence=False)
    cfg = SimConfig(wind=wind, lateral=LateralForceParams(enabled=False))
    res = resolve(cfg, L)
    model = Model(res)
    X0 = static_equilibrium(model)
    # rotate the whole (vertical) equilibrium about the winch's x axis by 0.01 rad
    a = 0.01
    Rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ix = state_index(res.n)
    X = X0.copy()
    X[ix["node_r"]] = (X0[ix["node_r"]].reshape(-1, 3) @ Rx.T).ravel()
    X[ix["cg"]] = Rx @ X0[ix["cg"]]
    X[ix["euler"]] = [a, 0.0, 0.0]
    r = simulate_segment(cfg, L, 80.0, 0, X_start=X)
    y = r.cg_m[:, 1]
    t = r.t_s
    s = np.sign(y)
    i = np.nonzero(s[1:] != s[:-1])[0]
    tc = t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])  # zero crossings
    omega = math.pi / np.mean(np.diff(tc))
    omega_eq5 = math.sqrt(res.F_L / (res.m_e * L))  # 0.3323 rad/s
    assert omega == pytest.approx(omega_eq5, rel=0.04)
    # two-DOF rigid pendulum, small angles: M q'' + K q = 0 with q = (tether angle, tilt)
    aT, aB = -res.r_Tz, res.r_Bz
    M = np.array(
        [[res.m_e * L**2, res.m_e * L * aT], [res.m_e * L * aT, res.m_e * aT**2 + res.Ixx]]
    )
    K = np.diag([res.F_L * L, res.F_L * aT + res.F_B * aB])
    w2 = np.linalg.eigvals(np.linalg.solve(M, K)).real
    assert omega == pytest.approx(math.sqrt(w2.min()), rel=0.005)
    assert math.sqrt(w2.max()) == pytest.approx(5.13, abs=0.05)  # the rocking mode
