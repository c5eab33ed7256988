"""Each force function against its closed form (baseline page, "Aerostat" and "Tether")."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from datas.sim import Model, SimConfig, resolve, state_index
from datas.sim.body import aerostat_drag, body_point, buoyancy_moment, rotation_matrix
from datas.sim.integrator import lateral_coefficients
from datas.sim.line import element_drag, element_tension, tether_forces

RHO = 1.229
EA, BA = 6.55e4, 30.0


class TestElementTension:
    def test_spring(self):
        l0 = 1.5
        T = element_tension([0, 0, 0], [0, 0, 1.01 * l0], [0, 0, 0], [0, 0, 0], l0, EA, BA)
        assert T == pytest.approx(EA * 0.01, rel=1e-12)

    def test_spring_and_dashpot(self):
        # stretching at 0.2 m/s: d(eps)/dt = 0.2 / l0
        T = element_tension(
            [0, 0, 0], [3.0, 0, 4.0 * 1.0], [0, 0, 0], [0.12, 0, 0.16], 4.99, EA, BA
        )
        eps = (5.0 - 4.99) / 4.99
        assert T == pytest.approx(EA * eps + BA * 0.2 / 4.99, rel=1e-12)

    def test_slack_is_zero_even_when_stretching(self):
        T = element_tension([0, 0, 0], [0, 0, 0.99], [0, 0, 0], [0, 0, 5.0], 1.0, EA, BA)
        assert T == 0.0

    def test_direction_independent(self):
        a = element_tension([1, 2, 3], [1, 2, 3 + 1.02], [0, 0, 0], [0, 0, 0], 1.0, EA, BA)
        b = element_tension([1, 2, 3], [1 + 1.02, 2, 3], [0, 0, 0], [0, 0, 0], 1.0, EA, BA)
        assert a == pytest.approx(b, rel=1e-12)


class TestElementDrag:
    d, C_dn = 1.5e-3, 1.2

    def test_cross_flow(self):
        f = element_drag(
            [0, 0, 0], [0, 0, 2.0], [0, 0, 0], [0, 0, 0], [5.0, 0, 0], RHO, 1.2, 1.5e-3
        )
        assert f == pytest.approx([0.5 * RHO * 1.2 * 1.5e-3 * 2.0 * 25.0, 0, 0], rel=1e-12)

    def test_axial_flow_has_no_drag(self):
        f = element_drag([0, 0, 0], [2.0, 0, 0], [0, 0, 0], [0, 0, 0], [5.0, 0, 0], RHO, 1.2, 1e-3)
        assert np.allclose(f, 0.0, atol=1e-15)

    def test_oblique_flow_normal_part_only(self):
        # element at 45 deg in x-z, wind along x: v_n = U/sqrt(2) along (1, 0, -1)/sqrt(2)
        U, l = 4.0, math.sqrt(2.0)
        f = element_drag([0, 0, 0], [1, 0, 1], [0, 0, 0], [0, 0, 0], [U, 0, 0], RHO, 1.2, 1e-3)
        mag = 0.5 * RHO * 1.2 * 1e-3 * l * (U / math.sqrt(2)) ** 2
        assert f == pytest.approx(mag * np.array([1, 0, -1]) / math.sqrt(2), rel=1e-12)

    def test_moving_element_sees_relative_wind(self):
        f = element_drag([0, 0, 0], [0, 0, 1], [5, 0, 0], [5, 0, 0], [5.0, 0, 0], RHO, 1.2, 1e-3)
        assert np.allclose(f, 0.0)


class TestTetherForces:
    def test_taut_vertical_line_uniform_wind(self):
        # uniform wind (m = 0), vertical line stretched 1 %: interior nodes balanced in z,
        # each free node carries a whole element's drag, the confluence point half of one
        cfg = SimConfig(wind=replace(SimConfig().wind, U_ref=3.0, m=0.0))
        res = resolve(cfg, 30.0)
        n, l0 = res.n, res.l0
        z = 1.01 * l0 * np.arange(1, n + 1)
        nodes = np.stack([np.zeros(n - 1), np.zeros(n - 1), z[:-1]], axis=1)
        F, F_c, T = tether_forces(res, nodes, r_c=[0, 0, z[-1]])
        assert T == pytest.approx(np.full(n, EA * 0.01), rel=1e-10)
        drag = 0.5 * RHO * res.C_dn * res.d * 1.01 * l0 * 9.0
        assert F[:, 0] == pytest.approx(np.full(n - 1, drag), rel=1e-10)
        assert np.allclose(F[:, 2], 0.0, atol=1e-8)
        assert F_c == pytest.approx([0.5 * drag, 0.0, -EA * 0.01], rel=1e-10)


class TestBody:
    def test_rotation_is_zyx(self):
        R = rotation_matrix(0.1, 0.2, 0.3)
        c, s = np.cos, np.sin
        Rx = np.array([[1, 0, 0], [0, c(0.1), -s(0.1)], [0, s(0.1), c(0.1)]])
        Ry = np.array([[c(0.2), 0, s(0.2)], [0, 1, 0], [-s(0.2), 0, c(0.2)]])
        Rz = np.array([[c(0.3), -s(0.3), 0], [s(0.3), c(0.3), 0], [0, 0, 1]])
        assert R == pytest.approx(Rz @ Ry @ Rx, abs=1e-15)

    def test_body_point_velocity(self):
        # pitching at q about the CG: the point (0, 0, a) moves at q a along body x
        r, v = body_point([0, 0, 10], [0, 0, 0], [0, 0, 0], [0, 0.5, 0], -3.66)
        assert r == pytest.approx([0, 0, 10 - 3.66])
        assert v == pytest.approx([0.5 * -3.66, 0, 0])

    def test_buoyancy_moment_righting(self):
        th = 0.3
        M = buoyancy_moment([0.0, th, 0.0], 270.67, 0.52)
        assert M == pytest.approx([0.0, -0.52 * 270.67 * math.sin(th), 0.0], abs=1e-12)

    def test_drag_closed_form(self):
        F = aerostat_drag([3.0, 4.0, 0.0], RHO, 9.621, 0.56)
        assert F == pytest.approx(0.5 * RHO * 9.621 * 0.56 * 5.0 * np.array([3.0, 4.0, 0.0]))


def _slack_state(model: Model, euler=(0.0, 0.0, 0.0), cg_z=10.0) -> np.ndarray:
    """The aerostat at height cg_z with the tether's nodes on a short (slack) line."""
    res = model.res
    n = res.n
    R = rotation_matrix(*euler)
    cg = np.array([0.0, 0.0, cg_z])
    rc = cg + res.r_Tz * R[:, 2]
    nodes = np.outer(np.arange(1, n) / n, rc)
    return model.pack(nodes, cg, euler)


