"""The integrator: owns the state vector, finds the static start, picks and runs the scheme.

State
-----
``X`` has ``6 n + 6`` entries (66 for n = 10), in this order (see :mod:`datas.sim.kernels`):
positions of the n - 1 free nodes (3 each, node-major), their velocities, then the aerostat's
12 states: CG position (x, y, z), Euler angles (phi, theta, psi; Z-Y-X), body velocity
(u, v, w), body rates (p, q, r). Inertial frame: x downwind, y transverse, z up, origin at the
winch. :class:`Model` exposes the right-hand side ``f(X)`` to Python (for the Jacobian of
:mod:`datas.sim.linear`, and tests).

Schemes (picked by name, as MoorDyn's ``create_time_scheme``)
-------------------------------------------------------------
``"rk4"`` -- the reference, as in the paper: classical fourth-order Runge-Kutta at a fixed
step, ``rk4_step_fraction`` (0.6) of its stable step. The stable step is set by the fastest
axial mode of the tether's nodes on the element spring-dashpots. For a fixed-fixed chain of
n - 1 node masses ``m = mu L / n`` on springs ``k = EA / l0`` and dashpots ``c = BA / l0``
(``l0 = L / n``) the modes are ``m s^2 + mu_j c s + mu_j k = 0``, ``mu_j = 2 - 2 cos(j pi / n)``;
:func:`rk4_stable_step` takes the largest h with ``|R(h s)| <= 1`` for all of them,
``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24``. For Flight 9 it gives 8.5e-5 s at 15 m
(over-damped, a real eigenvalue near -3.3e4 /s), 6.4e-4 s at 30 m (critically damped),
9.2e-4 s at 45 m; :func:`datas.sim.linear.rk4_stable_step_jacobian` confirms it from the
full Jacobian's eigenvalues.

``"imex"`` -- the fast scheme: the additive Runge-Kutta method ARK3(2)4L[2]SA of Kennedy &
Carpenter (2003, Appl. Numer. Math. 44, 139-181), third order, four stages, its implicit
part an L-stable, stiffly accurate ESDIRK. The right-hand side is split as f = f_E + f_I:

- f_I (implicit): for the free nodes, dr/dt = v and the internal forces of every element
  (spring EA eps and dashpot BA d(eps)/dt, slack => 0) divided by the node mass;
- f_E (explicit): everything else -- drag and gravity on the nodes, and the whole aerostat
  (eqs. 6-7, including the force of element n on it, the wind, the lateral force).

Each implicit stage solves ``Y = Z + gamma H f_I(Y)`` for the node states with the aerostat
held at its (explicit) stage value, by Newton's method on the node velocities; the Newton
matrix ``I + (gamma H / m)(gamma H K + C)`` is block-tridiagonal (3x3 blocks, one per free
node; per element ``K = EA/l0 e e^T + T/l (I - e e^T)``, ``C = BA/l0 e e^T``), factored once
per step by a block Thomas algorithm and reused by the three stages (refreshed if Newton is
slow). The light nodes' axial spring-dashpot modes (1e3 - 3e4 /s) are then damped by the
L-stable implicit part instead of setting the step; the step is set by the explicit part
(the aerostat, whose slowest-to-resolve motions are the tether's axial mode, 7-13 rad/s, and
the aerostat rocking on the top element) and by accuracy: :func:`imex_step`. The modes that
matter to the statistics (pendulum 0.3 rad/s, rocking 5 rad/s, axial 7-13 rad/s, the first
string modes 21-42 rad/s) are resolved at that step; the reference check in
``datas/sim/reference_check.py --schemes`` compares both schemes on the same seeds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from datas.errors import SimulationError
from datas.sim import kernels as kn
from datas.sim.config import SCHEMES, Resolved, SimConfig

__all__ = [
    "Model",
    "build_P",
    "static_equilibrium",
    "LateralCoefficients",
    "lateral_coefficients",
    "rk4_amplification",
    "rk4_limit",
    "axial_chain_eigenvalues",
    "rk4_stable_step",
    "imex_step",
    "choose_step",
    "TimeScheme",
    "create_time_scheme",
    "state_index",
]

FloatArray = NDArray[np.float64]


def state_index(n: int) -> dict[str, slice]:
    """Slices of the state vector for n elements (names as in the module docstring)."""
    nf = n - 1
    iA = 6 * nf
    return {
        "node_r": slice(0, 3 * nf),
        "node_v": slice(3 * nf, 6 * nf),
        "cg": slice(iA, iA + 3),
        "euler": slice(iA + 3, iA + 6),
        "vb": slice(iA + 6, iA + 9),
        "omega": slice(iA + 9, iA + 12),
    }


@dataclass(frozen=True)
class LateralCoefficients:
    """Constants of the lateral force for one segment (Section IV F; SI units).

    ``omega_n = sqrt(F_L / (m_e L))`` (eq. 5), ``zeta_y = rho A U_za C_D / (4 m_e omega_n)``
    (eq. 9), ``F_max = 0.5 rho U_za^2 A C_Ymax``, ``F_0 = F0_per_m * y_rms`` with
    ``F0_per_m = 2 sqrt(2) m_e zeta_y omega_n^2``; ``gain`` scales both F_0 and F_max.
    """

    z_a: float
    U_za: float
    omega_n: float
    zeta_y: float
    F_max: float
    F0_per_m: float
    gain: float
    enabled: bool


def lateral_coefficients(res: Resolved, z_a: float) -> LateralCoefficients:
    """Lateral-force constants at the aerostat's mean height z_a (m)."""
    U_za = float(kn.U_mean(z_a, res.U_ref, res.m_shear, res.z_ref, res.z_min))
    omega_n = math.sqrt(res.F_L / (res.m_e * res.L))  # eq. 5, rad/s
    zeta_y = res.rho * res.A * U_za * res.C_D / (4.0 * res.m_e * omega_n)  # eq. 9
    F_max = 0.5 * res.rho * U_za**2 * res.A * res.C_Ymax
    F0_per_m = 2.0 * math.sqrt(2.0) * res.m_e * zeta_y * omega_n**2  # F_0 = 2 Y_amp m_e zeta w^2
    return LateralCoefficients(
        z_a=float(z_a),
        U_za=U_za,
        omega_n=omega_n,
        zeta_y=zeta_y,
        F_max=F_max,
        F0_per_m=F0_per_m,
        gain=res.lateral_gain,
        enabled=res.lateral_enabled,
    )


