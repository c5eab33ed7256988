"""Physical constants of the baseline page and the effects of its last table."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

# -- the page's aerostat, tether and air ------------------------------------------------
RHO = 1.229  # kg/m^3
G = 9.81  # m/s^2
DIAMETER = 3.5  # m
AREA = math.pi * DIAMETER**2 / 4.0  # 9.621 m^2
VOLUME = 22.45  # m^3
NET_LIFT = 136.5  # N
FREE_LIFT = 172.7  # N (Table 3; metadata only)
BUOYANCY = RHO * VOLUME * G  # 270.67 N
MASS = (BUOYANCY - NET_LIFT) / G  # 13.68 kg
IXX = 25.64  # = Iyy, kg m^2
IZZ = 16.44
R_B = 0.52  # buoyancy and pressure centre, body z from the CG (m)
R_T = -3.66  # confluence point
R_ANT = -1.23  # GPS antenna
CD = 0.56
CA = 0.5  # added-mass coefficient: m_e = m + CA rho V
C_YMAX = 0.25

TETHER_D = 1.5e-3
TETHER_MU = 1.49e-3
TETHER_EA = 6.55e4
TETHER_BA = 30.0
TETHER_CDN = 1.2
N_ELEMENTS = 10

Z0 = 0.03  # roughness length (m), for L_u
ANEMOMETER_HEIGHTS = (3.0, 5.0, 10.0)
POSITION_SIGMA = 0.02  # m per axis
TENSION_SIGMA = 0.2  # N

#: Effect id -> {parameter: baseline value}; ``None`` where the baseline has no value.
EFFECT_PARAMS: dict[str, dict[str, float | None]] = {
    "vertical_gusts": {"sigma_w": None, "L_w": None},
    "wind_direction_meander": {"sigma_theta": None, "tau": None},
    "lateral_forcing": {"gain": 1.0},
    "turbulence_intensity": {"ratio": 1.0},
    "turbulence_length_scale": {"ratio": 1.0},
    "wind_shear": {"m": None},
    "drag_coefficient": {"C_D": CD},
    "tether_stiffness": {"EA": TETHER_EA},
    "added_mass": {"C_a": CA},
    "tension_time_offset": {"offset": 0.0},
    "position_noise": {"sigma": POSITION_SIGMA},
}


def l_u(z: float) -> float:
    """ESDU 74031's along-wind length scale (m) at height z (m), z0 = 0.03 m."""
    return 25.0 * max(z, 0.1) ** 0.35 * Z0**-0.063


@dataclass(frozen=True)
class Physics:
    """Everything the dynamics of one segment needs (effects already applied)."""

    L: float
    U_ref: float
    shear: float  # exponent seen by the aerostat and the tether
    I: float  # turbulence intensity at 10 m (sigma_u = I U_ref)
    n: int = N_ELEMENTS
    C_D: float = CD
    EA: float = TETHER_EA
    C_a: float = CA
    lateral_gain: float = 1.0
    sigma_ratio: float = 1.0
    length_ratio: float = 1.0
    sigma_w: float = 0.0
    L_w: float = 0.0

    @property
    def m_e(self) -> float:
        return MASS + self.C_a * RHO * VOLUME

    @property
    def omega_n(self) -> float:
        return math.sqrt(NET_LIFT / (self.m_e * self.L))

    def u_mean(self, z: float) -> float:
        return self.U_ref * (max(z, 0.1) / 10.0) ** self.shear


@dataclass(frozen=True)
class Effects:
    """The page's last table; every entry OFF unless given."""

    params: dict[str, dict[str, float]] = field(default_factory=dict)

    @classmethod
    def parse(cls, spec: dict[str, dict[str, float]] | None) -> Effects:
        spec = dict(spec or {})
        out: dict[str, dict[str, float]] = {}
        for eid, kv in spec.items():
            if eid == "none":
                continue
            if eid not in EFFECT_PARAMS:
                raise ValueError(f"unknown effect {eid!r}; known: {', '.join(EFFECT_PARAMS)}")
            known = EFFECT_PARAMS[eid]
            for k in kv:
                if k not in known:
                    raise ValueError(f"effect {eid}: unknown parameter {k!r} (has {list(known)})")
            missing = [k for k, v in known.items() if v is None and k not in kv]
            if missing:
                raise ValueError(f"effect {eid}: give {', '.join(missing)}")
            out[eid] = {k: float(kv.get(k, v)) for k, v in known.items()}  # type: ignore[arg-type]
        return cls(out)

    def get(self, eid: str, key: str, default: float) -> float:
        return self.params.get(eid, {}).get(key, default)

    def on(self, eid: str) -> bool:
        return eid in self.params

    def physics(self, L: float, U_ref: float, shear: float, I: float) -> Physics:
        p = Physics(L=L, U_ref=U_ref, shear=self.get("wind_shear", "m", shear), I=I)
        p = replace(
            p,
            C_D=self.get("drag_coefficient", "C_D", CD),
            EA=self.get("tether_stiffness", "EA", TETHER_EA),
            C_a=self.get("added_mass", "C_a", CA),
            lateral_gain=self.get("lateral_forcing", "gain", 1.0),
            sigma_ratio=self.get("turbulence_intensity", "ratio", 1.0),
            length_ratio=self.get("turbulence_length_scale", "ratio", 1.0),
            sigma_w=self.get("vertical_gusts", "sigma_w", 0.0),
            L_w=self.get("vertical_gusts", "L_w", 0.0),
        )
        return p

    def describe(self) -> str:
        if not self.params:
            return "none"
        return "; ".join(
            f"{e}:" + ",".join(f"{k}={v:g}" for k, v in kv.items()) for e, kv in self.params.items()
        )


def parse_effect_option(text: str) -> tuple[str, dict[str, float]]:
    """``vertical_gusts:sigma_w=0.8,L_w=20`` -> (id, params)."""
    eid, _, rest = text.partition(":")
    kv: dict[str, float] = {}
    for part in filter(None, rest.split(",")):
        k, _, v = part.partition("=")
        kv[k.strip()] = float(v)
    return eid.strip(), kv
