"""`datas diagnose --paper`'s recording: Flight 9's Table 4 moments as summary statistics."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from datas.diagnose.paper import load_paper_case, paper_data_path
from datas.errors import ConfigError

pytestmark = pytest.mark.skipif(
    not paper_data_path().exists(), reason="../shared/paper/paper-data.toml not present"
)


def test_table_4_becomes_eight_statistics_a_segment_with_the_cg_above_the_antenna():
    case = load_paper_case()
    assert case.lengths_m == (15.0, 30.0, 45.0)
    assert len(case.recorded) == 24
    r = case.recorded
    # Table 4, 30 m: x -13.35, z 29.26 (antenna), sigma_y 6.72, T 180.0 +- 48.0 N
    assert r["30m/x/mean_m"] == -13.35
    assert r["30m/z/mean_m"] == pytest.approx(29.26 + 1.23)
    assert r["30m/y/log_sigma"] == pytest.approx(math.log10(6.72))
    assert r["30m/tension/mean_n"] == 180.0
    assert r["30m/tension/log_sigma"] == pytest.approx(math.log10(48.0))
    # the angle seen from the CG: tan theta scaled by z / (z + 1.23)
    assert math.tan(r["30m/geometry/mean_angle_rad"]) == pytest.approx(
        math.tan(0.47) * 29.26 / 30.49
    )
    assert not any("/y/mean_m" in k for k in r.index)  # depends on the vane's error
    assert case.conditions["U_ref"] > 0 and case.conditions["m"] == pytest.approx(0.11)


def test_the_suspect_sigma_z_at_45_m_is_table_2s_unless_asked():
    assert load_paper_case().recorded["45m/z/log_sigma"] == pytest.approx(math.log10(2.49))
    printed = load_paper_case(sigma_z_45_as_printed=True).recorded["45m/z/log_sigma"]
    assert printed == pytest.approx(math.log10(6.22))


def test_a_missing_table_is_a_one_line_error_naming_the_file(tmp_path: Path):
    with pytest.raises(ConfigError, match=r"nowhere\.toml: paper-data\.toml not found"):
        load_paper_case(tmp_path / "nowhere.toml")