def build_P(
    res: Resolved, dtw: float = 0.05, lateral: LateralCoefficients | None = None
) -> FloatArray:
    """Pack the resolved parameters into the kernels' float64 array (indices ``kn.P_*``)."""
    P = np.zeros(kn.P_SIZE)
    P[kn.P_N] = res.n
    P[kn.P_L0] = res.l0
    P[kn.P_MNODE] = res.m_node
    P[kn.P_EA] = res.EA
    P[kn.P_BA] = res.BA
    P[kn.P_DT] = res.d
    P[kn.P_CDN] = res.C_dn
    P[kn.P_RHO] = res.rho
    P[kn.P_G] = res.g
    P[kn.P_UREF] = res.U_ref
    P[kn.P_MSH] = res.m_shear
    P[kn.P_ZREF] = res.z_ref
    P[kn.P_ZMIN] = res.z_min
    P[kn.P_ME] = res.m_e
    P[kn.P_MASS] = res.m
    P[kn.P_FB] = res.F_B
    P[kn.P_IXX] = res.Ixx
    P[kn.P_IYY] = res.Iyy
    P[kn.P_IZZ] = res.Izz
    P[kn.P_RBZ] = res.r_Bz
    P[kn.P_RDZ] = res.r_Dz
    P[kn.P_RTZ] = res.r_Tz
    P[kn.P_CD] = res.C_D
    P[kn.P_AREA] = res.A
    P[kn.P_DTW] = dtw
    if lateral is not None and lateral.enabled:
        P[kn.P_LATON] = 1.0
        P[kn.P_OMN] = lateral.omega_n
        P[kn.P_FMAX] = lateral.gain * lateral.F_max
        P[kn.P_F0C] = lateral.gain * lateral.F0_per_m
    return P


