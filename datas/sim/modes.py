"""Modal analysis of the linear model (paper Section V, Table 5, Fig. 15): ``datas modes``.

:func:`modal_analysis` linearises the model about its static equilibrium
(:func:`datas.sim.linear.linearize`: central finite differences of ``f(X)``), splits the state
into the longitudinal and lateral subsystems, finds the eigenvalues and modes of each, and
sets Table 5 beside the paper's figures, the closed forms and the baseline page's figures:

- longitudinal: x, z of the free nodes and their rates, the aerostat's x, z, theta (pitch),
  u, w, q -- ``4 (n - 1) + 6`` states (42 for n = 10);
- lateral: y of the free nodes and its rate, the aerostat's y, phi, psi, v, p, r --
  ``2 (n - 1) + 6`` states (24). With the wind along x the equilibrium lies in the x-z
  plane and the cross blocks of the Jacobian vanish (checked, not assumed);
- closed forms: string ``omega_k = (k pi / L) sqrt(T / mu)``, axial spring
  ``sqrt(EA / (L m_e))``, pendulum ``omega_n = sqrt(F_L / (m_e L))`` (eq. 5) and its damping
  ``zeta_x = rho A U C_D / (2 m_e omega_n)``, ``zeta_y = rho A U C_D / (4 m_e omega_n)`` (eq. 9).

:func:`linear_vs_nonlinear` is the paper's check of the linearisation: the linear response
``expm(A t) dX0`` to a small perturbation of each of the aerostat's six position and attitude
states against the nonlinear simulation (:func:`datas.sim.run.simulate_segment` from
``X0 + dX0``, no turbulence, no lateral force) over the first pendulum periods.

Nothing here prints; ``datas.sim.cli`` does.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from datas.errors import ConfigError, DatasError, SimulationError
from datas.sim import kernels as kn
from datas.sim.config import SimConfig
from datas.sim.linear import LinearModel, Mode, linearize, table5_config
from datas.sim.run import simulate_segment

__all__ = [
    "PAPER_TABLE5",
    "PAGE_TABLE5",
    "AEROSTAT_STATES",
    "DEFAULT_PERTURBATIONS",
    "Subsystems",
    "Table5Row",
    "Check",
    "ModalReport",
    "PerturbationResponse",
    "LinearCheck",
    "ModesCheckError",
    "subsystem_indices",
    "split_subsystems",
    "pendulum_modes",
    "perturbation_sizes",
    "modes_config",
    "modal_analysis",
    "mode_shape",
    "linear_vs_nonlinear",
    "plot_mode_shapes",
    "plot_linear_vs_nonlinear",
]

FloatArray = NDArray[np.float64]

#: Table 5 of the paper (rad/s; damping ratios), simulated and analytical
#: (``paper-data.toml`` [table5]; L = 45 m, U = 1 m/s, n = 10).
PAPER_TABLE5: dict[str, tuple[float, float]] = {
    "axial": (7.31, 7.28),
    "string_1": (21.05, 21.14),
    "string_2": (41.45, 42.28),
    "zeta_x": (0.37, 0.36),
    "zeta_y": (0.18, 0.18),
}
PAPER_ORDERS = (42, 24)  # longitudinal, lateral subsystem orders for n = 10

#: The baseline page's figures for the same case ("Numbers the baseline must reproduce").
PAGE_TABLE5: dict[str, float] = {
    "pendulum": 0.322,
    "zeta_x": 0.383,
    "zeta_y": 0.191,
    "rocking": 5.13,
}
FREQ_TOL = 0.03  # frequencies within 3 % (of the page's range)
ZETA_TOL = 0.02  # pendulum damping ratios within 0.02
MAX_REAL = 1e-6  # no eigenvalue with a real part above this (1/s)
CROSS_TOL = 1e-6  # cross blocks below this times max |A|

#: The aerostat's position and attitude states, in the state vector's order.
AEROSTAT_STATES: tuple[str, ...] = ("x", "y", "z", "phi", "theta", "psi")
#: Perturbations of :func:`linear_vs_nonlinear`: 1 cm of each CG coordinate and 1 mrad of
#: each angle, a coordinate's perturbation capped so that it stretches the top element by no
#: more than ``TENSION_FRACTION`` of its tension. Along the tether 1 cm is not small: at 45 m
#: it changes the tension by EA / l0 x 1 cm ~ 146 N, about the tension itself.
DEFAULT_PERTURBATIONS: dict[str, float] = {
    "x": 0.01,
    "y": 0.01,
    "z": 0.01,
    "phi": 1e-3,
    "theta": 1e-3,
    "psi": 1e-3,
}
TENSION_FRACTION = 0.05
LINEAR_TOL = 0.02  # relative RMS difference, linear vs nonlinear


class ModesCheckError(DatasError):
    """A check of the linear model (Table 5, stability, subsystems, linearisation) failed."""


# ---- subsystems -----------------------------------------------------------------------
def subsystem_indices(n: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """State indices of the longitudinal and lateral subsystems for n elements.

    Longitudinal: x, z of the free nodes, their x, z rates, the aerostat's x, z, theta,
    u, w, q (``4 (n - 1) + 6``). Lateral: y of the nodes, its rate, the aerostat's y, phi,
    psi, v, p, r (``2 (n - 1) + 6``). State order: :func:`datas.sim.integrator.state_index`.
    """
    nf = n - 1
    iA = 6 * nf
    lon: list[int] = []
    lat: list[int] = []
    for base in (0, 3 * nf):  # node positions, then node velocities
        for i in range(nf):
            lon += [base + 3 * i, base + 3 * i + 2]
            lat.append(base + 3 * i + 1)
    lon += [iA + k for k in (0, 2, 4, 6, 8, 10)]  # x, z, theta, u, w, q
    lat += [iA + k for k in (1, 3, 5, 7, 9, 11)]  # y, phi, psi, v, p, r
    return tuple(lon), tuple(lat)


def _modes_of(A: FloatArray, idx: tuple[int, ...], size: int) -> tuple[list[Mode], FloatArray]:
    """Oscillatory pairs (by omega, vectors embedded in the full state) and real eigenvalues."""
    lam, vec = np.linalg.eig(A)
    osc = []
    for i in np.argsort(np.abs(lam)):
        if lam[i].imag > 1e-7 * max(1.0, abs(lam[i])):
            w = abs(lam[i])
            v = np.zeros(size, dtype=complex)
            v[list(idx)] = vec[:, i]
            osc.append(Mode(lam[i], w, lam[i].imag, -lam[i].real / w, v))
    real = np.sort(lam[np.abs(lam.imag) <= 1e-7 * np.maximum(1.0, np.abs(lam))].real)
    return osc, real


@dataclass(frozen=True)
class Subsystems:
    """The Jacobian split into its longitudinal and lateral subsystems.

    Attributes
    ----------
    longitudinal, lateral : tuple of int
        State indices of each subsystem (the reordering of the state).
    A_long, A_lat : array
        The diagonal blocks (1/s).
    cross_max : float
        Largest |A_ij| in the two cross blocks (1/s); ~0 at an equilibrium in the x-z plane.
    A_max : float
        Largest |A_ij| overall (1/s), the scale of ``cross_max``.
    long_modes, lat_modes : tuple of Mode
        Oscillatory pairs of each block by increasing omega (vectors in the full state).
    long_real, lat_real : array
        Real eigenvalues of each block (1/s).
    eig_mismatch : float
        Largest distance from an eigenvalue of the full Jacobian to the nearest of the
        blocks', relative to its modulus (0 when the split is exact).
    """

    longitudinal: tuple[int, ...]
    lateral: tuple[int, ...]
    A_long: FloatArray
    A_lat: FloatArray
    cross_max: float
    A_max: float
    long_modes: tuple[Mode, ...]
    lat_modes: tuple[Mode, ...]
    long_real: FloatArray
    lat_real: FloatArray
    eig_mismatch: float

    @property
    def orders(self) -> tuple[int, int]:
        """(longitudinal, lateral) subsystem orders."""
        return len(self.longitudinal), len(self.lateral)

    def subsystem_of(self, mode: Mode) -> str:
        """ "longitudinal" or "lateral": the block with the eigenvalue nearest the mode's."""
        d_lon = min((abs(m.eigenvalue - mode.eigenvalue) for m in self.long_modes), default=1e300)
        d_lat = min((abs(m.eigenvalue - mode.eigenvalue) for m in self.lat_modes), default=1e300)
        return "longitudinal" if d_lon <= d_lat else "lateral"