class TestAerostatRHS:
    """The compiled right-hand side of eqs. 6-7 against hand-computed forces and moments."""

    def test_buoyancy_moment_and_lift_in_rhs(self):
        cfg = SimConfig(wind=replace(SimConfig().wind, U_ref=0.0, turbulence=False))
        model = Model(resolve(cfg, 45.0))
        res = model.res
        th = 0.2
        X = _slack_state(model, (0.0, th, 0.0))
        assert np.all(model.tensions(X) == 0.0)  # slack tether
        dX = model.f(X)
        ix = state_index(res.n)
        dp, dq, dr = dX[ix["omega"]]
        assert dq == pytest.approx(-res.r_Bz * res.F_B * math.sin(th) / res.Iyy, rel=1e-12)
        assert dp == 0.0 and dr == 0.0
        du, dv, dw = dX[ix["vb"]]  # net lift F_L, vertical, seen in the tilted body frame
        assert du == pytest.approx(-math.sin(th) * res.F_L / res.m_e, rel=1e-12)
        assert dw == pytest.approx(math.cos(th) * res.F_L / res.m_e, rel=1e-12)

    def test_drag_force_and_moment_in_rhs(self):
        U = 3.0
        cfg = SimConfig(wind=replace(SimConfig().wind, U_ref=U, m=0.0, turbulence=False))
        model = Model(resolve(cfg, 45.0))
        res = model.res
        X = _slack_state(model)
        dX = model.f(X)
        ix = state_index(res.n)
        D = 0.5 * res.rho * res.A * res.C_D * U * U
        # the slack tether's nodes still feel drag, but none reaches the aerostat: its
        # confluence point gets half of element n's drag only
        Fc_drag = (
            0.5
            * 0.5
            * res.rho
            * res.C_dn
            * res.d
            * np.linalg.norm(X[ix["cg"]] + res.r_Tz * np.array([0, 0, 1]) - X[ix["node_r"]][-3:])
            * U
            * U
        )
        assert dX[ix["vb"]][0] * res.m_e == pytest.approx(D + Fc_drag, rel=1e-9)
        M_y = res.r_Dz * D + res.r_Tz * Fc_drag
        assert dX[ix["omega"]][1] * res.Iyy == pytest.approx(M_y, rel=1e-9)

    def test_lateral_force_in_rhs(self):
        cfg = SimConfig(wind=replace(SimConfig().wind, U_ref=0.0, turbulence=False))
        res = resolve(cfg, 45.0)
        lat = replace(lateral_coefficients(res, 40.0), enabled=True)
        model = Model(res, lateral=lat)
        X = _slack_state(model)
        t = math.pi / (2 * lat.omega_n)  # sin(omega_n t) = 1
        dX = model.f(X, t=t, amp=12.0)
        ix = state_index(res.n)
        assert dX[ix["vb"]][1] * res.m_e == pytest.approx(12.0, rel=1e-9)
        # at r_D = +0.52 m: M_x = -a F_y
        assert dX[ix["omega"]][0] * res.Ixx == pytest.approx(-res.r_Dz * 12.0, rel=1e-9)

    def test_lateral_coefficients_closed_form(self):
        res = resolve(SimConfig(), 45.0)
        lat = lateral_coefficients(res, 39.0)
        U = 4.55 * 3.9**0.11
        w = math.sqrt(136.5 / (res.m_e * 45.0))  # eq. 5
        zeta = RHO * res.A * U * 0.56 / (4 * res.m_e * w)  # eq. 9
        assert lat.omega_n == pytest.approx(w, rel=1e-12)
        assert lat.zeta_y == pytest.approx(zeta, rel=1e-12)
        assert lat.F_max == pytest.approx(0.5 * RHO * U**2 * res.A * 0.25, rel=1e-12)
        assert lat.F_max == pytest.approx(41.3, abs=0.1)  # the page: F_max = 41 N at 45 m
        # F_0 at the page's sigma_y = 5.5 m: "about 45 N"
        assert lat.F0_per_m * 5.51 == pytest.approx(45.0, abs=1.0)
