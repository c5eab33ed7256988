"""Synthetic flights with a known geometry and wind, for the analysis tests.

The aerostat hangs in its static equilibrium (eqs. 2-3 with a given C_D) on a straight
tether, with the body tilted by the moment balance about the CG, and the antenna on the
body axis; optional transverse oscillation, wind gusts and noise.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field

import numpy as np

from datas.flight import PAPER_AEROSTAT, FlightInfo, FlightWriter, Site, TimeInfo
from datas.gpstime import gpst_ns_to_week_tow, utc_datetime_to_gpst_ns
from datas.postproc.drag import AerostatGeometry, body_tilt_rad
from datas.postproc.positions import direction_unit, geodetic_to_enu

GEOM = AerostatGeometry.from_metadata(PAPER_AEROSTAT)
T0 = utc_datetime_to_gpst_ns(dt.datetime(2004, 11, 4, 15, 0, 0, tzinfo=dt.UTC))
SITE = Site(45.43, -73.94, 30.0, winch_east_m=4.0, winch_north_m=-3.0, winch_up_m=-1.0)


@dataclass
class Synthetic:
    lengths: tuple[float, ...] = (15.0, 30.0, 45.0)
    duration_s: float = 300.0
    gap_s: float = 60.0
    C_D: float = 0.56
    U10: float = 4.55
    m: float = 0.11
    direction_deg: float = 76.95
    tilt_antenna: bool = True  # antenna on the tilted body axis (else straight below the CG)
    y_amp_m: float = 0.0  # transverse oscillation at f_n
    y_freq_hz: float | None = None
    gust_sigma: float = 0.0
    heights: tuple[float, ...] = (3.0, 5.0, 10.0)
    tension: bool = True
    direction: bool = True
    events: bool = True
    geodetic: bool = False  # /gnss/rover/position instead of /dgps/rover_enu
    seed: int = 1
    truth: dict = field(default_factory=dict)


def equilibrium(L: float, s: Synthetic) -> dict:
    """Static balance: tether angle, body tilt, CG and antenna positions (x downwind)."""
    alpha_t = 0.4
    for _ in range(200):
        beta = body_tilt_rad(GEOM, GEOM.F_L * np.tan(alpha_t))
        b = np.array([np.sin(beta), np.cos(beta)])
        cg = L * np.array([np.sin(alpha_t), np.cos(alpha_t)]) - GEOM.r_T * b
        U = s.U10 * (cg[1] / 10.0) ** s.m
        F_D = 0.5 * GEOM.rho * GEOM.A * s.C_D * U**2
        alpha_t = 0.5 * alpha_t + 0.5 * np.arctan(F_D / GEOM.F_L)
    antenna = cg + (-1.23) * b if s.tilt_antenna else cg + np.array([0.0, -1.23])
    return {
        "alpha_t": alpha_t,
        "beta": beta,
        "cg": cg,
        "antenna": antenna,
        "U": U,
        "F_D": F_D,
        "T": float(np.hypot(F_D, GEOM.F_L)),
    }


def write(path, s: Synthetic) -> Synthetic:
    rng = np.random.default_rng(s.seed)
    down = -direction_unit(s.direction_deg)
    cross = np.array([-down[1], down[0]])
    t = T0
    with FlightWriter(
        path,
        flight=FlightInfo("synthetic", "2004-11-04", "simulated"),
        site=SITE,
        aerostat=PAPER_AEROSTAT,
        time_info=TimeInfo(13, "exact"),
    ) as w:
        for L in s.lengths:
            eq = equilibrium(L, s)
            s.truth[L] = eq
            if s.events:
                w.write(
                    "/events",
                    "datas.Event",
                    {"kind": "tether_length", "value": L, "text": ""},
                    gpst_ns=t,
                )
            n = int(s.duration_s * 10)
            tt = t + np.arange(n, dtype=np.int64) * 100_000_000
            ts = np.arange(n) * 0.1
            fn = np.sqrt(GEOM.F_L / (GEOM.m_e * L)) / (2 * np.pi)
            f = s.y_freq_hz or fn
            y = s.y_amp_m * np.sin(2 * np.pi * f * ts)
            ax, az = eq["antenna"]
            east = SITE.winch_east_m + ax * down[0] + y * cross[0]
            north = SITE.winch_north_m + ax * down[1] + y * cross[1]
            up = SITE.winch_up_m + az - 0.0 * ts
            if s.geodetic:
                from pyproj import Transformer

                inv = Transformer.from_pipeline(
                    "+proj=pipeline +step +inv +proj=topocentric +ellps=WGS84 "
                    f"+lat_0={SITE.base_lat_deg} +lon_0={SITE.base_lon_deg} "
                    f"+h_0={SITE.base_height_m} +step +inv +proj=cart +ellps=WGS84"
                )
                lon, lat, h = inv.transform(east, north, up)
                e2, n2, u2 = geodetic_to_enu(lat, lon, h, SITE)
                assert np.allclose([e2, n2, u2], [east, north, up], atol=1e-6)
                for i in range(n):
                    week, tow = gpst_ns_to_week_tow(int(tt[i]))
                    w.write(
                        "/gnss/rover/position",
                        "datas.GnssPosition",
                        {
                            "gps_week": week,
                            "tow_s": tow,
                            "lat_deg": float(lat[i]),
                            "lon_deg": float(lon[i]),
                            "height_m": float(h[i]),
                            "sigma_lat_m": 0.02,
                            "sigma_lon_m": 0.02,
                            "sigma_height_m": 0.03,
                            "solution_status": "SOL_COMPUTED",
                            "position_type": "NARROW_INT",
                            "num_sats": 9,
                        },
                        gpst_ns=int(tt[i]),
                    )
            else:
                w.write_columns(
                    "/dgps/rover_enu",
                    "datas.Baseline",
                    tt,
                    {
                        "east_m": east,
                        "north_m": north,
                        "up_m": up,
                        "sigma_east_m": np.full(n, 0.02),
                        "sigma_north_m": np.full(n, 0.02),
                        "sigma_up_m": np.full(n, 0.02),
                    },
                    constants={"quality": "simulated"},
                )
            t5 = tt[::2]
            if s.tension:
                w.write_columns(
                    "/loadcell/tension",
                    "datas.Tension",
                    t5,
                    {"tension_n": np.full(len(t5), eq["T"])},
                    constants={"raw": ""},
                )
            for h in s.heights:
                u = s.U10 * (h / 10.0) ** s.m + rng.normal(0, s.gust_sigma, len(t5))
                w.write_columns(
                    f"/wind/{h:g}m/speed",
                    "datas.WindSpeed",
                    t5,
                    {"speed_mps": np.abs(u)},
                    constants={"height_m": h},
                )
                if s.direction:
                    t05 = tt[::20]
                    w.write_columns(
                        f"/wind/{h:g}m/direction",
                        "datas.WindDirection",
                        t05,
                        {"direction_deg": np.full(len(t05), s.direction_deg)},
                        constants={"height_m": h},
                    )
            t = int(tt[-1]) + 100_000_000
            if s.events:
                w.write(
                    "/events",
                    "datas.Event",
                    {"kind": "winch", "value": None, "text": "out"},
                    gpst_ns=t,
                )
            k = s.lengths.index(L)
            if k + 1 < len(s.lengths) and not s.geodetic:
                # the winch pays out: positions move to the next equilibrium
                nxt = equilibrium(s.lengths[k + 1], s)["antenna"]
                ng = int(s.gap_s * 10)
                frac = np.arange(ng) / ng
                gx = ax + frac * (nxt[0] - ax)
                gz = az + frac * (nxt[1] - az)
                tg = t + np.arange(ng, dtype=np.int64) * 100_000_000
                w.write_columns(
                    "/dgps/rover_enu",
                    "datas.Baseline",
                    tg,
                    {
                        "east_m": SITE.winch_east_m + gx * down[0],
                        "north_m": SITE.winch_north_m + gx * down[1],
                        "up_m": SITE.winch_up_m + gz,
                        "sigma_east_m": np.full(ng, 0.02),
                        "sigma_north_m": np.full(ng, 0.02),
                        "sigma_up_m": np.full(ng, 0.02),
                    },
                    constants={"quality": "simulated"},
                )
            t += int(s.gap_s * 1e9)
    return s