class Model:
    """The model of one segment as a Python-callable right-hand side.

    Parameters
    ----------
    res : Resolved
        Parameters with the effects applied (:func:`datas.sim.config.resolve`).
    W : (4, N_w) array, optional
        u', v', w' (m/s) and the meander beta (rad) every ``dtw`` seconds; default: no
        turbulence, beta = ``beta0``.
    dtw : float
        Sample interval of W (s).
    lateral : LateralCoefficients, optional
        The lateral force's constants; default off.
    beta0 : float
        Constant meander angle when W is not given (rad).

    Notes
    -----
    ``f(X, t, amp)`` is the full right-hand side, ``amp`` the lateral force's amplitude
    min(F_0, F_max) (N; F = amp sin(omega_n t)). The state order is :func:`state_index`.
    """

    def __init__(
        self,
        res: Resolved,
        W: FloatArray | None = None,
        dtw: float = 0.05,
        lateral: LateralCoefficients | None = None,
        beta0: float = 0.0,
    ) -> None:
        self.res = res
        self.n = res.n
        self.nf = res.n - 1
        self.size = 6 * res.n + 6
        if W is None:
            W = np.zeros((4, 2))
            W[3, :] = beta0
        self.W = np.ascontiguousarray(W, dtype=np.float64)
        if self.W.ndim != 2 or self.W.shape[0] != 4 or self.W.shape[1] < 2:
            raise SimulationError(f"wind input W must have shape (4, N >= 2), got {self.W.shape}")
        self.lateral = lateral
        self.P = build_P(res, dtw, lateral)
        self.index = state_index(res.n)

    def _check(self, X: FloatArray) -> FloatArray:
        X = np.ascontiguousarray(X, dtype=np.float64)
        if X.shape != (self.size,):
            raise SimulationError(f"state must have shape ({self.size},), got {X.shape}")
        return X

    def f(self, X: FloatArray, t: float = 0.0, amp: float = 0.0) -> FloatArray:
        """Full right-hand side dX/dt (units of X per second)."""
        X = self._check(X)
        dX = np.empty(self.size)
        kn.rhs_eval(float(t), X, self.P, self.W, float(amp), 0, dX, np.empty(self.n))
        return dX

    def f_explicit(self, X: FloatArray, t: float = 0.0, amp: float = 0.0) -> FloatArray:
        """The explicit part f_E of the IMEX split."""
        X = self._check(X)
        dX = np.empty(self.size)
        kn.rhs_eval(float(t), X, self.P, self.W, float(amp), 1, dX, np.empty(self.n))
        return dX

    def f_implicit(self, X: FloatArray) -> FloatArray:
        """The implicit part f_I of the IMEX split (f = f_E + f_I)."""
        X = self._check(X)
        dX = np.empty(self.size)
        kn.rhs_eval(0.0, X, self.P, self.W, 0.0, 2, dX, np.empty(self.n))
        return dX

    def tensions(self, X: FloatArray, t: float = 0.0) -> FloatArray:
        """Tension of each element, winch (element 1) first (N)."""
        X = self._check(X)
        T = np.empty(self.n)
        kn.rhs_eval(float(t), X, self.P, self.W, 0.0, 0, np.empty(self.size), T)
        return T

    def pack(
        self,
        node_r: FloatArray,
        cg: FloatArray,
        euler: FloatArray = (0.0, 0.0, 0.0),
        node_v: FloatArray | None = None,
        vb: FloatArray = (0.0, 0.0, 0.0),
        omega: FloatArray = (0.0, 0.0, 0.0),
    ) -> FloatArray:
        """Build a state vector from its parts (node arrays of shape (n - 1, 3))."""
        X = np.zeros(self.size)
        ix = self.index
        X[ix["node_r"]] = np.asarray(node_r, dtype=float).reshape(-1)
        if node_v is not None:
            X[ix["node_v"]] = np.asarray(node_v, dtype=float).reshape(-1)
        X[ix["cg"]] = cg
        X[ix["euler"]] = euler
        X[ix["vb"]] = vb
        X[ix["omega"]] = omega
        return X

    def unpack(self, X: FloatArray) -> dict[str, FloatArray]:
        """The parts of a state vector (node arrays of shape (n - 1, 3))."""
        X = self._check(X)
        out = {k: X[s].copy() for k, s in self.index.items()}
        out["node_r"] = out["node_r"].reshape(-1, 3)
        out["node_v"] = out["node_v"].reshape(-1, 3)
        return out


def _eq_unknowns_to_state(model: Model, q: FloatArray) -> FloatArray:
    nf = model.nf
    X = np.zeros(model.size)
    X[: 3 * nf] = q[: 3 * nf]
    iA = 6 * nf
    X[iA : iA + 3] = q[3 * nf : 3 * nf + 3]
    X[iA + 3] = q[3 * nf + 3]  # phi
    X[iA + 4] = q[3 * nf + 4]  # theta; psi = 0 (yaw is neutral)
    return X


def _eq_residual(model: Model, q: FloatArray) -> FloatArray:
    """Net forces (N) on the free nodes and the aerostat, and its moments (N m), at rest."""
    nf = model.nf
    res = model.res
    X = _eq_unknowns_to_state(model, q)
    dX = model.f(X)
    iA = 6 * nf
    r = np.empty(3 * nf + 5)
    r[: 3 * nf] = res.m_node * dX[3 * nf : 6 * nf]
    r[3 * nf : 3 * nf + 3] = res.m_e * dX[iA + 6 : iA + 9]
    r[3 * nf + 3] = res.Ixx * dX[iA + 9]
    r[3 * nf + 4] = res.Iyy * dX[iA + 10]
    return r


