"""Drag force and drag coefficient (paper, Section III B, eqs. 2-3), and eq. 5's f_n.

Eq. 3 as the paper applies it reads two biases (analysis issue; baseline-model.md):

- the mean drag grows with the turbulence and the aerostat's own motion: the mean of
  |V_rel| V_rel along the wind exceeds U^2;
- the antenna sits 1.23 m below the CG on the body axis, and as the aerostat tilts it
  swings toward the winch, so the angle measured from it (antenna less a vertical
  offset, as the flight-file contract reads positions) is smaller than the CG's.

:func:`drag_estimates` gives eq. 3's figure as the paper's, and a corrected estimate
that (1) moves the CG along the statically tilted body axis and (2) replaces U^2 by
the mean of |V_rel| V_rel along the wind to second order,
U^2 + sigma_u^2 + (sigma_v^2 + sigma_ydot^2 + sigma_zdot^2) / 2: the turbulence and the
aerostat's own cross-wind and vertical velocity, which :func:`cross_velocity_sigma`
measures from the track (the along-wind velocity is left out: it follows the gusts, and
its covariance with u' is not measured).

Against simulated Flight 9 flights made with C_D = 0.56 (8 flights of 3 x 10 min), eq. 3
gives 0.568 / 0.579 / 0.579 at 15 / 30 / 45 m and the corrected estimate 0.562 / 0.554 /
0.551 (tests/postproc/test_known_truth.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datas.flight import AerostatInfo

__all__ = [
    "AerostatGeometry",
    "DragEstimate",
    "air_kinematic_viscosity",
    "drag_estimates",
    "natural_frequency_hz",
    "body_tilt_rad",
    "cross_velocity_sigma",
]

G = 9.81  # m/s^2, as baseline-model.md


@dataclass(frozen=True)
class AerostatGeometry:
    """What the analysis needs of the aerostat (Table 3; metadata ``datas.aerostat``)."""

    D: float  # diameter, m
    V: float  # volume, m^3
    F_L: float  # net lift, N
    rho: float  # air density, kg/m^3
    m: float  # mass, kg
    r_B: float  # centre of buoyancy and pressure above the CG on the body axis, m
    r_T: float  # confluence point on the body axis from the CG (negative: below), m

    @property
    def A(self) -> float:
        return np.pi * self.D**2 / 4.0

    @property
    def F_B(self) -> float:
        return self.rho * self.V * G

    @property
    def m_e(self) -> float:
        """Mass with added mass, half the displaced air (eq. 5)."""
        return self.m + 0.5 * self.rho * self.V

    @classmethod
    def from_metadata(cls, info: AerostatInfo) -> AerostatGeometry:
        rho = info.extra.get("air_density_kg_m3", 1.229)
        F_B = rho * info.volume_m3 * G
        mass = info.mass_kg if info.mass_kg is not None else (F_B - info.net_lift_n) / G
        return cls(
            D=info.diameter_m,
            V=info.volume_m3,
            F_L=info.net_lift_n,
            rho=rho,
            m=mass,
            r_B=info.extra.get("buoyancy_and_pressure_centre_from_cg_m", 0.52),
            r_T=info.extra.get("confluence_from_cg_m", -3.66),
        )


def air_kinematic_viscosity(temperature_c: float = 15.0, rho: float = 1.229) -> float:
    """nu = mu / rho with Sutherland's law for mu (m^2/s); 15 C is the standard atmosphere."""
    T = temperature_c + 273.15
    mu = 1.458e-6 * T**1.5 / (T + 110.4)
    return mu / rho


def natural_frequency_hz(geom: AerostatGeometry, L: float) -> float:
    """Eq. 5: f_n = (1 / 2 pi) sqrt(F_L / (m_e L))."""
    return float(np.sqrt(geom.F_L / (geom.m_e * L)) / (2.0 * np.pi))


def body_tilt_rad(geom: AerostatGeometry, F_D: float) -> float:
    """Static tilt beta of the body axis from vertical under a mean drag F_D.

    Moments about the CG of buoyancy and drag at r_B and the tether at r_T, with the
    tether force balancing drag and net lift (T sin alpha = F_D, T cos alpha = F_L):
    tan beta = F_D (r_B - r_T) / (r_B F_B - r_T F_L).
    """
    return float(np.arctan2(F_D * (geom.r_B - geom.r_T), geom.r_B * geom.F_B - geom.r_T * geom.F_L))


