"""Configuration of the simulator: frozen dataclasses, each checked in one place.

Every value defaults to the baseline model (``docs/baseline-model.md``); every effect the
diagnosis may add (the page's last table) is a field of :class:`Effects`, OFF or at its
baseline value by default. :func:`resolve` applies the effects and derives the quantities
the kernels need (``F_B``, ``m``, ``m_e``, ``A``...), so that nothing else in the package has
to know which effect changes what.

Units are SI throughout (m, s, kg, N, rad unless a name ends in ``_deg``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from datas.errors import ConfigError

__all__ = [
    "AerostatParams",
    "TetherParams",
    "WindParams",
    "LateralForceParams",
    "Effects",
    "SimConfig",
    "Resolved",
    "resolve",
    "EFFECT_IDS",
    "EFFECT_PARAMETERS",
    "SCHEMES",
    "flight9",
]

#: Integration schemes selectable by name (see :mod:`datas.sim.integrator`).
SCHEMES: tuple[str, ...] = ("rk4", "imex")


def _check(obj: Any, name: str, ok: bool, what: str) -> None:
    """Raise a ConfigError naming the class, the field and its value."""
    if not ok:
        value = getattr(obj, name)
        raise ConfigError(f"{type(obj).__name__}.{name} must be {what}, got {value!r}")


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _positive(obj: Any, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        _check(obj, name, _finite(v) and v > 0, "a finite number > 0")


def _nonneg(obj: Any, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        _check(obj, name, _finite(v) and v >= 0, "a finite number >= 0")


@dataclass(frozen=True)
class AerostatParams:
    """The aerostat as one rigid body (baseline page, table "Aerostat"; paper Table 3).

    Parameters
    ----------
    D : float
        Diameter (m); frontal area ``A = pi D^2 / 4``.
    V : float
        Envelope volume (m^3); buoyancy ``F_B = rho V g``.
    F_L : float
        Net lift (N); mass ``m = (F_B - F_L) / g``.
    C_D : float
        Drag coefficient of the sphere (-), at ``r_D = r_B``.
    C_a : float
        Added-mass coefficient (-): ``m_e = m + C_a rho V`` (isotropic, translation only).
    Ixx, Izz : float
        Rotational inertia about the CG (kg m^2), ``Iyy = Ixx``; no added inertia.
    r_Bz : float
        Centre of buoyancy and of pressure on the body z axis from the CG (m).
    r_Tz : float
        Confluence point (tether attachment) on the body z axis from the CG (m).
    r_Az : float
        GPS antenna on the body z axis from the CG (m).
    """

    D: float = 3.5
    V: float = 22.45
    F_L: float = 136.5
    C_D: float = 0.56
    C_a: float = 0.5
    Ixx: float = 25.64
    Izz: float = 16.44
    r_Bz: float = 0.52
    r_Tz: float = -3.66
    r_Az: float = -1.23

    def __post_init__(self) -> None:
        _positive(self, "D", "V", "F_L", "C_D", "Ixx", "Izz")
        _nonneg(self, "C_a")
        for name in ("r_Bz", "r_Tz", "r_Az"):
            _check(self, name, _finite(getattr(self, name)), "a finite number")
        _check(self, "r_Tz", self.r_Tz < 0, "< 0 (the confluence point is below the CG)")


@dataclass(frozen=True)
class TetherParams:
    """The main tether, lumped-mass (baseline page, table "Tether").

    Parameters
    ----------
    d : float
        Diameter (m).
    mu : float
        Linear density (kg/m); each free node carries ``mu L / n``.
    EA : float
        Axial stiffness (N).
    BA : float
        Internal damping, dashpot on strain rate (N s).
    C_dn : float
        Normal drag coefficient (-); no tangential drag.
    n : int
        Number of elements (nodes 0..n, node 0 at the winch, node n the confluence point).
    """

    d: float = 1.5e-3
    mu: float = 1.49e-3
    EA: float = 6.55e4
    BA: float = 30.0
    C_dn: float = 1.2
    n: int = 10

    def __post_init__(self) -> None:
        _positive(self, "d", "mu", "EA")
        _nonneg(self, "BA", "C_dn")
        _check(
            self,
            "n",
            isinstance(self.n, int) and not isinstance(self.n, bool) and 2 <= self.n <= 200,
            "an integer in 2..200",
        )


@dataclass(frozen=True)
class WindParams:
    """Mean wind, turbulence and air (baseline page, section "Wind").

    Parameters
    ----------
    U_ref : float
        Mean wind at ``z_ref`` (m/s); ``U(z) = U_ref (z / z_ref)^m``.
    I : float
        Turbulence intensity measured at 10 m, ``sigma_u = I U_ref`` (-).
    m : float
        Shear exponent of the power law (-).
    direction_deg : float
        Mean direction the wind blows FROM, degrees clockwise from true north; the
        simulation frame has x downwind, so this only orients the recorded positions.
    z0 : float
        Roughness length in ``L_u = 25 z^0.35 z0^-0.063`` (m).
    z_ref : float
        Reference height of ``U_ref`` (m).
    z_min : float
        Heights below this are taken as this in the power law (m).
    rho : float
        Air density (kg/m^3).
    g : float
        Gravity (m/s^2).
    turbulence : bool
        False for the mean wind alone (u' = v' = w' = 0 at the aerostat and anemometers).
    anemometer_heights : tuple of float
        Heights of the simulated anemometers (m).
    dt_s : float
        Sample interval of the synthesised turbulence (s), linear interpolation between.
    period_factor : float
        The random-phase series repeat after this many times the segment they cover (>= 1;
        1, periodic on it, as the page's independent implementation evidently is; more
        gives a record's mean and slow wander the scatter of a stationary wind's, as a real
        atmosphere's; see :func:`datas.sim.environment.random_phase_series`).
    """

    U_ref: float = 4.55
    I: float = 0.22
    m: float = 0.11
    direction_deg: float = 76.95
    z0: float = 0.03
    z_ref: float = 10.0
    z_min: float = 0.1
    rho: float = 1.229
    g: float = 9.81
    turbulence: bool = True
    anemometer_heights: tuple[float, ...] = (3.0, 5.0, 10.0)
    dt_s: float = 0.05
    period_factor: float = 1.0

    def __post_init__(self) -> None:
        _nonneg(self, "U_ref", "I", "m")
        _positive(self, "z0", "z_ref", "z_min", "rho", "g", "dt_s")
        _check(self, "direction_deg", _finite(self.direction_deg), "a finite number")
        _check(self, "dt_s", self.dt_s <= 0.05, "<= 0.05 s (the page's wind step)")
        _check(
            self,
            "period_factor",
            _finite(self.period_factor) and 1.0 <= self.period_factor <= 64.0,
            "a number from 1 to 64",
        )
        _check(self, "turbulence", isinstance(self.turbulence, bool), "a bool")
        h = self.anemometer_heights
        _check(
            self,
            "anemometer_heights",
            isinstance(h, tuple) and all(_finite(x) and x > 0 for x in h),
            "a tuple of heights > 0",
        )


@dataclass(frozen=True)
class LateralForceParams:
    """Movement-induced lateral force of the paper's Section IV F (as the page pins it).

    Parameters
    ----------
    enabled : bool
        Apply the force (True in the baseline).
    C_Ymax : float
        Cap coefficient, ``F_max = 0.5 rho U(z_a)^2 A C_Ymax``.
    window_s : float
        Trailing window of the RMS of the CG's lateral displacement (s).
    """

    enabled: bool = True
    C_Ymax: float = 0.25
    window_s: float = 60.0

    def __post_init__(self) -> None:
        _check(self, "enabled", isinstance(self.enabled, bool), "a bool")
        _nonneg(self, "C_Ymax")
        _positive(self, "window_s")


#: Effect ids of the baseline page, in its order ("none" has no parameter).
EFFECT_IDS: tuple[str, ...] = (
    "vertical_gusts",
    "wind_direction_meander",
    "lateral_forcing",
    "turbulence_intensity",
    "turbulence_length_scale",
    "wind_shear",
    "drag_coefficient",
    "tether_stiffness",
    "added_mass",
    "tension_time_offset",
    "position_noise",
    "none",
)

#: Fields of :class:`Effects` that parameterise each effect id.
EFFECT_PARAMETERS: dict[str, tuple[str, ...]] = {
    "vertical_gusts": ("vertical_gusts_sigma_w", "vertical_gusts_L_w"),
    "wind_direction_meander": (
        "wind_direction_meander_sigma_theta_deg",
        "wind_direction_meander_tau_s",
    ),
    "lateral_forcing": ("lateral_forcing_gain",),
    "turbulence_intensity": ("turbulence_intensity_ratio",),
    "turbulence_length_scale": ("turbulence_length_scale_ratio",),
    "wind_shear": ("wind_shear_m",),
    "drag_coefficient": ("drag_coefficient_C_D",),
    "tether_stiffness": ("tether_stiffness_EA",),
    "added_mass": ("added_mass_C_a",),
    "tension_time_offset": ("tension_time_offset_s",),
    "position_noise": ("position_noise_sigma_m",),
    "none": (),
}


@dataclass(frozen=True)
class Effects:
    """The physics the diagnosis may add; every field OFF or at its baseline value.

    A field of ``None`` means "the value of the params" (the baseline). Field names are
    ``<effect id>_<parameter>``; :data:`EFFECT_PARAMETERS` maps ids to fields.

    Parameters
    ----------
    vertical_gusts_sigma_w : float
        Standard deviation of w'(t) at the aerostat (m/s); 0 = off. Von Karman vertical
        spectrum (the form of S_v) with length scale ``vertical_gusts_L_w`` (m).
    wind_direction_meander_sigma_theta_deg : float
        Standard deviation of the wandering mean direction (deg); 0 = off. First-order
        Gauss-Markov process with time constant ``wind_direction_meander_tau_s`` (s).
    lateral_forcing_gain : float
        Scales the whole lateral force, ``F = gain min(F_0, F_max)`` (1 = baseline).
    turbulence_intensity_ratio : float
        sigma_u, sigma_v at the aerostat are this times the 10 m figure (1 = baseline).
    turbulence_length_scale_ratio : float
        L_u, L_v at the aerostat are this times the formula (1 = baseline).
    wind_shear_m : float or None
        Shear exponent seen by the aerostat and tether (None = ``WindParams.m``);
        anemometers keep ``WindParams.m``.
    drag_coefficient_C_D : float or None
        Aerostat C_D (None = ``AerostatParams.C_D``); zeta_y of the lateral force uses it.
    tether_stiffness_EA : float or None
        Tether EA in N (None = ``TetherParams.EA``).
    added_mass_C_a : float or None
        Added-mass coefficient (None = ``AerostatParams.C_a``); omega_n, zeta_y use m_e.
    tension_time_offset_s : float
        Load-cell stamps late by this (s): the reading stamped t was taken at t - offset.
    position_noise_sigma_m : float
        White DGPS noise per axis (m) (0.02 = baseline).
    """

    vertical_gusts_sigma_w: float = 0.0
    vertical_gusts_L_w: float = 20.0
    wind_direction_meander_sigma_theta_deg: float = 0.0
    wind_direction_meander_tau_s: float = 120.0
    lateral_forcing_gain: float = 1.0
    turbulence_intensity_ratio: float = 1.0
    turbulence_length_scale_ratio: float = 1.0
    wind_shear_m: float | None = None
    drag_coefficient_C_D: float | None = None
    tether_stiffness_EA: float | None = None
    added_mass_C_a: float | None = None
    tension_time_offset_s: float = 0.0
    position_noise_sigma_m: float = 0.02

    def __post_init__(self) -> None:
        _nonneg(
            self,
            "vertical_gusts_sigma_w",
            "wind_direction_meander_sigma_theta_deg",
            "lateral_forcing_gain",
            "position_noise_sigma_m",
        )
        _positive(
            self,
            "vertical_gusts_L_w",
            "wind_direction_meander_tau_s",
            "turbulence_intensity_ratio",
            "turbulence_length_scale_ratio",
        )
        _check(
            self,
            "tension_time_offset_s",
            _finite(self.tension_time_offset_s),
            "a finite number",
        )
        for name in ("drag_coefficient_C_D", "tether_stiffness_EA"):
            v = getattr(self, name)
            _check(self, name, v is None or (_finite(v) and v > 0), "None or a number > 0")
        for name in ("wind_shear_m", "added_mass_C_a"):
            v = getattr(self, name)
            _check(self, name, v is None or (_finite(v) and v >= 0), "None or a number >= 0")

    def active(self) -> tuple[str, ...]:
        """Ids of the effects whose parameters differ from the baseline's."""
        base = Effects()
        out = []
        for eid, names in EFFECT_PARAMETERS.items():
            if eid in ("vertical_gusts", "wind_direction_meander"):
                on = getattr(self, names[0]) > 0  # the size parameter switches it on
            else:
                on = any(getattr(self, nm) != getattr(base, nm) for nm in names)
            if on:
                out.append(eid)
        return tuple(out)

    def with_effect(self, effect_id: str, **params: float) -> Effects:
        """A copy with one effect's parameters set, e.g. ``with_effect("added_mass", C_a=0.7)``.

        Parameter names are those after the id in the field name (``sigma_w``, ``C_a``...).
        """
        if effect_id not in EFFECT_PARAMETERS:
            raise ConfigError(f"unknown effect id {effect_id!r}; known: {', '.join(EFFECT_IDS)}")
        allowed = {nm[len(effect_id) + 1 :]: nm for nm in EFFECT_PARAMETERS[effect_id]}
        kw = {}
        for key, value in params.items():
            if key not in allowed:
                raise ConfigError(
                    f"effect {effect_id!r} has no parameter {key!r}; "
                    f"it has {', '.join(allowed) or 'none'}"
                )
            kw[allowed[key]] = value
        return replace(self, **kw)


@dataclass(frozen=True)
class SimConfig:
    """Everything a segment simulation needs besides the tether length, duration and seed.

    Parameters
    ----------
    aerostat, tether, wind, lateral, effects :
        The parts above.
    scheme : str
        Time scheme by name: ``"imex"`` (default, the fast additive Runge-Kutta scheme that
        treats the tether's internal forces implicitly) or ``"rk4"`` (the reference: classical
        RK4 at ``rk4_step_fraction`` of its stability limit). See :mod:`datas.sim.integrator`.
    rk4_step_fraction : float
        RK4 step as a fraction of its stable step (0.6 as on the baseline page).
    imex_step_fraction : float
        IMEX step as a fraction of its step estimate (see ``integrator.imex_step``).
    dt_s : float or None
        Fixed step (s) overriding the scheme's choice (None = from the parameters).
    output_rate_hz : float
        Rate of the recorded state (Hz); the instruments resample from it.
    """

    aerostat: AerostatParams = field(default_factory=AerostatParams)
    tether: TetherParams = field(default_factory=TetherParams)
    wind: WindParams = field(default_factory=WindParams)
    lateral: LateralForceParams = field(default_factory=LateralForceParams)
    effects: Effects = field(default_factory=Effects)
    scheme: str = "imex"
    rk4_step_fraction: float = 0.6
    imex_step_fraction: float = 1.0
    dt_s: float | None = None
    output_rate_hz: float = 50.0

    def __post_init__(self) -> None:
        for name, cls in (
            ("aerostat", AerostatParams),
            ("tether", TetherParams),
            ("wind", WindParams),
            ("lateral", LateralForceParams),
            ("effects", Effects),
        ):
            _check(self, name, isinstance(getattr(self, name), cls), f"a {cls.__name__}")
        _check(self, "scheme", self.scheme in SCHEMES, f"one of {SCHEMES}")
        _check(
            self,
            "rk4_step_fraction",
            _finite(self.rk4_step_fraction) and 0 < self.rk4_step_fraction <= 1,
            "in (0, 1]",
        )
        _check(
            self,
            "imex_step_fraction",
            _finite(self.imex_step_fraction) and 0 < self.imex_step_fraction <= 2,
            "in (0, 2]",
        )
        _check(
            self, "dt_s", self.dt_s is None or (_finite(self.dt_s) and self.dt_s > 0), "None or > 0"
        )
        _check(
            self,
            "output_rate_hz",
            _finite(self.output_rate_hz) and 1 <= self.output_rate_hz <= 1000,
            "in 1..1000 Hz",
        )
        # Physical consistency: the aerostat must have a positive mass.
        F_B = self.wind.rho * self.aerostat.V * self.wind.g
        if not self.aerostat.F_L < F_B:
            raise ConfigError(
                f"AerostatParams.F_L must be below the buoyancy rho V g = {F_B:.2f} N "
                f"(mass m = (F_B - F_L) / g > 0), got {self.aerostat.F_L!r}"
            )

    def replace(self, **changes: Any) -> SimConfig:
        """A copy with top-level fields replaced (``dataclasses.replace``)."""
        return replace(self, **changes)


def flight9(**changes: Any) -> SimConfig:
    """The baseline page's Flight 9 configuration (U_ref 4.55 m/s, I 0.22, m 0.11)."""
    return SimConfig(**changes)


@dataclass(frozen=True)
class Resolved:
    """Effective values after the effects are applied, and the derived quantities (SI).

    ``omega_n``, ``zeta_y``, ``U_za``, ``F_max`` are filled by the integrator once the static
    equilibrium gives the aerostat's mean height ``z_a``.
    """

    L: float
    n: int
    rho: float
    g: float
    D: float
    A: float
    V: float
    F_L: float
    F_B: float
    m: float
    C_a: float
    m_e: float
    C_D: float
    Ixx: float
    Iyy: float
    Izz: float
    r_Bz: float
    r_Dz: float
    r_Tz: float
    r_Az: float
    d: float
    mu: float
    EA: float
    BA: float
    C_dn: float
    l0: float
    m_node: float
    U_ref: float
    m_shear: float
    m_anemometer: float
    z_ref: float
    z_min: float
    z0: float
    I: float
    sigma_u_ratio: float
    L_u_ratio: float
    sigma_w: float
    L_w: float
    sigma_theta_deg: float
    tau_theta_s: float
    lateral_enabled: bool
    lateral_gain: float
    C_Ymax: float
    window_s: float


def resolve(config: SimConfig, L: float) -> Resolved:
    """Apply the effects to the parameters and derive the model's quantities.

    Parameters
    ----------
    config : SimConfig
    L : float
        Unstretched tether length (m).

    Returns
    -------
    Resolved
    """
    if not (_finite(L) and L > 0):
        raise ConfigError(f"tether length L must be a finite number > 0 m, got {L!r}")
    a, t, w, lat, e = config.aerostat, config.tether, config.wind, config.lateral, config.effects
    rho, g = w.rho, w.g
    F_B = rho * a.V * g  # buoyancy, N
    m = (F_B - a.F_L) / g  # aerostat mass, kg
    C_a = a.C_a if e.added_mass_C_a is None else e.added_mass_C_a
    m_e = m + C_a * rho * a.V  # effective mass, isotropic added mass
    C_D = a.C_D if e.drag_coefficient_C_D is None else e.drag_coefficient_C_D
    EA = t.EA if e.tether_stiffness_EA is None else e.tether_stiffness_EA
    m_shear = w.m if e.wind_shear_m is None else e.wind_shear_m
    return Resolved(
        L=float(L),
        n=t.n,
        rho=rho,
        g=g,
        D=a.D,
        A=math.pi * a.D**2 / 4.0,
        V=a.V,
        F_L=a.F_L,
        F_B=F_B,
        m=m,
        C_a=C_a,
        m_e=m_e,
        C_D=C_D,
        Ixx=a.Ixx,
        Iyy=a.Ixx,
        Izz=a.Izz,
        r_Bz=a.r_Bz,
        r_Dz=a.r_Bz,
        r_Tz=a.r_Tz,
        r_Az=a.r_Az,
        d=t.d,
        mu=t.mu,
        EA=EA,
        BA=t.BA,
        C_dn=t.C_dn,
        l0=L / t.n,
        m_node=t.mu * L / t.n,
        U_ref=w.U_ref,
        m_shear=m_shear,
        m_anemometer=w.m,
        z_ref=w.z_ref,
        z_min=w.z_min,
        z0=w.z0,
        I=w.I,
        sigma_u_ratio=e.turbulence_intensity_ratio,
        L_u_ratio=e.turbulence_length_scale_ratio,
        sigma_w=e.vertical_gusts_sigma_w,
        L_w=e.vertical_gusts_L_w,
        sigma_theta_deg=e.wind_direction_meander_sigma_theta_deg,
        tau_theta_s=e.wind_direction_meander_tau_s,
        lateral_enabled=lat.enabled,
        lateral_gain=e.lateral_forcing_gain,
        C_Ymax=lat.C_Ymax,
        window_s=lat.window_s,
    )