def static_equilibrium(model: Model, tol_N: float = 1e-7, max_iter: int = 60) -> FloatArray:
    """The state at rest in the mean wind (no turbulence, no lateral force).

    Newton's method with a finite-difference Jacobian and a backtracking line search on the
    net forces and moments, from the straight tether of a point aerostat at the angle
    ``atan(D / F_L)``. Yaw is neutral (every force acts on the body z axis), psi = 0.

    Parameters
    ----------
    model : Model
        Its wind input W supplies the direction beta at t = 0; turbulence is ignored.
    tol_N : float
        Largest residual force accepted (N).

    Returns
    -------
    X0 : (6n+6,) array
    """
    res = model.res
    beta0 = float(model.W[3, 0])
    static = Model(res, None, lateral=None, beta0=beta0)  # mean wind only
    n, nf = res.n, res.n - 1
    # initial guess: point aerostat on a straight, stretched tether
    alpha, T = 0.0, res.F_L
    for _ in range(50):
        Ls = res.L * (1.0 + T / res.EA)
        zD = Ls * math.cos(alpha) - res.r_Tz + res.r_Dz
        U = float(kn.U_mean(zD, res.U_ref, res.m_shear, res.z_ref, res.z_min))
        D = 0.5 * res.rho * res.A * res.C_D * U * U
        alpha = math.atan2(D, res.F_L)
        T = math.hypot(D, res.F_L)
    Ls = res.L * (1.0 + T / res.EA)
    heading = np.array([math.cos(beta0), -math.sin(beta0), 0.0])
    line = math.sin(alpha) * heading + math.cos(alpha) * np.array([0.0, 0.0, 1.0])
    q = np.zeros(3 * nf + 5)
    for i in range(nf):
        q[3 * i : 3 * i + 3] = Ls * (i + 1) / n * line
    # the body's axis along the tether (the tether's moment about the CG dominates)
    q[3 * nf : 3 * nf + 3] = Ls * line - res.r_Tz * line
    q[3 * nf + 3] = math.asin(line[1] * -1.0)  # R e_z = (c_phi s_theta, -s_phi, c_phi c_theta)
    q[3 * nf + 4] = math.atan2(line[0], line[2])
    r = _eq_residual(static, q)
    norm = np.max(np.abs(r))
    h = 1e-7
    for _ in range(max_iter):
        if norm < tol_N:
            break
        J = np.empty((q.size, q.size))
        for j in range(q.size):
            dq = np.zeros(q.size)
            dq[j] = h
            J[:, j] = (_eq_residual(static, q + dq) - _eq_residual(static, q - dq)) / (2 * h)
        try:
            step = np.linalg.solve(J, -r)
        except np.linalg.LinAlgError as exc:
            raise SimulationError(
                f"static equilibrium: singular Jacobian at L = {res.L} m"
            ) from exc
        lam = 1.0
        while lam > 1e-4:
            q_new = q + lam * step
            r_new = _eq_residual(static, q_new)
            n_new = np.max(np.abs(r_new))
            if np.isfinite(n_new) and n_new < norm:
                break
            lam *= 0.5
        else:
            break
        q, r, norm = q_new, r_new, n_new
    if not norm < max(tol_N, 1e-5):
        raise SimulationError(
            f"static equilibrium did not converge at L = {res.L} m: residual {norm:.3g} N"
        )
    return _eq_unknowns_to_state(static, q)


# ---- step selection ---------------------------------------------------------------------
def rk4_amplification(z: complex | NDArray[np.complex128]) -> NDArray[np.float64]:
    """|R(z)| of classical RK4, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24."""
    z = np.asarray(z, dtype=complex)
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def rk4_limit(eigenvalues: NDArray[np.complex128], ignore_below: float = 1e-6) -> float:
    """Largest step (s) for which RK4 is stable on every eigenvalue (1/s) given.

    For each eigenvalue s with Re(s) <= 0 and |s| > ignore_below, the first h along the ray
    at which |R(h s)| exceeds 1 (found on a fine grid, then by bisection); the minimum over
    eigenvalues. Eigenvalues with a positive real part are ignored (no step stabilises them).
    """
    lam = np.asarray(eigenvalues, dtype=complex).ravel()
    lam = lam[(np.abs(lam) > ignore_below) & (lam.real <= 1e-12)]
    if lam.size == 0:
        return math.inf
    unit = lam / np.abs(lam)
    x = np.linspace(1e-3, 4.0, 4000)
    best = math.inf
    for s, u in zip(lam, unit, strict=True):
        a = rk4_amplification(x * u)
        bad = np.nonzero(a > 1.0 + 1e-12)[0]
        if bad.size == 0:
            continue
        hi = x[bad[0]]
        lo = x[bad[0] - 1] if bad[0] > 0 else 0.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if rk4_amplification(mid * u) > 1.0 + 1e-12:
                hi = mid
            else:
                lo = mid
        best = min(best, lo / abs(s))
    return best


