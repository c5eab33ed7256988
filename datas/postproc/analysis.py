"""`datas analyze`: the paper's Section III on any flight file.

:func:`analyze` reads a flight (acquired, replayed, simulated or imported alike) and
returns a :class:`FlightAnalysis`: the wind (Table 1, Fig. 6), and per segment of
constant tether length the position statistics in the wind frame (Table 2), the mean
tether angle, drag force and drag coefficient (eqs. 2-3, Fig. 8), the oscillation
amplitude A*, natural frequency and reduced velocity (eqs. 4-5, Figs. 9-10), spectra of
the transverse position and the tension, and the tension statistics.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.polynomial import Polynomial

from datas.errors import ConfigError
from datas.flight import PAPER_AEROSTAT, Flight, gpst_seconds, read_flight
from datas.postproc.drag import (
    AerostatGeometry,
    air_kinematic_viscosity,
    cross_velocity_sigma,
    drag_estimates,
    natural_frequency_hz,
)
from datas.postproc.positions import AerostatTrack, aerostat_track, wind_frame
from datas.postproc.segments import Segment, flight_segments
from datas.postproc.spectra import (
    Spectrum,
    length_scale_u,
    peak_frequency,
    resample_uniform,
    von_karman_u,
    welch_spectrum,
)
from datas.postproc.wind import (
    WindSeries,
    WindStats,
    power_law,
    smooth_u10,
    wind_series,
    wind_stats,
)

__all__ = ["AnalysisConfig", "SegmentAnalysis", "FlightAnalysis", "analyze", "analyze_flight"]


@dataclass(frozen=True)
class AnalysisConfig:
    """Choices of the analysis; the defaults follow the paper.

    Parameters
    ----------
    polynomial_order : int
        Order of the U10(t) smoothing polynomial (Fig. 6: 10).
    temperature_c : float
        Air temperature for the kinematic viscosity (Reynolds number), deg C.
    default_shear_exponent : float
        Eq. 1's m where it cannot be fitted (fewer than two anemometers): Flight 9's.
    spectrum_window_s : float
        Welch window length, s.
    settle_s : float
        Seconds dropped at the start of each segment (winch transients).
    min_spectrum_s : float
        Segments shorter than this get no spectra (and say so).
    """

    polynomial_order: int = 10
    temperature_c: float = 15.0
    default_shear_exponent: float = 0.11
    spectrum_window_s: float = 256.0
    settle_s: float = 0.0
    min_spectrum_s: float = 60.0

    def __post_init__(self) -> None:
        if not 0 <= self.polynomial_order <= 30:
            raise ConfigError(f"polynomial_order = {self.polynomial_order}; expected 0 to 30")
        if not -60 < self.temperature_c < 60:
            raise ConfigError(f"temperature_c = {self.temperature_c}; expected -60 to 60")
        if self.spectrum_window_s <= 0 or self.min_spectrum_s < 0 or self.settle_s < 0:
            raise ConfigError("spectrum_window_s must be > 0, settle_s and min_spectrum_s >= 0")


@dataclass
class SegmentAnalysis:
    """One segment's results; the names are the keys of ``analysis.json``."""

    tether_length_m: float
    start_gpst_s: float
    duration_s: float
    source: str
    samples: int
    direction_deg: float | None
    x_m: float
    y_m: float
    z_m: float
    sigma_x_m: float
    sigma_y_m: float
    sigma_z_m: float
    tether_angle_rad: float
    wind_at_aerostat_mps: float | None
    drag_force_n: float | None
    cd: float | None
    reynolds: float | None
    a_star: float
    fn_hz: float
    reduced_velocity: float | None
    transverse_peak_hz: float | None
    transverse_peak_ratio: float | None
    tension_mean_n: float | None
    tension_sigma_n: float | None
    axial_peak_hz: float | None
    tether_angle_corrected_rad: float | None = None
    cd_corrected: float | None = None
    cd_corrections: str | None = None
    wind: dict[str, Any] | None = None
    skipped: list[str] = field(default_factory=list)
    # spectra for plots; not in the JSON
    spectrum_y: Spectrum | None = field(default=None, repr=False)
    spectrum_tension: Spectrum | None = field(default=None, repr=False)
    series: dict[str, np.ndarray] | None = field(default=None, repr=False)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        for k in ("spectrum_y", "spectrum_tension", "series"):
            d.pop(k)
        return _clean(d)


