"""Linear model about the static equilibrium (the paper's Table 5).

The Jacobian of the right-hand side ``f(X)`` (:meth:`datas.sim.integrator.Model.f`) by central
finite differences, its eigenvalues, and the modes the page names: the pendulum pair
(omega ~ 0.32 rad/s at 45 m, damping zeta_x, zeta_y), the aerostat rocking about its
confluence point (~5.1 rad/s), the tether's axial mode (``sqrt(EA / (L m_e))``, 7.28 rad/s at
45 m) and its first string modes (``(k pi / L) sqrt(T / mu)``, 21.1 and 42 rad/s). Table 5's
case is L = 45 m, U = 1 m/s uniform (shear exponent 0), no turbulence, no lateral force.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from datas.sim.config import SimConfig, resolve
from datas.sim.integrator import Model, rk4_limit, static_equilibrium

__all__ = [
    "LinearModel",
    "Mode",
    "jacobian",
    "linearize",
    "table5_config",
    "rk4_stable_step_jacobian",
]

FloatArray = NDArray[np.float64]


def table5_config(config: SimConfig | None = None, U: float = 1.0) -> SimConfig:
    """Table 5's case: uniform wind U (m/s), no turbulence, no lateral force."""
    c = config or SimConfig()
    return replace(
        c,
        wind=replace(c.wind, U_ref=U, m=0.0, turbulence=False),
        lateral=replace(c.lateral, enabled=False),
    )


def jacobian(model: Model, X0: FloatArray, rel_step: float = 1e-6) -> FloatArray:
    """Central-difference Jacobian df/dX at X0 (1/s), steps scaled to each state's size."""
    N = X0.size
    J = np.empty((N, N))
    for j in range(N):
        h = rel_step * max(1.0, abs(X0[j]))
        Xp = X0.copy()
        Xm = X0.copy()
        Xp[j] += h
        Xm[j] -= h
        J[:, j] = (model.f(Xp) - model.f(Xm)) / (2.0 * h)
    return J


@dataclass(frozen=True)
class Mode:
    """One eigen-pair (or real eigenvalue): omega = |lambda| (rad/s), zeta = -Re / |lambda|."""

    eigenvalue: complex
    omega: float
    omega_d: float
    zeta: float
    vector: NDArray[np.complex128]


@dataclass(frozen=True)
class LinearModel:
    """Eigen-analysis of the model about its static equilibrium.

    Attributes
    ----------
    X0 : array
        Equilibrium state.
    J : array
        Jacobian (1/s).
    eigenvalues : array
        All 6n + 6 eigenvalues (1/s).
    oscillatory : list of Mode
        One per complex pair (positive imaginary part), by increasing omega.
    real : array
        The real eigenvalues (1/s).
    model : Model
    """

    X0: FloatArray
    J: FloatArray
    eigenvalues: NDArray[np.complex128]
    oscillatory: list[Mode]
    real: FloatArray
    model: Model

    def max_real_part(self) -> float:
        """Largest real part of the eigenvalues (1/s)."""
        return float(np.max(self.eigenvalues.real))

    def _participation(self, mode: Mode, part: str, axis: int | None = None) -> float:
        """Share of a mode's (normalised) displacement in a group of states."""
        ix = self.model.index
        nf = self.model.nf
        v = mode.vector
        # displacement-like states, scaled to metres: nodes, CG, angles x arm
        disp = np.concatenate([v[ix["node_r"]], v[ix["cg"]], 3.66 * v[ix["euler"]]])
        tot = np.linalg.norm(disp)
        if part == "cg":
            sel = v[ix["cg"]] if axis is None else v[ix["cg"]][axis : axis + 1]
        elif part == "angles":
            sel = 3.66 * v[ix["euler"]][:2]
        elif part == "nodes":
            r = v[ix["node_r"]].reshape(nf, 3)
            sel = r.ravel() if axis is None else r[:, axis]
        else:
            raise ValueError(part)
        return float(np.linalg.norm(sel) / tot) if tot > 0 else 0.0

    def pendulum(self) -> tuple[Mode, Mode]:
        """The two lowest oscillatory pairs dominated by CG x and CG y: (in-wind, cross-wind)."""
        low = [m for m in self.oscillatory if m.omega < 2.0]
        x = max(low, key=lambda m: self._participation(m, "cg", 0))
        y = max(low, key=lambda m: self._participation(m, "cg", 1))
        return x, y

    def rocking(self) -> list[Mode]:
        """Pairs between 2 and 15 rad/s in which the aerostat's tilt carries a large share of
        the motion (it rocks about its confluence point, the CG swinging ~3.66 m x angle)."""
        return [
            m
            for m in self.oscillatory
            if 2.0 < m.omega < 15.0 and self._participation(m, "angles") > 0.3
        ]

    def axial(self) -> Mode:
        """The tether's axial mode: the pair below 30 rad/s whose CG motion is along the
        tether (the aerostat bouncing on the tether's elasticity)."""
        X0 = self.X0
        cg = X0[self.model.index["cg"]]
        e = cg / np.linalg.norm(cg)
        best, score = None, -1.0
        for m in self.oscillatory:
            if not 2.0 < m.omega < 30.0:
                continue
            c = m.vector[self.model.index["cg"]]
            s = abs(np.vdot(e, c)) / (np.linalg.norm(m.vector[self.model.index["node_r"]]) + 1e-300)
            if s > score:
                best, score = m, s
        assert best is not None
        return best

    def string_modes(self, count: int = 2) -> list[Mode]:
        """The lowest distinct string harmonics: pairs above 10 rad/s carried by the free
        nodes (the in-wind and cross-wind planes give near-equal twins; one per harmonic)."""
        out: list[Mode] = []
        for m in self.oscillatory:
            if m.omega > 10.0 and self._participation(m, "nodes") > 0.9:
                if out and m.omega < 1.05 * out[-1].omega:
                    continue
                out.append(m)
            if len(out) == count:
                break
        return out


def linearize(
    config: SimConfig | None = None, L: float = 45.0, rel_step: float = 1e-6
) -> LinearModel:
    """Linearise the model about its static equilibrium at tether length L (m).

    Parameters
    ----------
    config : SimConfig, optional
        Default: :func:`table5_config` (U = 1 m/s uniform, no turbulence or lateral force).
    L : float
        Tether length (m).
    """
    config = table5_config() if config is None else config
    res = resolve(config, L)
    model = Model(res)
    X0 = static_equilibrium(model)
    J = jacobian(model, X0, rel_step)
    lam, vec = np.linalg.eig(J)
    osc = []
    for i in np.argsort(np.abs(lam)):
        if lam[i].imag > 1e-7 * max(1.0, abs(lam[i])):
            w = abs(lam[i])
            osc.append(Mode(lam[i], w, lam[i].imag, -lam[i].real / w, vec[:, i]))
    real = np.sort(lam[np.abs(lam.imag) <= 1e-7 * np.maximum(1.0, np.abs(lam))].real)
    return LinearModel(X0=X0, J=J, eigenvalues=lam, oscillatory=osc, real=real, model=model)


def rk4_stable_step_jacobian(config: SimConfig | None = None, L: float = 45.0) -> float:
    """RK4's stable step (s) from the eigenvalues of the Jacobian at the static equilibrium.

    Default configuration: Flight 9 (the baseline page's stable-step figures).
    """
    config = SimConfig() if config is None else config
    lin = linearize(config, L)
    return rk4_limit(lin.eigenvalues)