def axial_chain_eigenvalues(res: Resolved) -> NDArray[np.complex128]:
    """Eigenvalues (1/s) of the free nodes' axial motion on the element spring-dashpots.

    Fixed-fixed chain of n - 1 masses ``m = mu L / n``, springs ``k = EA / l0`` and dashpots
    ``c = BA / l0``: ``m s^2 + mu_j c s + mu_j k = 0``, ``mu_j = 2 - 2 cos(j pi / n)``.
    """
    j = np.arange(1, res.n)
    mu_j = 2.0 - 2.0 * np.cos(j * np.pi / res.n)
    k = res.EA / res.l0
    c = res.BA / res.l0
    m = res.m_node
    a = mu_j * c / (2 * m)
    disc = (a**2 - mu_j * k / m).astype(complex)
    root = np.sqrt(disc)
    return np.concatenate([-a + root, -a - root])


def rk4_stable_step(res: Resolved) -> float:
    """RK4's stable step (s) from the tether's axial spring-dashpot modes (analytic)."""
    return rk4_limit(axial_chain_eigenvalues(res))


def imex_step(res: Resolved) -> float:
    """Step (s) of the IMEX scheme from the parameters.

    The explicit part's stiffest motion is the aerostat's confluence point on the top
    element: an effective mass ``m_c = 1 / (1 / m_e + r_T^2 / Ixx)`` on the spring ``EA / l0``,
    ``omega_T = sqrt(EA / (l0 m_c))`` (156 rad/s at 15 m, 90 rad/s at 45 m for Flight 9). The
    step is ``H = 0.75 / omega_T`` (the scheme was seen to go unstable near
    ``H omega_T = 1.5`` at 15 m), capped at 50 steps per period of the tether's axial mode
    ``omega_axial = sqrt(EA / (L m_e))`` and at 7.5 ms (0.15 of the wind's 0.05 s step).

    Against RK4 at 0.6 of its stable step, on the same 6 members of a 3 x 5 min Flight 9
    flight, no diagnosis statistic moves by more than 0.07 of its across-member standard
    deviation (the tension's 1-2.4 Hz band power at 30 m; 0.022 at ``H = 0.5 / omega_T``,
    which took 1.37 times as long).
    """
    m_c = 1.0 / (1.0 / res.m_e + res.r_Tz**2 / res.Ixx)
    omega_T = math.sqrt(res.EA / res.l0 / m_c)
    omega_axial = math.sqrt(res.EA / (res.L * res.m_e))
    return min(0.75 / omega_T, 2 * math.pi / omega_axial / 50.0, 7.5e-3)


def choose_step(config: SimConfig, res: Resolved, output_interval_s: float) -> tuple[float, int]:
    """The fixed step (s) of the configured scheme, divided evenly into the output interval.

    Returns
    -------
    dt : float
        Step (s), ``output_interval_s / steps_per_output``.
    steps_per_output : int
    """
    if config.dt_s is not None:
        dt_max = config.dt_s
    elif config.scheme == "rk4":
        dt_max = config.rk4_step_fraction * rk4_stable_step(res)
    else:
        dt_max = config.imex_step_fraction * imex_step(res)
    k = max(1, math.ceil(output_interval_s / dt_max - 1e-9))
    return output_interval_s / k, k


@dataclass(frozen=True)
class TimeScheme:
    """A time scheme by name: its stepping loop (a kernel) and its single step."""

    name: str
    run: Callable[..., int]
    order: int


def create_time_scheme(name: str) -> TimeScheme:
    """The time scheme called ``name`` (one of :data:`datas.sim.config.SCHEMES`)."""
    if name == "rk4":
        return TimeScheme("rk4", kn.run_rk4, 4)
    if name == "imex":
        return TimeScheme("imex", kn.run_imex, 3)
    raise SimulationError(f"unknown time scheme {name!r}; known: {', '.join(SCHEMES)}")