@dataclass
class FlightAnalysis:
    """The analysis of one flight (the Python face of ``analysis.json``)."""

    flight: str
    path: Path
    date: str | None
    source: str | None
    wind: WindStats | None
    segments: list[SegmentAnalysis]
    cd_mean: float | None
    cd_corrected_mean: float | None
    position_source: str
    skipped: list[str]
    u10_polynomial: Polynomial | None = field(default=None, repr=False)
    wind_series: list[WindSeries] = field(default_factory=list, repr=False)
    wind_spectra: dict[float, tuple[Spectrum, np.ndarray]] = field(default_factory=dict, repr=False)

    @property
    def table(self) -> pd.DataFrame:
        """One row per segment (the JSON's segment keys as columns)."""
        rows = [s.to_json() for s in self.segments]
        for r in rows:
            r.pop("wind", None)
            r.pop("skipped", None)
        return pd.DataFrame(rows)

    def to_json(self) -> dict[str, Any]:
        w = self.wind
        wind = None
        if w is not None:
            wind = w.to_json()
            wind["mean_speed_by_height"] = {f"{h:g}": v for h, v in w.mean_speed_by_height.items()}
            wind["sigma_speed_by_height"] = {
                f"{h:g}": v for h, v in w.sigma_speed_by_height.items()
            }
        return _clean(
            {
                "flight": self.flight,
                "path": str(self.path),
                "date": self.date,
                "source": self.source,
                "position_source": self.position_source,
                "wind": wind,
                "cd_mean": self.cd_mean,
                "cd_corrected_mean": self.cd_corrected_mean,
                "segments": [s.to_json() for s in self.segments],
                "skipped": self.skipped,
            }
        )


def _clean(o: Any) -> Any:
    """JSON-safe: numpy scalars to Python, NaN to None."""
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_clean(v) for v in o]
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def _series_between(
    df: pd.DataFrame, col: str, t0: float, t1: float
) -> tuple[np.ndarray, np.ndarray]:
    t = gpst_seconds(df)
    x = df[col].to_numpy(float)
    m = (t >= t0) & (t < t1) & np.isfinite(x)
    return t[m], x[m]