def split_subsystems(lin: LinearModel) -> Subsystems:
    """Reorder the Jacobian into longitudinal and lateral blocks and analyse each."""
    n = lin.model.n
    lon, lat = subsystem_indices(n)
    J = lin.J
    A_long = J[np.ix_(lon, lon)]
    A_lat = J[np.ix_(lat, lat)]
    cross = max(np.max(np.abs(J[np.ix_(lon, lat)])), np.max(np.abs(J[np.ix_(lat, lon)])))
    lm, lr = _modes_of(A_long, lon, J.shape[0])
    tm, tr = _modes_of(A_lat, lat, J.shape[0])
    blocks = np.concatenate([np.linalg.eigvals(A_long), np.linalg.eigvals(A_lat)])
    mismatch = max(
        float(np.min(np.abs(blocks - lam)) / max(1.0, abs(lam))) for lam in lin.eigenvalues
    )
    return Subsystems(
        longitudinal=lon,
        lateral=lat,
        A_long=A_long,
        A_lat=A_lat,
        cross_max=float(cross),
        A_max=float(np.max(np.abs(J))),
        long_modes=tuple(lm),
        lat_modes=tuple(tm),
        long_real=lr,
        lat_real=tr,
        eig_mismatch=mismatch,
    )


def _top_element(lin: LinearModel) -> tuple[FloatArray, float]:
    """Unit vector of the top element (node n - 1 to the confluence point) and its tension."""
    model = lin.model
    ix = model.index
    X0 = lin.X0
    conf = _confluence(X0[ix["cg"]], X0[ix["euler"]], model.res.r_Tz)
    nodes = X0[ix["node_r"]].reshape(model.nf, 3)
    d = conf - nodes[-1]
    return d / np.linalg.norm(d), float(model.tensions(X0)[-1])


