"""Aerostat positions relative to the winch, and the wind frame (paper, Section III A).

The position an analysis uses (flight-format.md, "What an analysis derives") is the
rover antenna's, in the base antenna's local east-north-up frame (``/dgps/rover_enu``,
or ``/gnss/rover/position`` converted with PROJ's topocentric conversion), minus the
winch offset, minus the antenna-to-CG offset taken as vertical.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from pyproj import Transformer

from datas.errors import FlightFormatError
from datas.flight import Flight, Site, gpst_seconds

__all__ = [
    "AerostatTrack",
    "aerostat_track",
    "geodetic_to_enu",
    "wind_frame",
    "direction_unit",
]


@dataclass(frozen=True)
class AerostatTrack:
    """The aerostat CG relative to the winch, east/north/up (m), at GPST ``t_s`` (s)."""

    t_s: NDArray[np.float64]
    east_m: NDArray[np.float64]
    north_m: NDArray[np.float64]
    up_m: NDArray[np.float64]
    source: str  # the topic the positions came from

    def __len__(self) -> int:
        return len(self.t_s)

    def between(self, t0_s: float, t1_s: float) -> AerostatTrack:
        m = (self.t_s >= t0_s) & (self.t_s < t1_s)
        return AerostatTrack(
            self.t_s[m], self.east_m[m], self.north_m[m], self.up_m[m], self.source
        )

    @property
    def distance_m(self) -> NDArray[np.float64]:
        return np.sqrt(self.east_m**2 + self.north_m**2 + self.up_m**2)


def geodetic_to_enu(
    lat_deg: NDArray[np.float64],
    lon_deg: NDArray[np.float64],
    height_m: NDArray[np.float64],
    site: Site,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """WGS84 geodetic positions to east, north, up (m) of the base antenna (PROJ topocentric)."""
    pipeline = (
        "+proj=pipeline +step +proj=cart +ellps=WGS84 "
        f"+step +proj=topocentric +ellps=WGS84 +lat_0={site.base_lat_deg!r} "
        f"+lon_0={site.base_lon_deg!r} +h_0={site.base_height_m!r}"
    )
    t = Transformer.from_pipeline(pipeline)
    e, n, u = t.transform(np.asarray(lon_deg), np.asarray(lat_deg), np.asarray(height_m))
    return np.asarray(e, float), np.asarray(n, float), np.asarray(u, float)


def _fields(flight: Flight, topic: str, names: tuple[str, ...]) -> list[np.ndarray]:
    """The columns ``names`` of ``topic`` as floats, or a one-line error naming the first
    one missing."""
    df = flight[topic]
    for name in names:
        if name not in df.columns:
            raise FlightFormatError(
                f"{flight.path}: {topic} has no field {name} (expected {', '.join(names)})"
            )
    return [df[name].to_numpy(float) for name in names]


def aerostat_track(flight: Flight) -> AerostatTrack:
    """The CG track relative to the winch, from the best position topic of ``flight``.

    Raises
    ------
    FlightFormatError
        Neither position topic is present, or geodetic positions come without a
        ``datas.site`` record to place the base.
    """
    site = flight.site
    if "/dgps/rover_enu" in flight:
        df = flight["/dgps/rover_enu"]
        e, n, u = _fields(flight, "/dgps/rover_enu", ("east_m", "north_m", "up_m"))
        source = "/dgps/rover_enu"
    else:
        df = flight.require("/dgps/rover_enu", "/gnss/rover/position", purpose="positions")
        if site is None:
            raise FlightFormatError(
                f"{flight.path}: no metadata record datas.site (needed to place the base "
                "for /gnss/rover/position)"
            )
        e, n, u = geodetic_to_enu(
            *_fields(flight, "/gnss/rover/position", ("lat_deg", "lon_deg", "height_m")), site
        )
        source = "/gnss/rover/position"
    t = gpst_seconds(df)
    if site is None:
        site_e = site_n = site_u = 0.0
        antenna_to_cg = -1.23
    else:
        site_e, site_n, site_u = site.winch_east_m, site.winch_north_m, site.winch_up_m
        antenna_to_cg = site.antenna_to_cg_m
    ok = np.isfinite(e) & np.isfinite(n) & np.isfinite(u)
    # CG = antenna - winch - antenna_to_cg (taken vertical): the antenna is 1.23 m below.
    return AerostatTrack(
        t_s=np.asarray(t[ok], float),
        east_m=e[ok] - site_e,
        north_m=n[ok] - site_n,
        up_m=u[ok] - site_u - antenna_to_cg,
        source=source,
    )


def direction_unit(direction_from_deg: float) -> NDArray[np.float64]:
    """East/north unit vector pointing TOWARD where the wind blows from."""
    psi = np.radians(direction_from_deg)
    return np.array([np.sin(psi), np.cos(psi)])


def wind_frame(
    track: AerostatTrack, direction_from_deg: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Rotate a track into the wind frame of the paper's tables.

    x points into the mean wind (toward where it blows FROM: an aerostat blown
    downwind has negative x), y transverse (right-handed with z up), z up.
    """
    ux = direction_unit(direction_from_deg)
    uy = np.array([-ux[1], ux[0]])  # z x x: 90 deg counter-clockwise of x seen from above
    x = track.east_m * ux[0] + track.north_m * ux[1]
    y = track.east_m * uy[0] + track.north_m * uy[1]
    return x, y, track.up_m.copy()


def track_frame(track: AerostatTrack) -> pd.DataFrame:
    """The track as a DataFrame (for reports and notebooks)."""
    return pd.DataFrame(
        {"east_m": track.east_m, "north_m": track.north_m, "up_m": track.up_m},
        index=pd.Index(track.t_s, name="gpst_s"),
    )