def _segment(
    seg: Segment,
    track: AerostatTrack,
    flight: Flight,
    series: list[WindSeries],
    flight_wind: WindStats | None,
    poly: Polynomial | None,
    geom: AerostatGeometry,
    cfg: AnalysisConfig,
) -> SegmentAnalysis | None:
    t0 = seg.start_s + cfg.settle_s
    tr = track.between(t0, seg.end_s)
    if len(tr) < 10:
        return None
    skipped: list[str] = []
    sw = wind_stats(series, t0, seg.end_s, cfg.default_shear_exponent) if series else None
    direction = None
    if sw is not None and sw.direction_deg is not None:
        direction = sw.direction_deg
    elif flight_wind is not None and flight_wind.direction_deg is not None:
        direction = flight_wind.direction_deg
        skipped.append("no vane data in the segment: the flight's mean direction is used")
    else:
        # no vane at all: the wind blows from where the aerostat is not
        direction = float(np.degrees(np.arctan2(-np.mean(tr.east_m), -np.mean(tr.north_m))) % 360.0)
        skipped.append("no wind direction: the wind frame is set by the mean blow-down")
    x, y, z = wind_frame(tr, direction)
    horizontal = np.hypot(tr.east_m, tr.north_m)
    fn = natural_frequency_hz(geom, seg.length_m)  # eq. 5
    m = (
        sw.shear_exponent
        if sw is not None and sw.shear_exponent is not None
        else (
            flight_wind.shear_exponent
            if flight_wind is not None and flight_wind.shear_exponent is not None
            else cfg.default_shear_exponent
        )
    )
    z_mean = float(np.mean(z))
    U = sigma_u = None
    if poly is not None and sw is not None:
        u10_t = poly(tr.t_s)
        U = float(np.mean(power_law(1.0, z_mean, m) * u10_t))  # eq. 1 on the smoothed U10
        sigma_u = sw.sigma_u10_mps
    else:
        skipped.append("no anemometer data: no drag coefficient, Reynolds number or U*")
    site = flight.site
    a_cg = site.antenna_to_cg_m if site is not None else -1.23
    nu = air_kinematic_viscosity(cfg.temperature_c, geom.rho)
    drag = None
    if U is not None and U > 0:
        fs_track = 1.0 / float(np.median(np.diff(tr.t_s)))
        tu, yu_ = resample_uniform(tr.t_s, y, fs_track)
        _, zu_ = resample_uniform(tr.t_s, z, fs_track)
        drag = drag_estimates(
            geom,
            horizontal,
            tr.up_m,
            U,
            sigma_u or 0.0,
            a_cg,
            nu,
            sigma_cross_mps=cross_velocity_sigma(tu, yu_, zu_),
        )
    alpha = float(np.mean(np.arctan2(horizontal, tr.up_m)))
    sigma_y = float(np.std(y, ddof=1))
    # spectra
    spec_y = spec_t = None
    peak = axial = None
    dur = float(tr.t_s[-1] - tr.t_s[0])
    fs_pos = 1.0 / float(np.median(np.diff(tr.t_s)))
    if dur >= cfg.min_spectrum_s:
        _, yu = resample_uniform(tr.t_s, y, fs_pos)
        spec_y = welch_spectrum(yu, fs_pos, cfg.spectrum_window_s)
        if spec_y is not None:
            peak = peak_frequency(spec_y, fn / 3.0, 3.0 * fn)
    else:
        skipped.append(
            f"segment of {dur:.0f} s is too short for spectra (< {cfg.min_spectrum_s:g} s)"
        )
    t_mean = t_sigma = None
    if "/loadcell/tension" in flight:
        tt, T = _series_between(flight["/loadcell/tension"], "tension_n", t0, seg.end_s)
        if len(T) >= 10:
            t_mean, t_sigma = float(np.mean(T)), float(np.std(T, ddof=1))
            if dur >= cfg.min_spectrum_s:
                fs_t = 1.0 / float(np.median(np.diff(tt)))
                _, Tu = resample_uniform(tt, T, fs_t)
                spec_t = welch_spectrum(Tu, fs_t, cfg.spectrum_window_s)
                if spec_t is not None:
                    axial = peak_frequency(spec_t, max(3.0 * fn, 0.3), 0.95 * fs_t / 2)
        else:
            skipped.append("tension: too few readings in the segment")
    else:
        skipped.append("no /loadcell/tension: no tension statistics or axial mode")
    wind_json = None if sw is None else sw.to_json()
    return SegmentAnalysis(
        tether_length_m=seg.length_m,
        start_gpst_s=seg.start_s,
        duration_s=seg.duration_s,
        source=seg.source,
        samples=len(tr),
        direction_deg=direction,
        x_m=float(np.mean(x)),
        y_m=float(np.mean(y)),
        z_m=z_mean,
        sigma_x_m=float(np.std(x, ddof=1)),
        sigma_y_m=sigma_y,
        sigma_z_m=float(np.std(z, ddof=1)),
        tether_angle_rad=alpha,
        wind_at_aerostat_mps=U,
        drag_force_n=None if drag is None else drag.drag_force_n,
        cd=None if drag is None else drag.cd,
        reynolds=None if drag is None else drag.reynolds,
        a_star=float(np.sqrt(2.0) * sigma_y / geom.D),  # eq. 4 as tabulated
        fn_hz=fn,
        reduced_velocity=None if U is None else U / (fn * geom.D),
        transverse_peak_hz=peak,
        transverse_peak_ratio=None if peak is None else peak / fn,
        tension_mean_n=t_mean,
        tension_sigma_n=t_sigma,
        axial_peak_hz=axial,
        tether_angle_corrected_rad=None if drag is None else drag.tether_angle_corrected_rad,
        cd_corrected=None if drag is None else drag.cd_corrected,
        cd_corrections=None if drag is None else drag.corrections,
        wind=wind_json,
        skipped=skipped,
        spectrum_y=spec_y,
        spectrum_tension=spec_t,
        series={"t_s": tr.t_s, "x_m": x, "y_m": y, "z_m": z},
    )