def pendulum_modes(lin: LinearModel, sub: Subsystems) -> tuple[Mode | None, Mode | None]:
    """The in-wind (longitudinal) and cross-wind (lateral) pendulum modes.

    The slowest oscillatory pair of each subsystem below 2 rad/s; where the pendulum is
    over-damped (high wind: zeta_x of eq. 9 grows with U) it is the pair of the subsystem's
    two slowest non-zero real eigenvalues, given as a :class:`Mode` with
    ``omega = sqrt(l1 l2)``, ``zeta = -(l1 + l2) / (2 omega)``, ``omega_d = 0`` and the
    slower root's eigenvector. None if neither is found.
    """
    size = lin.X0.size
    out: list[Mode | None] = []
    for modes, A, idx in (
        (sub.long_modes, sub.A_long, sub.longitudinal),
        (sub.lat_modes, sub.A_lat, sub.lateral),
    ):
        low = [m for m in modes if m.omega < 2.0]
        if low:
            out.append(low[0])
            continue
        lam, vec = np.linalg.eig(A)
        real = [
            i
            for i in np.argsort(np.abs(lam))
            if abs(lam[i].imag) <= 1e-9 * max(1.0, abs(lam[i])) and 1e-6 < abs(lam[i]) < 20.0
        ]
        if len(real) < 2:
            out.append(None)
            continue
        l1, l2 = lam[real[0]].real, lam[real[1]].real
        omega = math.sqrt(l1 * l2)
        v = np.zeros(size, dtype=complex)
        v[list(idx)] = vec[:, real[0]]
        out.append(Mode(complex(-(l1 + l2) / 2, 0.0), omega, 0.0, -(l1 + l2) / (2 * omega), v))
    return out[0], out[1]


def perturbation_sizes(
    lin: LinearModel,
    sizes: Mapping[str, float] | None = None,
    tension_fraction: float = TENSION_FRACTION,
) -> dict[str, float]:
    """Perturbation of each aerostat state for :func:`linear_vs_nonlinear` (m, rad).

    ``sizes`` (default :data:`DEFAULT_PERTURBATIONS`), each CG coordinate capped so that
    ``EA / l0 |e_k . e_top| size <= tension_fraction T_top``: the perturbation must stay
    small against the top element's tension for the linearisation to hold.
    """
    base = dict(DEFAULT_PERTURBATIONS if sizes is None else sizes)
    e_top, T = _top_element(lin)
    res = lin.model.res
    k_top = res.EA / res.l0  # N/m, the top element's axial stiffness
    out = {}
    for name, size in base.items():
        if name not in AEROSTAT_STATES:
            raise ConfigError(
                f"perturbation of {name!r}: expected one of {', '.join(AEROSTAT_STATES)}"
            )
        k = AEROSTAT_STATES.index(name)
        if k < 3 and abs(e_top[k]) > 0:
            cap = tension_fraction * T / (k_top * abs(e_top[k]))
            size = math.copysign(min(abs(size), cap), size)
        out[name] = float(size)
    return out


# ---- Table 5 --------------------------------------------------------------------------
@dataclass(frozen=True)
class Table5Row:
    """One line of Table 5: ours beside the paper, the closed form and the page.

    ``quantity`` is ``"omega"`` (rad/s) or ``"zeta"`` (-); ``paper_sim``, ``paper_analytic``,
    ``page`` are None where the source gives no figure; ``passed`` is None where no check
    applies (not the Table 5 case, or no reference).
    """

    key: str
    name: str
    quantity: str
    subsystem: str
    ours: float
    ours_zeta: float
    paper_sim: float | None
    paper_analytic: float | None
    analytic: float | None
    analytic_formula: str
    page: float | None
    target: str
    passed: bool | None


@dataclass(frozen=True)
class Check:
    """A named check with its value, what it is held to, and the verdict."""

    name: str
    value: float | int | str
    target: str
    passed: bool


