"""`datas analyze` on flights with a known answer."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from datas.postproc import AnalysisConfig, analyze
from datas.postproc.drag import natural_frequency_hz
from datas.postproc.wind import circular_mean_deg, circular_std_deg, fit_shear_exponent
from tests.postproc.synthetic import GEOM, Synthetic, write

SEGMENT_KEYS = {
    "tether_length_m",
    "start_gpst_s",
    "duration_s",
    "x_m",
    "y_m",
    "z_m",
    "sigma_x_m",
    "sigma_y_m",
    "sigma_z_m",
    "tether_angle_rad",
    "wind_at_aerostat_mps",
    "drag_force_n",
    "cd",
    "reynolds",
    "a_star",
    "fn_hz",
    "reduced_velocity",
    "transverse_peak_hz",
    "tension_mean_n",
    "tension_sigma_n",
    "axial_peak_hz",
}
WIND_KEYS = {
    "u10_mps",
    "sigma_u10_mps",
    "intensity",
    "direction_deg",
    "sigma_direction_deg",
    "shear_exponent",
}


def _flight(tmp_path, name: str, **kw):
    path = tmp_path / f"{name}.mcap"
    write(path, Synthetic(**kw))
    return path


@pytest.fixture(scope="module")
def static_flight(tmp_path_factory):
    path = tmp_path_factory.mktemp("a") / "static.mcap"
    s = write(path, Synthetic(y_amp_m=1.5))
    return path, s


class TestKnownGeometry:
    def test_cd_is_recovered_with_the_antenna_correction(self, static_flight):
        path, s = static_flight
        a = analyze(path)
        assert [seg.tether_length_m for seg in a.segments] == [15.0, 30.0, 45.0]
        for seg in a.segments:
            # no turbulence: the corrected estimate is the truth within 3 % (the target)
            assert seg.cd_corrected == pytest.approx(s.C_D, rel=0.03)
            # eq. 3 from the antenna less a vertical offset reads low (the antenna swings
            # toward the winch as the aerostat tilts)
            assert seg.cd < seg.cd_corrected
            eq = s.truth[seg.tether_length_m]
            assert seg.wind_at_aerostat_mps == pytest.approx(eq["U"], rel=0.01)

    def test_eq3_is_exact_when_the_antenna_hangs_below_the_cg(self, tmp_path):
        s = write(tmp_path / "f.mcap", Synthetic(tilt_antenna=False, lengths=(30.0,)))
        seg = analyze(tmp_path / "f.mcap").segments[0]
        eq = s.truth[30.0]
        alpha_line = np.arctan2(eq["cg"][0], eq["cg"][1])
        assert seg.tether_angle_rad == pytest.approx(alpha_line, abs=1e-6)
        assert seg.drag_force_n == pytest.approx(GEOM.F_L * np.tan(alpha_line), rel=1e-6)

    def test_wind_frame_signs_and_statistics(self, static_flight):
        path, s = static_flight
        a = analyze(path)
        for seg in a.segments:
            eq = s.truth[seg.tether_length_m]
            assert seg.x_m < 0  # blown downwind: negative x, as in Table 4
            assert seg.x_m == pytest.approx(-(eq["antenna"][0]), abs=1e-3)
            assert abs(seg.y_m) < 0.05
            assert seg.sigma_y_m == pytest.approx(1.5 / np.sqrt(2), rel=0.02)
            assert seg.a_star == pytest.approx(np.sqrt(2) * seg.sigma_y_m / 3.5)
            assert seg.sigma_x_m < 0.01 and seg.sigma_z_m < 0.01
            assert seg.tension_mean_n == pytest.approx(eq["T"])

    def test_transverse_peak_at_the_forcing_frequency(self, static_flight):
        path, _ = static_flight
        for seg in analyze(path).segments:
            assert seg.fn_hz == pytest.approx(natural_frequency_hz(GEOM, seg.tether_length_m))
            bin_hz = seg.spectrum_y.bin_hz
            assert abs(seg.transverse_peak_hz - seg.fn_hz) <= bin_hz
        assert natural_frequency_hz(GEOM, 45.0) == pytest.approx(0.0529, abs=2e-4)  # toml

    def test_wind_statistics(self, static_flight):
        path, s = static_flight
        w = analyze(path).wind
        assert w.u10_mps == pytest.approx(s.U10)
        assert w.shear_exponent == pytest.approx(s.m, abs=1e-9)
        assert w.direction_deg == pytest.approx(s.direction_deg)
        assert w.sigma_direction_deg == pytest.approx(0.0, abs=1e-3)

    def test_json_has_the_stable_keys(self, static_flight, tmp_path):
        path, _ = static_flight
        doc = analyze(path).to_json()
        assert {"flight", "wind", "cd_mean", "segments"} <= set(doc)
        assert WIND_KEYS <= set(doc["wind"])
        for seg in doc["segments"]:
            assert SEGMENT_KEYS <= set(seg)
        json.dumps(doc, allow_nan=False)

    def test_geodetic_positions_give_the_same_answer(self, tmp_path):
        a = analyze(_flight(tmp_path, "g", geodetic=True, lengths=(30.0,)))
        b = analyze(_flight(tmp_path, "e", lengths=(30.0,)))
        assert a.position_source == "/gnss/rover/position"
        sa, sb = a.segments[0], b.segments[0]
        for k in ("x_m", "y_m", "z_m", "tether_angle_rad", "cd"):
            assert getattr(sa, k) == pytest.approx(getattr(sb, k), abs=1e-4)


class TestSegmentation:
    def test_a_flight_without_events_is_segmented_like_one_with_them(self, tmp_path):
        kw = dict(gust_sigma=0.5, y_amp_m=2.0, duration_s=240.0)
        a = analyze(_flight(tmp_path, "e", **kw))
        b = analyze(_flight(tmp_path, "n", events=False, **kw))
        assert [s.source for s in b.segments] == ["detected"] * 3
        assert [s.tether_length_m for s in b.segments] == [15.0, 30.0, 45.0]
        for sa, sb in zip(a.segments, b.segments, strict=True):
            assert abs(sb.start_gpst_s - sa.start_gpst_s) < 15
            assert abs(sb.duration_s - sa.duration_s) < 30
            assert sb.cd == pytest.approx(sa.cd, rel=0.02)
            assert sb.sigma_y_m == pytest.approx(sa.sigma_y_m, rel=0.05)


class TestMissingChannels:
    def test_no_tension(self, tmp_path):
        a = analyze(_flight(tmp_path, "f", tension=False, lengths=(15.0,)))
        seg = a.segments[0]
        assert seg.tension_mean_n is None and seg.axial_peak_hz is None
        assert seg.cd is not None
        assert any("no /loadcell/tension" in n for n in seg.skipped)

    def test_one_anemometer(self, tmp_path):
        a = analyze(_flight(tmp_path, "f", heights=(10.0,), lengths=(15.0,)))
        assert a.wind.shear_exponent is None
        assert any("shear exponent is not fitted" in n for n in a.skipped)
        # the default exponent (Flight 9's 0.11) is the synthetic one: the same C_D as with three
        full = analyze(_flight(tmp_path, "full", lengths=(15.0,))).segments[0]
        assert a.segments[0].cd == pytest.approx(full.cd, rel=1e-3)

    def test_no_direction(self, tmp_path):
        a = analyze(_flight(tmp_path, "f", direction=False, lengths=(15.0,)))
        seg = a.segments[0]
        assert seg.direction_deg == pytest.approx(Synthetic().direction_deg, abs=0.5)
        assert any("mean blow-down" in n for n in seg.skipped)

    def test_no_anemometer_at_all(self, tmp_path):
        a = analyze(_flight(tmp_path, "f", heights=(), lengths=(15.0,)))
        seg = a.segments[0]
        assert a.wind is None and seg.cd is None and seg.sigma_y_m is not None
        assert any("no anemometer" in n for n in a.skipped)

    def test_a_short_segment_says_it_is_too_short_for_spectra(self, tmp_path):
        a = analyze(_flight(tmp_path, "f", duration_s=40.0, lengths=(15.0,)))
        seg = a.segments[0]
        assert seg.transverse_peak_hz is None
        assert any("too short for spectra" in n for n in seg.skipped)


class TestWindHelpers:
    def test_circular_statistics_wrap_around_north(self):
        assert circular_mean_deg(np.array([350.0, 10.0])) == pytest.approx(
            0.0, abs=1e-9
        ) or circular_mean_deg(np.array([350.0, 10.0])) == pytest.approx(360.0, abs=1e-9)
        # R = cos 10 deg for +-10 deg: sqrt(-2 ln cos 10deg) = 10.02 deg
        assert circular_std_deg(np.array([350.0, 10.0])) == pytest.approx(
            np.degrees(np.sqrt(-2 * np.log(np.cos(np.radians(10)))))
        )

    def test_shear_fit(self):
        h = [3.0, 5.0, 10.0]
        m, u10 = fit_shear_exponent(h, [4.55 * (z / 10) ** 0.14 for z in h])
        assert m == pytest.approx(0.14) and u10 == pytest.approx(4.55)


def test_config_rejects_nonsense():
    from datas.errors import ConfigError

    with pytest.raises(ConfigError, match="polynomial_order = -1"):
        AnalysisConfig(polynomial_order=-1)


def test_cli_writes_the_report_folder(static_flight, tmp_path):
    path, _ = static_flight
    out = tmp_path / "rep"
    r = subprocess.run(
        [sys.executable, "-m", "datas", "analyze", str(path), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    for name in (
        "report.html",
        "report.md",
        "analysis.json",
        "wind.png",
        "spectra.png",
        "cd_reynolds.png",
        "a_star.png",
        "oscillation.png",
    ):
        assert (out / name).stat().st_size > 0, name
    html = (out / "report.html").read_text()
    assert "http://" not in html and "https://" not in html
    doc = json.loads((out / "analysis.json").read_text())
    assert len(doc["segments"]) == 3
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "datas",
            "analyze",
            str(path),
            str(path),
            "--out",
            str(tmp_path / "multi"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "multi" / "report.html").exists()


def test_a_position_topic_missing_a_field_is_one_line_naming_it(static_flight):
    """The library call, not only the commands (they screen first): no KeyError."""
    from datas.errors import FlightFormatError
    from datas.flight import read_flight
    from datas.postproc.positions import aerostat_track

    flight = read_flight(static_flight[0])
    flight.topics["/dgps/rover_enu"] = flight.topics["/dgps/rover_enu"].drop(columns="up_m")
    with pytest.raises(FlightFormatError, match=r"/dgps/rover_enu has no field up_m \(expected"):
        aerostat_track(flight)
