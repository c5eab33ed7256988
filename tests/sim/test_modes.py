"""`datas modes`: the linear model's subsystems, Table 5, mode shapes, linear vs nonlinear."""

from __future__ import annotations

import json

import numpy as np
import pytest

from datas.sim.linear import linearize
from datas.sim.modes import (
    DEFAULT_PERTURBATIONS,
    linear_vs_nonlinear,
    modal_analysis,
    mode_shape,
    modes_config,
    pendulum_modes,
    perturbation_sizes,
    split_subsystems,
    subsystem_indices,
)
from tests.sim.test_cli import run_cli


@pytest.fixture(scope="module")
def report():
    return modal_analysis()  # Table 5: L = 45 m, U = 1 m/s uniform, n = 10


def test_modes_cli_reproduces_table5(tmp_path, capsys):
    rc, out, err = run_cli(
        ["modes", "--length", "45", "--wind", "1", "--json", "-", "--out", str(tmp_path)], capsys
    )
    assert rc == 0, err
    doc = json.loads(out)  # stdout is the JSON alone, the listing went to stderr
    assert "PASS: all" in err and "FAIL" not in err
    assert doc["passed"] and doc["case"]["table5_case"]
    sub = doc["subsystems"]
    assert (sub["longitudinal_order"], sub["lateral_order"]) == (42, 24)
    assert sub["cross_block_max"] <= 1e-6 * sub["jacobian_max"]
    ev = doc["eigenvalues"]
    assert (ev["count"], ev["oscillatory_pairs"], ev["real"]) == (66, 32, 2)
    assert ev["max_real_part"] <= 1e-6
    rows = {r["key"]: r for r in doc["table5"]}
    # the baseline page: frequencies within 3 % of its ranges, damping within 0.02
    assert 0.97 * 7.28 <= rows["axial"]["ours"] <= 1.03 * 7.31
    assert 0.97 * 21.05 <= rows["string_1"]["ours"] <= 1.03 * 21.14
    assert 0.97 * 41.45 <= rows["string_2"]["ours"] <= 1.03 * 42.28
    assert rows["pendulum_x"]["ours"] == pytest.approx(0.322, rel=0.03)
    assert rows["zeta_x"]["ours"] == pytest.approx(0.383, abs=0.02)
    assert rows["zeta_y"]["ours"] == pytest.approx(0.191, abs=0.02)
    assert rows["axial"]["subsystem"] == "longitudinal"
    assert rows["zeta_y"]["subsystem"] == "lateral"
    # closed forms and the paper's columns
    assert rows["axial"]["analytic"] == pytest.approx(np.sqrt(6.55e4 / (45 * 27.47)), rel=1e-3)
    assert rows["string_1"]["analytic"] == pytest.approx(21.14, rel=0.01)
    assert rows["zeta_x"]["analytic"] == pytest.approx(0.363, abs=0.002)  # eq. 9
    assert rows["zeta_y"]["analytic"] == pytest.approx(0.181, abs=0.002)
    assert (rows["axial"]["paper_simulated"], rows["axial"]["paper_analytical"]) == (7.31, 7.28)
    assert all(r["passed"] for r in doc["table5"])
    assert doc["linear_vs_nonlinear"]["passed"]
    assert (tmp_path / "mode_shapes.png").stat().st_size > 10_000
    assert (tmp_path / "linear_vs_nonlinear.png").stat().st_size > 10_000


def test_subsystems_partition_the_state():
    for n in (3, 10, 20):
        lon, lat = subsystem_indices(n)
        assert (len(lon), len(lat)) == (4 * n + 2, 2 * n + 4)
        assert sorted(lon + lat) == list(range(6 * n + 6))


def test_cross_blocks_vanish_and_blocks_keep_the_eigenvalues(report):
    sub = report.subsystems
    assert sub.orders == (42, 24)
    assert sub.cross_max <= 1e-6 * sub.A_max
    assert sub.eig_mismatch < 1e-6
    assert (len(sub.long_modes), sub.long_real.size) == (21, 0)  # 21 longitudinal modes
    assert (len(sub.lat_modes), sub.lat_real.size) == (11, 2)  # 12 lateral, yaw neutral
    assert np.allclose(sub.lat_real, 0.0, atol=1e-9)
    # Flight 9's wind and shear: the equilibrium stays in the x-z plane, the split holds
    sub9 = split_subsystems(linearize(modes_config(4.55, 0.11), 30.0))
    assert sub9.cross_max <= 1e-6 * sub9.A_max and sub9.eig_mismatch < 1e-6


def test_four_lowest_modes_as_fig15(report):
    long_names = [report.name_of(m) for m in report.subsystems.long_modes[:4]]
    lat_names = [report.name_of(m) for m in report.subsystems.lat_modes[:4]]
    assert long_names == ["pendulum (in-wind)", "rocking", "axial spring", "string 1"]
    assert lat_names == ["pendulum (cross-wind)", "rocking", "string 1", "string 2"]
    nodes0, shape, cg = mode_shape(report.lin, report.subsystems.lat_modes[3])
    assert nodes0.shape == shape.shape == (11, 3)
    assert np.all(shape[0] == 0) and np.max(np.abs(shape)) == pytest.approx(1.0)
    assert np.allclose(shape[:, [0, 2]], 0.0, atol=1e-9)  # a lateral mode moves along y only
    y = shape[1:-1, 1]
    assert np.sum(np.diff(np.sign(y)) != 0) == 1  # the second harmonic has one inner node


def test_linear_follows_nonlinear(report):
    check = linear_vs_nonlinear(lin=report.lin)
    assert check.duration_s == pytest.approx(2 * 2 * np.pi / 0.3215, rel=0.01)
    assert [r.state for r in check.responses] == list(DEFAULT_PERTURBATIONS)
    sizes = {r.state: r.size for r in check.responses}
    assert sizes["x"] == sizes["y"] == 0.01 and sizes["phi"] == 1e-3
    assert 1e-4 < sizes["z"] < 1e-3  # capped: along the tether 1 cm is not small
    for r in check.responses:
        assert r.rel_rms < 0.02, (r.state, r.rel_rms)
        assert r.linear[0] == pytest.approx(r.nonlinear[0], abs=1e-12)
    assert check.passed


def test_the_difference_is_second_order():
    """Along the tether the difference shrinks with the perturbation's square: nonlinearity of
    the model (the top element's tension), not an error of the linearisation."""
    lin = linearize(modes_config(1.0), 45.0)
    big, small = (
        linear_vs_nonlinear(
            lin=lin, perturbations={"z": h}, periods=1.0, tension_fraction=np.inf
        ).responses[0]
        for h in (0.01, 0.001)
    )
    assert big.size == 0.01 and big.rel_rms > 0.05  # 1 cm: ~146 N on a 137 N tension
    assert big.rel_rms / small.rel_rms == pytest.approx(10.0, rel=0.1)
    assert perturbation_sizes(lin, {"z": 0.01})["z"] < 0.001


def test_overdamped_pendulum_at_high_wind():
    r = modal_analysis(45.0, 8.0, 10, 0.11)
    assert not r.table5_case
    px, py = pendulum_modes(r.lin, r.subsystems)
    assert px is not None and px.zeta > 1.0 and px.omega_d == 0.0  # over-damped in-wind
    rows = {row.key: row for row in r.rows}
    assert rows["zeta_x"].passed is None  # the paper's figures are not checked off Table 5
    assert r.passed