@dataclass(frozen=True)
class ModalReport:
    """Result of :func:`modal_analysis` (SI units, rad/s).

    Attributes
    ----------
    L, U, shear, n : float, float, float, int
        Case: tether length (m), wind at 10 m (m/s), shear exponent, elements.
    table5_case : bool
        True for the paper's Table 5 case (L = 45 m, U = 1 m/s uniform, n = 10): only then
        are the paper's and the page's figures checked.
    z_a, theta, T_top, T_mean, U_za, m_e : float
        Equilibrium CG height (m), angle of the winch-to-CG line (rad), top element and mean
        element tension (N), wind at the drag point (m/s), effective mass (kg).
    lin : LinearModel
    subsystems : Subsystems
    rows : tuple of Table5Row
    checks : tuple of Check
    mode_names : dict
        Names of the identified modes by eigenvalue, for plots and listings.
    """

    L: float
    U: float
    shear: float
    n: int
    table5_case: bool
    z_a: float
    theta: float
    T_top: float
    T_mean: float
    U_za: float
    m_e: float
    lin: LinearModel
    subsystems: Subsystems
    rows: tuple[Table5Row, ...]
    checks: tuple[Check, ...]
    mode_names: Mapping[complex, str]

    @property
    def passed(self) -> bool:
        """Every check passed."""
        return all(c.passed for c in self.checks)

    def name_of(self, mode: Mode) -> str:
        """The identified name of a mode ("" if none), matched by eigenvalue."""
        for lam, name in self.mode_names.items():
            if abs(lam - mode.eigenvalue) <= 1e-6 * max(1.0, abs(lam)):
                return name
        return ""

    def to_json(self) -> dict[str, Any]:
        """Every figure of the report as plain JSON types."""
        lin, sub = self.lin, self.subsystems

        def modes(ms: tuple[Mode, ...]) -> list[dict[str, Any]]:
            return [
                {
                    "omega_rad_s": m.omega,
                    "omega_d_rad_s": m.omega_d,
                    "zeta": m.zeta,
                    "eigenvalue": [m.eigenvalue.real, m.eigenvalue.imag],
                    "name": self.name_of(m),
                }
                for m in ms
            ]

        return _plain(
            {
                "case": {
                    "L_m": self.L,
                    "U_ref_mps": self.U,
                    "shear_exponent": self.shear,
                    "elements": self.n,
                    "turbulence": False,
                    "lateral_force": False,
                    "table5_case": self.table5_case,
                },
                "equilibrium": {
                    "z_a_m": self.z_a,
                    "theta_rad": self.theta,
                    "T_top_n": self.T_top,
                    "T_mean_n": self.T_mean,
                    "U_za_mps": self.U_za,
                    "m_e_kg": self.m_e,
                },
                "eigenvalues": {
                    "count": int(lin.eigenvalues.size),
                    "oscillatory_pairs": len(lin.oscillatory),
                    "real": int(lin.real.size),
                    "real_values": lin.real.tolist(),
                    "max_real_part": lin.max_real_part(),
                },
                "subsystems": {
                    "longitudinal_order": sub.orders[0],
                    "lateral_order": sub.orders[1],
                    "paper_orders": list(PAPER_ORDERS),
                    "cross_block_max": sub.cross_max,
                    "jacobian_max": sub.A_max,
                    "eigenvalue_mismatch": sub.eig_mismatch,
                    "longitudinal": {
                        "oscillatory_pairs": len(sub.long_modes),
                        "real": sub.long_real.tolist(),
                        "modes": modes(sub.long_modes),
                    },
                    "lateral": {
                        "oscillatory_pairs": len(sub.lat_modes),
                        "real": sub.lat_real.tolist(),
                        "modes": modes(sub.lat_modes),
                    },
                },
                "table5": [
                    {
                        "key": r.key,
                        "mode": r.name,
                        "quantity": r.quantity,
                        "subsystem": r.subsystem,
                        "ours": r.ours,
                        "ours_zeta": r.ours_zeta,
                        "paper_simulated": r.paper_sim,
                        "paper_analytical": r.paper_analytic,
                        "analytic": r.analytic,
                        "analytic_formula": r.analytic_formula,
                        "page": r.page,
                        "target": r.target,
                        "passed": r.passed,
                    }
                    for r in self.rows
                ],
                "checks": [
                    {"name": c.name, "value": c.value, "target": c.target, "passed": c.passed}
                    for c in self.checks
                ],
                "passed": self.passed,
            }
        )


def modes_config(
    U: float = 1.0, shear: float = 0.0, elements: int = 10, config: SimConfig | None = None
) -> SimConfig:
    """The linear case: wind ``U`` at 10 m with exponent ``shear``, no turbulence, no lateral
    force, the tether in ``elements`` elements (Table 5: U = 1 m/s, shear 0, n = 10)."""
    if not (math.isfinite(U) and U >= 0):
        raise ConfigError(f"wind U must be a finite number >= 0 m/s, got {U!r}")
    c = table5_config(config, U)
    return replace(
        c,
        wind=replace(c.wind, m=float(shear)),
        tether=replace(c.tether, n=int(elements)),
    )


def _in_range(x: float, lo: float, hi: float, tol: float) -> bool:
    return bool((1 - tol) * lo <= x <= (1 + tol) * hi)