def cross_velocity_sigma(
    t_s: np.ndarray, y_m: np.ndarray, z_m: np.ndarray, cutoff_hz: float = 1.0
) -> float:
    """RMS of the aerostat's cross-wind and vertical velocity, sqrt(sigma_ydot^2 + sigma_zdot^2).

    The positions are low-passed at ``cutoff_hz`` (4th-order Butterworth, both ways) before
    differencing, so that the receiver's white position noise does not count as motion.
    ``t_s`` must be uniform (see :func:`datas.postproc.spectra.resample_uniform`).
    """
    from scipy.signal import butter, sosfiltfilt

    t = np.asarray(t_s, float)
    if t.size < 32:
        return 0.0
    fs = 1.0 / float(np.median(np.diff(t)))
    var = 0.0
    for p in (y_m, z_m):
        p = np.asarray(p, float)
        if cutoff_hz < 0.5 * fs:
            p = sosfiltfilt(butter(4, cutoff_hz, fs=fs, output="sos"), p)
        var += float(np.var(np.gradient(p, t)))
    return float(np.sqrt(var))


@dataclass(frozen=True)
class DragEstimate:
    """Eq. 2-3 for one segment: the paper's figure and the corrected one."""

    tether_angle_rad: float  # mean angle of the winch-to-CG line from vertical, as measured
    drag_force_n: float  # eq. 2 with that angle
    cd: float  # eq. 3 with U^2, the paper's figure
    tether_angle_corrected_rad: float  # from the CG moved along the tilted body axis
    body_tilt_rad: float
    drag_force_corrected_n: float
    cd_corrected: float  # ... and U^2 + sigma_u^2 + (sigma_v^2 + sigma_cross^2) / 2
    reynolds: float
    corrections: str


def drag_estimates(
    geom: AerostatGeometry,
    horizontal_m: np.ndarray,
    up_m: np.ndarray,
    U: float,
    sigma_u: float,
    antenna_to_cg_m: float,
    nu: float,
    sigma_v_ratio: float = 0.78,
    sigma_cross_mps: float = 0.0,
) -> DragEstimate:
    """Eqs. 2-3 from a segment's CG positions (horizontal distance and height from the winch).

    ``antenna_to_cg_m`` is the antenna's place on the body axis (negative below the CG);
    the positions given are the contract's (antenna less that offset taken vertical).
    ``sigma_cross_mps`` is the aerostat's cross-wind and vertical velocity RMS
    (:func:`cross_velocity_sigma`).
    """
    alpha = float(np.mean(np.arctan2(horizontal_m, up_m)))  # mean of instantaneous angles
    F_D = geom.F_L * np.tan(alpha)  # eq. 2
    q = 0.5 * geom.rho * U**2 * geom.A
    cd = F_D / q  # eq. 3
    # (1) the antenna on the tilted body axis: CG = antenna - a b, the contract took b = z.
    a = -antenna_to_cg_m
    alpha_c, beta = alpha, 0.0
    for _ in range(4):
        beta = body_tilt_rad(geom, geom.F_L * np.tan(alpha_c))
        h = horizontal_m + a * np.sin(beta)
        z = up_m + a * (np.cos(beta) - 1.0)
        alpha_c = float(np.mean(np.arctan2(h, z)))
    F_Dc = geom.F_L * np.tan(alpha_c)
    # (2) E[|V_rel| V_rel,x] ~ U^2 + s_u^2 + (s_v^2 + s_ydot^2 + s_zdot^2) / 2 (second order)
    sigma_v = sigma_v_ratio * sigma_u
    qc = 0.5 * geom.rho * (U**2 + sigma_u**2 + 0.5 * (sigma_v**2 + sigma_cross_mps**2)) * geom.A
    return DragEstimate(
        tether_angle_rad=alpha,
        drag_force_n=float(F_D),
        cd=float(cd),
        tether_angle_corrected_rad=alpha_c,
        body_tilt_rad=beta,
        drag_force_corrected_n=float(F_Dc),
        cd_corrected=float(F_Dc / qc),
        reynolds=float(U * geom.D / nu),
        corrections=(
            "antenna moved along the statically tilted body axis "
            f"(tilt {np.degrees(beta):.1f} deg); U^2 + sigma_u^2 + (sigma_v^2 + sigma_cross^2)/2 "
            f"(sigma_v = {sigma_v_ratio} sigma_u; aerostat cross-wind and vertical velocity "
            f"sigma_cross = {sigma_cross_mps:.2f} m/s) in place of U^2"
        ),
    )
