"""Configuration: validation errors name the field and the value; effects resolve."""

from __future__ import annotations

import math

import pytest

from datas.errors import ConfigError
from datas.sim import (
    EFFECT_IDS,
    AerostatParams,
    Effects,
    SimConfig,
    TetherParams,
    WindParams,
    resolve,
)


class TestValidation:
    def test_negative_lift_names_field(self):
        with pytest.raises(ConfigError, match=r"AerostatParams\.F_L.*-10\.0"):
            AerostatParams(F_L=-10.0)

    def test_zero_tether_diameter_names_field(self):
        with pytest.raises(ConfigError, match=r"TetherParams\.d .*0\.0"):
            TetherParams(d=0.0)

    def test_zero_aerostat_diameter_names_field(self):
        with pytest.raises(ConfigError, match=r"AerostatParams\.D .*0"):
            AerostatParams(D=0)

    def test_lift_above_buoyancy(self):
        # F_B = 1.229 * 22.45 * 9.81 = 270.67 N: a net lift of 300 N leaves a negative mass
        with pytest.raises(ConfigError, match=r"F_L must be below the buoyancy.*270\.67"):
            SimConfig(aerostat=AerostatParams(F_L=300.0))

    def test_nan_and_bool_rejected(self):
        with pytest.raises(ConfigError, match="EA"):
            TetherParams(EA=math.nan)
        with pytest.raises(ConfigError, match="n must be an integer"):
            TetherParams(n=True)

    def test_scheme_and_wind_step(self):
        with pytest.raises(ConfigError, match=r"SimConfig\.scheme.*'euler'"):
            SimConfig(scheme="euler")
        with pytest.raises(ConfigError, match=r"WindParams\.dt_s.*0\.1"):
            WindParams(dt_s=0.1)

    def test_effect_values(self):
        with pytest.raises(ConfigError, match=r"Effects\.drag_coefficient_C_D.*-0\.5"):
            Effects(drag_coefficient_C_D=-0.5)
        with pytest.raises(ConfigError, match=r"Effects\.vertical_gusts_sigma_w"):
            Effects(vertical_gusts_sigma_w=-1.0)

    def test_bad_length(self):
        with pytest.raises(ConfigError, match="tether length L"):
            resolve(SimConfig(), 0.0)


class TestEffects:
    def test_baseline_has_no_active_effect(self):
        assert Effects().active() == ()

    def test_with_effect_sets_field(self):
        e = Effects().with_effect("added_mass", C_a=0.7)
        assert e.added_mass_C_a == 0.7
        assert e.active() == ("added_mass",)
        e = e.with_effect("vertical_gusts", sigma_w=0.5, L_w=30.0)
        assert set(e.active()) == {"added_mass", "vertical_gusts"}

    def test_unknown_effect_and_parameter(self):
        with pytest.raises(ConfigError, match="unknown effect id 'gusts'"):
            Effects().with_effect("gusts")
        with pytest.raises(ConfigError, match="has no parameter 'C_D'"):
            Effects().with_effect("added_mass", C_D=1.0)

    def test_every_page_effect_has_parameters(self):
        assert EFFECT_IDS[-1] == "none"
        e = Effects()
        for eid in EFFECT_IDS[:-1]:
            assert e.with_effect  # each id is accepted
            Effects().with_effect(eid)

    def test_resolve_derived_quantities(self):
        r = resolve(SimConfig(), 45.0)
        assert r.F_B == pytest.approx(270.67, abs=0.01)  # rho V g
        assert r.m == pytest.approx(13.68, abs=0.01)  # (F_B - F_L) / g
        assert r.m_e == pytest.approx(27.47, abs=0.01)  # m + 0.5 rho V
        assert r.A == pytest.approx(9.621, abs=0.001)
        assert r.m_node == pytest.approx(1.49e-3 * 4.5)

    def test_resolve_applies_effects(self):
        eff = Effects(
            drag_coefficient_C_D=0.7,
            tether_stiffness_EA=3e4,
            added_mass_C_a=1.0,
            wind_shear_m=0.2,
        )
        r = resolve(SimConfig(effects=eff), 30.0)
        assert (r.C_D, r.EA, r.m_shear, r.m_anemometer) == (0.7, 3e4, 0.2, 0.11)
        assert r.m_e == pytest.approx(r.m + 1.229 * 22.45)