def _plain(obj: Any) -> Any:
    """NumPy scalars and arrays inside dicts and lists as plain JSON types (NaN as None)."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        return None if not math.isfinite(obj) else float(obj)
    return obj


def modal_analysis(
    L: float = 45.0,
    U: float = 1.0,
    elements: int = 10,
    shear: float = 0.0,
    config: SimConfig | None = None,
) -> ModalReport:
    """Linearise about the static equilibrium and build Table 5 and its checks.

    Parameters
    ----------
    L : float
        Tether length (m).
    U : float
        Mean wind at 10 m (m/s).
    elements : int
        Tether elements n.
    shear : float
        Shear exponent (0: uniform wind, as in Table 5).
    config : SimConfig, optional
        Other parameters (default: the baseline's).

    Returns
    -------
    ModalReport
    """
    cfg = modes_config(U, shear, elements, config)
    lin = linearize(cfg, L)
    sub = split_subsystems(lin)
    model, res = lin.model, lin.model.res
    ix = model.index
    X0 = lin.X0
    cg = X0[ix["cg"]]
    z_a = float(cg[2])
    theta = float(math.atan2(math.hypot(cg[0], cg[1]), cg[2]))
    tensions = model.tensions(X0)
    T_top, T_mean = float(tensions[-1]), float(np.mean(tensions))
    z_D = z_a + res.r_Dz * math.cos(theta)
    U_za = float(kn.U_mean(z_D, res.U_ref, res.m_shear, res.z_ref, res.z_min))
    n = res.n
    table5 = abs(L - 45.0) < 1e-9 and abs(U - 1.0) < 1e-9 and shear == 0.0 and n == 10

    # closed forms
    omega_n = math.sqrt(res.F_L / (res.m_e * res.L))  # eq. 5, rad/s
    zeta_x = res.rho * res.A * U_za * res.C_D / (2 * res.m_e * omega_n)  # eq. 9
    zeta_y = res.rho * res.A * U_za * res.C_D / (4 * res.m_e * omega_n)  # eq. 9
    omega_axial = math.sqrt(res.EA / (res.L * res.m_e))  # spring on the tether's EA
    c_string = math.sqrt(T_mean / res.mu)  # wave speed, m/s

    px, py = pendulum_modes(lin, sub)
    if px is None or py is None:
        raise SimulationError(f"no pendulum mode found at L = {L} m, U = {U} m/s")
    axial = lin.axial()
    strings = lin.string_modes(2)
    rocking = lin.rocking()
    names: dict[complex, str] = {
        px.eigenvalue: "pendulum (in-wind)",
        py.eigenvalue: "pendulum (cross-wind)",
        axial.eigenvalue: "axial spring",
    }
    for k, m in enumerate(strings, 1):
        names[m.eigenvalue] = f"string {k}"
    for m in rocking:
        names[m.eigenvalue] = "rocking"
    # twins of the string harmonics in the other plane
    for ms in (sub.long_modes, sub.lat_modes):
        for m in ms:
            for k, s in enumerate(strings, 1):
                if m.eigenvalue not in names and abs(m.omega / s.omega - 1) < 0.01:
                    names[m.eigenvalue] = f"string {k}"

    where = {id(px): "longitudinal", id(py): "lateral"}  # pendulums: known by construction

    def freq_row(
        key: str,
        name: str,
        mode: Mode,
        analytic: float | None,
        formula: str,
        lo: float | None,
        hi: float | None,
        page: float | None = None,
    ) -> Table5Row:
        ps, pa = PAPER_TABLE5.get(key, (None, None))
        if lo is None or hi is None or not table5:
            target, ok = "-", None
        else:
            target = (f"{lo:g}" if lo == hi else f"{lo:g}-{hi:g}") + f" within {100 * FREQ_TOL:g} %"
            ok = _in_range(mode.omega, lo, hi, FREQ_TOL)
        return Table5Row(
            key=key,
            name=name,
            quantity="omega",
            subsystem=where.get(id(mode)) or sub.subsystem_of(mode),
            ours=mode.omega,
            ours_zeta=mode.zeta,
            paper_sim=ps,
            paper_analytic=pa,
            analytic=analytic,
            analytic_formula=formula,
            page=page,
            target=target,
            passed=ok,
        )

    def zeta_row(key: str, name: str, mode: Mode, analytic: float, formula: str) -> Table5Row:
        ps, pa = PAPER_TABLE5[key]
        page = PAGE_TABLE5[key]
        return Table5Row(
            key=key,
            name=name,
            quantity="zeta",
            subsystem=where.get(id(mode)) or sub.subsystem_of(mode),
            ours=mode.zeta,
            ours_zeta=mode.zeta,
            paper_sim=ps,
            paper_analytic=pa,
            analytic=analytic,
            analytic_formula=formula,
            page=page,
            target=f"{page:g} +- {ZETA_TOL:g}" if table5 else "-",
            passed=bool(abs(mode.zeta - page) <= ZETA_TOL) if table5 else None,
        )

    rows = [
        freq_row(
            "axial",
            "axial spring mode",
            axial,
            omega_axial,
            "sqrt(EA / (L m_e))",
            *PAPER_TABLE5["axial"][::-1],
        ),
        freq_row(
            "string_1",
            "transverse tether fundamental",
            strings[0],
            math.pi / res.L * c_string,
            "(pi / L) sqrt(T / mu)",
            *PAPER_TABLE5["string_1"],
        ),
        freq_row(
            "string_2",
            "transverse tether 2nd harmonic",
            strings[1],
            2 * math.pi / res.L * c_string,
            "(2 pi / L) sqrt(T / mu)",
            *PAPER_TABLE5["string_2"],
        ),
        freq_row(
            "pendulum_x",
            "pendulum, in-wind (x)",
            px,
            omega_n,
            "sqrt(F_L / (m_e L)) (eq. 5)",
            PAGE_TABLE5["pendulum"],
            PAGE_TABLE5["pendulum"],
            PAGE_TABLE5["pendulum"],
        ),
        freq_row(
            "pendulum_y",
            "pendulum, cross-wind (y)",
            py,
            omega_n,
            "sqrt(F_L / (m_e L)) (eq. 5)",
            PAGE_TABLE5["pendulum"],
            PAGE_TABLE5["pendulum"],
            PAGE_TABLE5["pendulum"],
        ),
        zeta_row(
            "zeta_x",
            "zeta_x (in-wind pendulum)",
            px,
            zeta_x,
            "rho A U C_D / (2 m_e omega_n) (eq. 9)",
        ),
        zeta_row(
            "zeta_y",
            "zeta_y (cross-wind pendulum)",
            py,
            zeta_y,
            "rho A U C_D / (4 m_e omega_n) (eq. 9)",
        ),
    ]
    if rocking:
        lowest = min(rocking, key=lambda m: m.omega)
        rows.append(
            freq_row(
                "rocking",
                "rocking about the confluence point",
                lowest,
                None,
                "-",
                PAGE_TABLE5["rocking"],
                PAGE_TABLE5["rocking"],
                PAGE_TABLE5["rocking"],
            )
        )

    N = lin.eigenvalues.size
    checks = [
        Check(
            "max real part of the eigenvalues (1/s)",
            lin.max_real_part(),
            f"<= {MAX_REAL:g}",
            lin.max_real_part() <= MAX_REAL,
        ),
        Check("eigenvalues", int(N), f"6 n + 6 = {6 * n + 6}", N == 6 * n + 6),
        Check(
            "longitudinal order",
            sub.orders[0],
            f"4 n + 2 = {4 * n + 2}",
            sub.orders[0] == 4 * n + 2,
        ),
        Check("lateral order", sub.orders[1], f"2 n + 4 = {2 * n + 4}", sub.orders[1] == 2 * n + 4),
        Check(
            "cross blocks max |A| / max |A|",
            sub.cross_max / sub.A_max,
            f"<= {CROSS_TOL:g}",
            sub.cross_max <= CROSS_TOL * sub.A_max,
        ),
        Check(
            "blocks' eigenvalues = the full Jacobian's (relative distance)",
            sub.eig_mismatch,
            "<= 1e-6",
            sub.eig_mismatch <= 1e-6,
        ),
    ]
    if table5:
        n_osc, n_real = len(lin.oscillatory), int(lin.real.size)
        checks += [
            Check(
                "subsystem orders = the paper's",
                f"{sub.orders[0]}/{sub.orders[1]}",
                f"{PAPER_ORDERS[0]}/{PAPER_ORDERS[1]}",
                sub.orders == PAPER_ORDERS,
            ),
            Check("oscillatory pairs", n_osc, "32", n_osc == 32),
            Check("real eigenvalues (yaw, neutral)", n_real, "2", n_real == 2),
        ]
        rock = [r for r in rows if r.key == "rocking"]
        checks.append(
            Check(
                "rocking pair zeta",
                rock[0].ours_zeta if rock else float("nan"),
                "< 0.01",
                bool(rock) and rock[0].ours_zeta < 0.01,
            )
        )
        for r in rows:
            if r.passed is not None:
                checks.append(Check(f"{r.name}: {r.quantity}", r.ours, r.target, r.passed))
    return ModalReport(
        L=float(L),
        U=float(U),
        shear=float(shear),
        n=n,
        table5_case=table5,
        z_a=z_a,
        theta=theta,
        T_top=T_top,
        T_mean=T_mean,
        U_za=U_za,
        m_e=res.m_e,
        lin=lin,
        subsystems=sub,
        rows=tuple(rows),
        checks=tuple(checks),
        mode_names=names,
    )


# ---- mode shapes ----------------------------------------------------------------------
def _confluence(cg: FloatArray, euler: FloatArray, r_Tz: float) -> FloatArray:
    phi, theta, psi = euler
    ez = np.array(
        [
            math.cos(phi) * math.sin(theta) * math.cos(psi) + math.sin(phi) * math.sin(psi),
            math.cos(phi) * math.sin(theta) * math.sin(psi) - math.sin(phi) * math.cos(psi),
            math.cos(phi) * math.cos(theta),
        ]
    )
    return cg + r_Tz * ez


def mode_shape(lin: LinearModel, mode: Mode) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Real node displacements of a mode along the tether, as Fig. 15 draws them.

    The eigenvector's phase is turned so that its largest displacement is real and positive;
    the real part is then scaled to a largest displacement of 1.

    Returns
    -------
    nodes0 : (n + 1, 3) array
        Equilibrium positions of nodes 0 (winch) .. n (confluence point), m.
    shape : (n + 1, 3) array
        Displacements of the same nodes (largest 1); node 0 is fixed.
    cg_shape : (3,) array
        Displacement of the CG on the same scale.
    """
    model = lin.model
    ix, nf, r_Tz = model.index, model.nf, model.res.r_Tz
    X0, v = lin.X0, mode.vector
    cg0, eu0 = X0[ix["cg"]], X0[ix["euler"]]
    conf0 = _confluence(cg0, eu0, r_Tz)
    # d r_T = d cg + r_Tz (d e_z / d euler) d euler, derivative by central differences
    D = np.empty((3, 3))
    h = 1e-6
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        D[:, j] = (_confluence(cg0, eu0 + e, r_Tz) - _confluence(cg0, eu0 - e, r_Tz)) / (2 * h)
    d_nodes = v[ix["node_r"]].reshape(nf, 3)
    d_cg = v[ix["cg"]]
    d_conf = d_cg + D @ v[ix["euler"]]
    disp = np.vstack([np.zeros((1, 3)), d_nodes, d_conf[None, :]])
    flat = np.concatenate([disp.ravel(), d_cg])
    k = int(np.argmax(np.abs(flat)))
    rot = np.conj(flat[k]) / abs(flat[k]) if abs(flat[k]) > 0 else 1.0
    disp, d_cg = (disp * rot).real, (d_cg * rot).real
    scale = max(np.max(np.abs(disp)), np.max(np.abs(d_cg)), 1e-300)
    nodes0 = np.vstack([np.zeros((1, 3)), X0[ix["node_r"]].reshape(nf, 3), conf0[None, :]])
    return nodes0, disp / scale, d_cg / scale


def plot_mode_shapes(report: ModalReport, path: str | Path, count: int = 4) -> Path:
    """The ``count`` lowest longitudinal and lateral modes (Fig. 15) as a PNG.

    Top row: longitudinal modes in the x-z plane; bottom row: lateral modes, y against
    height. The equilibrium is dashed, the mode at its two extremes solid and light,
    displacements drawn at a tenth of the tether length.
    """
    from matplotlib.figure import Figure

    lin, sub = report.lin, report.subsystems
    fig = Figure(figsize=(3.2 * count, 8.0), layout="constrained")
    axes = fig.subplots(2, count, squeeze=False)
    amp = 0.1 * report.L
    cg0 = lin.X0[lin.model.index["cg"]]
    for row, (label, modes, h_axis) in enumerate(
        (("longitudinal", sub.long_modes, 0), ("lateral", sub.lat_modes, 1))
    ):
        for col in range(count):
            ax = axes[row][col]
            if col >= len(modes):
                ax.set_axis_off()
                continue
            m = modes[col]
            nodes0, shape, cg_shape = mode_shape(lin, m)
            ax.plot(nodes0[:, h_axis], nodes0[:, 2], "k--", lw=0.8, label="equilibrium")
            for sign, style in ((1.0, "C0-o"), (-1.0, "C1-o")):
                pts = nodes0 + sign * amp * shape
                ax.plot(pts[:, h_axis], pts[:, 2], style, ms=3, lw=1.2, alpha=0.9)
                c = cg0 + sign * amp * cg_shape
                ax.plot([pts[-1, h_axis], c[h_axis]], [pts[-1, 2], c[2]], "-", color="0.5")
                ax.plot(c[h_axis], c[2], "s", color=style[:2], ms=6)
            name = report.name_of(m)
            ax.set_title(
                f"{label} {col + 1}"
                + (f": {name}" if name else "")
                + f"\nomega {m.omega:.3g} rad/s, zeta {m.zeta:.3g}",
                fontsize=9,
            )
            ax.set_xlabel(("x (m, downwind)", "y (m)")[h_axis])
            ax.set_ylabel("z (m)")
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(alpha=0.3)
    fig.suptitle(
        f"Modes of the tethered sphere (cf. Fig. 15): L = {report.L:g} m, U = {report.U:g} m/s, "
        f"n = {report.n}; displacements at {amp:g} m"
    )
    p = Path(path)
    fig.savefig(p, dpi=110)
    return p


# ---- linear against nonlinear -----------------------------------------------------------
@dataclass(frozen=True)
class PerturbationResponse:
    """The linear and nonlinear responses to a perturbation of one aerostat state.

    Attributes
    ----------
    state : str
        One of :data:`AEROSTAT_STATES`.
    size : float
        The perturbation (m or rad).
    t_s : (N,) array
    linear, nonlinear : (N, 6) array
        Deviations of x, y, z (m) and phi, theta, psi (rad) from the equilibrium.
    rel_rms : float
        RMS over time of the difference, over the RMS of the linear response; the six
        states combined, angles times the confluence arm |r_Tz| to make them metres.
    """

    state: str
    size: float
    t_s: FloatArray
    linear: FloatArray
    nonlinear: FloatArray
    rel_rms: float


@dataclass(frozen=True)
class LinearCheck:
    """Result of :func:`linear_vs_nonlinear`."""

    L: float
    U: float
    shear: float
    scheme: str
    periods: float
    duration_s: float
    tolerance: float
    responses: tuple[PerturbationResponse, ...]

    @property
    def worst(self) -> float:
        """The largest relative RMS difference."""
        return max(r.rel_rms for r in self.responses)

    @property
    def passed(self) -> bool:
        return self.worst <= self.tolerance

    def to_json(self) -> dict[str, Any]:
        """Every figure of the check as plain JSON types (the time series left out)."""
        return _plain(
            {
                "L_m": self.L,
                "U_ref_mps": self.U,
                "shear_exponent": self.shear,
                "scheme": self.scheme,
                "pendulum_periods": self.periods,
                "duration_s": self.duration_s,
                "tolerance": self.tolerance,
                "metric": "RMS of (nonlinear - linear) over RMS of linear, x y z (m) and "
                "phi theta psi x |r_Tz| combined",
                "perturbations": [
                    {"state": r.state, "size": r.size, "rel_rms": r.rel_rms} for r in self.responses
                ],
                "worst": self.worst,
                "passed": self.passed,
            }
        )


def linear_vs_nonlinear(
    L: float = 45.0,
    U: float = 1.0,
    elements: int = 10,
    shear: float = 0.0,
    perturbations: Mapping[str, float] | None = None,
    periods: float = 2.0,
    scheme: str = "rk4",
    config: SimConfig | None = None,
    lin: LinearModel | None = None,
    tension_fraction: float = TENSION_FRACTION,
) -> LinearCheck:
    """The paper's check of the linearisation: ``expm(A t) dX0`` against the simulation.

    Parameters
    ----------
    L, U, elements, shear :
        The case (as :func:`modal_analysis`).
    perturbations : dict, optional
        ``{state: size}`` for states of :data:`AEROSTAT_STATES` (m, rad), one run each;
        default :data:`DEFAULT_PERTURBATIONS`; capped by :func:`perturbation_sizes`.
    periods : float
        Length of the comparison in periods of the slower pendulum pair.
    scheme : str
        Scheme of the nonlinear run ("rk4", the paper's, or "imex").
    config : SimConfig, optional
        Other parameters.
    lin : LinearModel, optional
        A linearisation of the same case, to reuse.
    tension_fraction : float
        Cap of the position perturbations (fraction of the top tension; ``inf``: no cap).

    Returns
    -------
    LinearCheck
    """
    cfg = replace(modes_config(U, shear, elements, config), scheme=scheme)
    lin = linearize(cfg, L) if lin is None else lin
    pert = perturbation_sizes(lin, perturbations, tension_fraction)
    omegas = [m.omega for m in pendulum_modes(lin, split_subsystems(lin)) if m is not None]
    res = lin.model.res
    omega_p = min(omegas) if omegas else math.sqrt(res.F_L / (res.m_e * res.L))  # eq. 5
    duration = periods * 2 * math.pi / omega_p
    iA = lin.model.index["cg"].start
    w = np.array([1.0, 1.0, 1.0, *([abs(lin.model.res.r_Tz)] * 3)])
    dt_out = 1.0 / cfg.output_rate_hz
    Phi = expm(lin.J * dt_out)  # one output step of the linear model
    out = []
    for name, size in pert.items():
        k = AEROSTAT_STATES.index(name)
        dX = np.zeros(lin.X0.size)
        dX[iA + k] = size
        r = simulate_segment(cfg, L, duration, seed=0, X_start=lin.X0 + dX)
        nl = np.concatenate([r.cg_m, r.euler_rad], axis=1) - lin.X0[iA : iA + 6]
        x = dX.copy()
        li = np.empty_like(nl)
        for i in range(nl.shape[0]):
            li[i] = x[iA : iA + 6]
            x = Phi @ x
        d = (nl - li) * w
        ref = li * w
        rel = float(np.sqrt(np.mean(np.sum(d**2, 1))) / np.sqrt(np.mean(np.sum(ref**2, 1))))
        out.append(PerturbationResponse(name, float(size), r.t_s, li, nl, rel))
    return LinearCheck(
        L=float(L),
        U=float(U),
        shear=float(shear),
        scheme=scheme,
        periods=float(periods),
        duration_s=float(duration),
        tolerance=LINEAR_TOL,
        responses=tuple(out),
    )


def plot_linear_vs_nonlinear(check: LinearCheck, path: str | Path) -> Path:
    """Each perturbed state's response, linear against nonlinear, as a PNG."""
    from matplotlib.figure import Figure

    k = len(check.responses)
    cols = 3
    rows = max(1, math.ceil(k / cols))
    fig = Figure(figsize=(4.2 * cols, 3.0 * rows), layout="constrained")
    axes = np.atleast_2d(fig.subplots(rows, cols, squeeze=False))
    for i, r in enumerate(check.responses):
        ax = axes[i // cols][i % cols]
        j = AEROSTAT_STATES.index(r.state)
        unit, f = ("mm", 1e3) if j < 3 else ("mrad", 1e3)
        ax.plot(r.t_s, f * r.linear[:, j], "C0-", lw=1.5, label="linear: expm(A t) dX0")
        ax.plot(r.t_s, f * r.nonlinear[:, j], "C3--", lw=1.0, label="nonlinear simulation")
        ax.set_title(
            f"d{r.state}(0) = {f * r.size:.3g} {unit}: rel. RMS diff. {100 * r.rel_rms:.2f} %",
            fontsize=9,
        )
        span = f * max(np.ptp(r.linear[:, j]), np.ptp(r.nonlinear[:, j]))
        if span < 0.05 * abs(f * r.size):  # a neutral state (yaw): show it against its size
            ax.set_ylim(-0.1 * f * abs(r.size), 1.2 * f * abs(r.size))
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"d{r.state} ({unit})")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=8)
    for i in range(k, rows * cols):
        axes[i // cols][i % cols].set_axis_off()
    fig.suptitle(
        f"Linear vs nonlinear response ({check.scheme}): L = {check.L:g} m, U = {check.U:g} m/s, "
        f"{check.periods:g} pendulum periods ({check.duration_s:.1f} s)"
    )
    p = Path(path)
    fig.savefig(p, dpi=110)
    return p