def analyze_flight(flight: Flight, config: AnalysisConfig | None = None) -> FlightAnalysis:
    """Analyse a flight already read (see :func:`analyze`)."""
    cfg = config or AnalysisConfig()
    skipped: list[str] = []
    info = flight.flight_info
    aero = flight.aerostat
    if aero is None:
        skipped.append("no datas.aerostat record: the paper's aerostat (Table 3) is assumed")
        aero = PAPER_AEROSTAT
    geom = AerostatGeometry.from_metadata(aero)
    track = aerostat_track(flight)
    series = wind_series(flight)
    fw = wind_stats(series, default_shear_exponent=cfg.default_shear_exponent) if series else None
    poly = None
    if fw is None:
        skipped.append("no anemometer: no wind statistics, drag coefficient or reduced velocity")
    else:
        if fw.shear_exponent is None:
            skipped.append(
                f"fewer than two anemometers: the shear exponent is not fitted "
                f"(m = {cfg.default_shear_exponent} assumed)"
            )
        if fw.direction_deg is None:
            skipped.append("no wind direction")
        ref = next(s for s in series if s.height_m == fw.reference_height_m)
        m = fw.shear_exponent if fw.shear_exponent is not None else cfg.default_shear_exponent
        u10 = ref.speed_mps * (10.0 / ref.height_m) ** m
        poly = smooth_u10(ref.t_speed_s, u10, cfg.polynomial_order)
    confluence = abs(geom.r_T)
    segments = flight_segments(flight, track, confluence_m=confluence)
    if not segments:
        skipped.append("no segment of constant tether length found")
    out = []
    for seg in segments:
        s = _segment(seg, track, flight, series, fw, poly, geom, cfg)
        if s is None:
            skipped.append(f"segment at {seg.length_m:g} m has too few positions")
        else:
            out.append(s)
    wind_spectra = {}
    for s in series:
        if fw is None or len(s.speed_mps) < 64:
            continue
        fs = 1.0 / float(np.median(np.diff(s.t_speed_s)))
        _, u = resample_uniform(s.t_speed_s, s.speed_mps, fs)
        spec = welch_spectrum(u, fs, cfg.spectrum_window_s)
        if spec is not None:
            sigma = float(np.std(s.speed_mps, ddof=1))
            model = von_karman_u(
                spec.f, sigma, float(np.mean(s.speed_mps)), length_scale_u(s.height_m)
            )
            wind_spectra[s.height_m] = (spec, model)
    cds = [s.cd for s in out if s.cd is not None]
    cdc = [s.cd_corrected for s in out if s.cd_corrected is not None]
    name = info.name if info is not None else flight.path.stem
    return FlightAnalysis(
        flight=name,
        path=flight.path,
        date=info.date if info is not None else None,
        source=info.source if info is not None else None,
        wind=fw,
        segments=out,
        cd_mean=float(np.mean(cds)) if cds else None,
        cd_corrected_mean=float(np.mean(cdc)) if cdc else None,
        position_source=track.source,
        skipped=skipped,
        u10_polynomial=poly,
        wind_series=series,
        wind_spectra=wind_spectra,
    )


def analyze(path: str | os.PathLike[str], config: AnalysisConfig | None = None) -> FlightAnalysis:
    """Analyse the flight file at ``path`` (the paper's Section III).

    Examples
    --------
    >>> from datas.postproc import analyze          # doctest: +SKIP
    >>> a = analyze("flight.mcap")                  # doctest: +SKIP
    >>> a.table[["tether_length_m", "cd", "a_star"]]  # doctest: +SKIP
    """
    return analyze_flight(read_flight(path), config)
