"""Wind statistics of a flight (paper, Section III A, Table 1 and Fig. 6).

U10 mean and sigma, turbulence intensity, mean direction (vector mean of the vane's
unit vectors) and its circular standard deviation, the power-law exponent m of eq. 1
fitted to the anemometer heights, and U10(t) smoothed by a 10th-order polynomial.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.polynomial import Polynomial
from numpy.typing import NDArray

from datas.flight import Flight, gpst_seconds

__all__ = [
    "WindSeries",
    "WindStats",
    "wind_series",
    "wind_stats",
    "circular_mean_deg",
    "circular_std_deg",
    "fit_shear_exponent",
    "power_law",
    "smooth_u10",
]

Z_REF_M = 10.0  # eq. 1's reference height


@dataclass(frozen=True)
class WindSeries:
    """One anemometer's series: speed (m/s) and direction (deg from, true north)."""

    height_m: float
    t_speed_s: NDArray[np.float64]
    speed_mps: NDArray[np.float64]
    t_dir_s: NDArray[np.float64]
    direction_deg: NDArray[np.float64]

    def speed_between(self, t0: float, t1: float) -> NDArray[np.float64]:
        m = (self.t_speed_s >= t0) & (self.t_speed_s < t1)
        return self.speed_mps[m]

    def direction_between(self, t0: float, t1: float) -> NDArray[np.float64]:
        m = (self.t_dir_s >= t0) & (self.t_dir_s < t1)
        return self.direction_deg[m]


@dataclass(frozen=True)
class WindStats:
    """Wind over an interval (Table 1's columns, plus the shear exponent)."""

    u10_mps: float
    sigma_u10_mps: float
    intensity: float
    direction_deg: float | None
    sigma_direction_deg: float | None
    shear_exponent: float | None
    mean_speed_by_height: dict[float, float]
    reference_height_m: float
    #: Each anemometer's own speed standard deviation over the interval (m/s), unscaled.
    sigma_speed_by_height: dict[float, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, object]:
        """The wind keys of ``analysis.json`` (Table 1's columns and the shear exponent)."""
        return {
            "u10_mps": self.u10_mps,
            "sigma_u10_mps": self.sigma_u10_mps,
            "intensity": self.intensity,
            "direction_deg": self.direction_deg,
            "sigma_direction_deg": self.sigma_direction_deg,
            "shear_exponent": self.shear_exponent,
        }


def wind_series(flight: Flight) -> list[WindSeries]:
    """Every anemometer of the flight with a speed topic, ascending in height."""
    out = []
    for h in flight.wind_heights():
        name = f"/wind/{h:g}m"
        sp = flight.topics[f"{name}/speed"]
        sp = sp[np.isfinite(sp["speed_mps"].to_numpy(float))]
        if f"{name}/direction" in flight:
            dr = flight.topics[f"{name}/direction"]
            dr = dr[np.isfinite(dr["direction_deg"].to_numpy(float))]
            td, d = gpst_seconds(dr), dr["direction_deg"].to_numpy(float)
        else:
            td, d = np.empty(0), np.empty(0)
        out.append(WindSeries(h, gpst_seconds(sp), sp["speed_mps"].to_numpy(float), td, d))
    return out


def circular_mean_deg(direction_deg: NDArray[np.float64]) -> float:
    """Vector mean of unit vectors, degrees in [0, 360)."""
    a = np.radians(direction_deg)
    return float(np.degrees(np.arctan2(np.mean(np.sin(a)), np.mean(np.cos(a)))) % 360.0)


def circular_std_deg(direction_deg: NDArray[np.float64]) -> float:
    """Circular standard deviation sqrt(-2 ln R) of unit vectors, degrees (Mardia)."""
    a = np.radians(direction_deg)
    R = np.hypot(np.mean(np.sin(a)), np.mean(np.cos(a)))
    R = min(max(R, 1e-12), 1.0)  # rounding can put R a hair above 1 for equal directions
    return float(np.degrees(np.sqrt(-2.0 * np.log(R))))


def power_law(U_ref: float, z: NDArray[np.float64] | float, m: float) -> NDArray[np.float64]:
    """Eq. 1: U(z) = U_ref (z / 10 m)^m."""
    return U_ref * (np.maximum(np.asarray(z, float), 0.1) / Z_REF_M) ** m


def fit_shear_exponent(heights_m: list[float], means_mps: list[float]) -> tuple[float, float]:
    """Least-squares fit of eq. 1 in log-log form: returns (m, U at 10 m)."""
    lz = np.log(np.asarray(heights_m) / Z_REF_M)
    lu = np.log(np.asarray(means_mps))
    m, c = np.polyfit(lz, lu, 1)
    return float(m), float(np.exp(c))


def smooth_u10(t_s: NDArray[np.float64], u_mps: NDArray[np.float64], order: int = 10) -> Polynomial:
    """U10(t) smoothed by a polynomial of ``order`` (Fig. 6), fitted on scaled time.

    ``Polynomial.fit`` maps the time span onto [-1, 1] before fitting, which keeps a
    10th-order fit well conditioned over a 30-minute flight.
    """
    order = int(min(order, max(len(t_s) - 1, 0)))
    return Polynomial.fit(t_s, u_mps, order)


def wind_stats(
    series: list[WindSeries],
    t0: float = -np.inf,
    t1: float = np.inf,
    default_shear_exponent: float = 0.11,
) -> WindStats | None:
    """Wind statistics over [t0, t1); None when no anemometer has data there."""
    means: dict[float, float] = {}
    sigmas: dict[float, float] = {}
    for s in series:
        u = s.speed_between(t0, t1)
        if len(u) >= 2:
            means[s.height_m] = float(np.mean(u))
            sigmas[s.height_m] = float(np.std(u, ddof=1))
    if not means:
        return None
    heights = sorted(means)
    if len(heights) >= 2 and all(means[h] > 0 for h in heights):
        m, u10_fit = fit_shear_exponent(heights, [means[h] for h in heights])
        shear: float | None = m
    else:
        m, shear = default_shear_exponent, None
    ref = min(heights, key=lambda h: abs(h - Z_REF_M))
    sref = next(s for s in series if s.height_m == ref)
    u_ref = sref.speed_between(t0, t1)
    scale = (Z_REF_M / ref) ** m  # the reference anemometer brought to 10 m, eq. 1
    u10 = float(np.mean(u_ref)) * scale
    sig = float(np.std(u_ref, ddof=1)) * scale
    d = sref.direction_between(t0, t1)
    if len(d) < 2:  # another height's vane, if the reference one has none
        d = next(
            (s.direction_between(t0, t1) for s in series if len(s.direction_between(t0, t1)) >= 2),
            np.empty(0),
        )
    return WindStats(
        u10_mps=u10,
        sigma_u10_mps=sig,
        intensity=sig / u10 if u10 > 0 else float("nan"),
        direction_deg=circular_mean_deg(d) if len(d) >= 2 else None,
        sigma_direction_deg=circular_std_deg(d) if len(d) >= 2 else None,
        shear_exponent=shear,
        mean_speed_by_height=means,
        reference_height_m=ref,
        sigma_speed_by_height=sigmas,
    )
