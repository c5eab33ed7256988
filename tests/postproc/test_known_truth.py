"""Known truth: `datas analyze` on flights simulated from the baseline page recovers their inputs.

The analysis issue's checks (baseline page: C_D = 0.56, Flight 9's wind, m = 0.11):

* under Flight 9's turbulence, averaged over 8 simulated flights of 3 x 10 min, eq. 3 from the
  file within 0.02 of an independent implementation's 0.56 / 0.57 / 0.59 at 15 / 30 / 45 m, the
  corrected estimate within 0.02 of the truth, the wind exponent within 0.02, and the transverse
  peak at the lateral force's frequency (f_n, eq. 5) within one spectral bin;
* with the turbulence off, the corrected C_D within 3 %.
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from datas.postproc import analyze
from datas.sim.config import flight9
from datas.sim.output import FlightSpec, simulate_flight, write_flight

C_D_TRUE = 0.56
M_TRUE = 0.11
EQ3_REFERENCE = {15.0: 0.56, 30.0: 0.57, 45.0: 0.59}  # baseline page's independent figures
SEEDS = tuple(range(100, 108))


def _simulate_and_analyse(args: tuple[int, str]) -> dict:
    seed, folder = args
    path = Path(folder) / f"flight-{seed}.mcap"
    write_flight(path, simulate_flight(flight9(), FlightSpec(segment_s=600.0), seed))
    a = analyze(path)
    bins = {}
    for s in a.segments:
        if s.spectrum_y is not None:
            f = np.asarray(s.spectrum_y.f)
            bins[s.tether_length_m] = float(f[1] - f[0])
    return {"json": a.to_json(), "bin_hz": bins}


@pytest.fixture(scope="module")
def turbulent_flights(tmp_path_factory) -> list[dict]:
    folder = str(tmp_path_factory.mktemp("known-truth"))
    with ProcessPoolExecutor(2) as ex:
        return list(ex.map(_simulate_and_analyse, [(s, folder) for s in SEEDS]))


def _per_length(flights: list[dict], key: str) -> dict[float, float]:
    out: dict[float, list[float]] = {}
    for fl in flights:
        for s in fl["json"]["segments"]:
            out.setdefault(s["tether_length_m"], []).append(s[key])
    assert sorted(out) == [15.0, 30.0, 45.0]
    assert all(len(v) == len(SEEDS) for v in out.values())
    return {L: float(np.mean(v)) for L, v in out.items()}


def test_eq3_matches_the_independent_implementation(turbulent_flights):
    cd = _per_length(turbulent_flights, "cd")
    for L, ref in EQ3_REFERENCE.items():
        assert abs(cd[L] - ref) <= 0.02, f"eq. 3 at {L} m: {cd[L]:.3f}, reference {ref}"


def test_corrected_cd_recovers_the_truth(turbulent_flights):
    cd = _per_length(turbulent_flights, "cd_corrected")
    for L, value in cd.items():
        assert abs(value - C_D_TRUE) <= 0.02, f"corrected C_D at {L} m: {value:.3f}"


def test_flight_cd_mean_is_the_segment_mean(turbulent_flights):
    for fl in turbulent_flights:
        j = fl["json"]
        assert j["cd_mean"] == pytest.approx(np.mean([s["cd"] for s in j["segments"]]))


def test_wind_exponent_within_0_02(turbulent_flights):
    m = [fl["json"]["wind"]["shear_exponent"] for fl in turbulent_flights]
    assert abs(np.mean(m) - M_TRUE) <= 0.02, f"mean m {np.mean(m):.3f} over {len(m)} flights"
    assert np.std(m) < 0.05  # one flight scatters by about 0.03


def test_wind_statistics_are_flight_9s(turbulent_flights):
    u10 = np.mean([fl["json"]["wind"]["u10_mps"] for fl in turbulent_flights])
    intensity = np.mean([fl["json"]["wind"]["intensity"] for fl in turbulent_flights])
    assert u10 == pytest.approx(4.55, rel=0.03)
    assert intensity == pytest.approx(0.22, abs=0.02)
    # every anemometer sees the same sigma_u = I U_ref (each its own realisation)
    for h in ("3", "5", "10"):
        sd = np.mean([fl["json"]["wind"]["sigma_speed_by_height"][h] for fl in turbulent_flights])
        assert sd == pytest.approx(0.22 * 4.55, rel=0.1), f"{h} m: speed sd {sd:.3f} m/s"


def test_transverse_peak_at_the_forcing_frequency(turbulent_flights):
    for fl in turbulent_flights:
        for s in fl["json"]["segments"]:
            bin_hz = fl["bin_hz"][s["tether_length_m"]]
            assert abs(s["transverse_peak_hz"] - s["fn_hz"]) <= bin_hz, (
                f"{s['tether_length_m']} m: peak {s['transverse_peak_hz']:.4f} Hz, "
                f"f_n {s['fn_hz']:.4f} Hz, bin {bin_hz:.4f} Hz"
            )


def test_without_turbulence_the_corrected_cd_is_within_3_percent(tmp_path):
    c = flight9()
    c = dataclasses.replace(c, wind=dataclasses.replace(c.wind, turbulence=False))
    path = write_flight(
        tmp_path / "calm.mcap",
        simulate_flight(c, FlightSpec(segment_s=120.0, spinup_s=60.0), 1),
    )
    a = analyze(path)
    assert [s.tether_length_m for s in a.segments] == [15.0, 30.0, 45.0]
    for s in a.segments:
        assert s.cd_corrected == pytest.approx(C_D_TRUE, rel=0.03), s.tether_length_m
        # eq. 3 alone reads low: the antenna swings toward the winch as the body tilts
        assert s.cd < s.cd_corrected
