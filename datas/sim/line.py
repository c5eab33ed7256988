"""The tether as a lumped-mass line: its parameters as arrays and its forces, from Python.

Numbering (as MoorDyn's ``Line``)::

    node:     0 ---- 1 ---- 2 ---- ... ---- n-1 ---- n
    element:     1      2      3   ...   n-1     n
              winch                          confluence point r_T on the aerostat

Nodes 1..n-1 are free point masses ``mu L / n``; element j joins node j-1 to node j, with
unstretched length ``l0 = L / n``. Forces (baseline page, "Tether"):

- tension ``T = EA eps + BA d(eps)/dt`` while ``eps = (l - l0) / l0 > 0``, 0 when slack;
- normal drag ``0.5 rho C_dn d l |v_n| v_n``, v_n the part of (mean wind at the element's
  mid-height - the element's mid velocity) normal to it, half to each end node;
- gravity on every free node.

RK4's stability limit is set by the axial spring-dashpot of the elements
(:func:`datas.sim.integrator.rk4_stable_step`). The compiled versions are in
:mod:`datas.sim.kernels` (``element_tension``, ``element_drag``, ``tether_loop``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from datas.sim import kernels as kn
from datas.sim.config import Resolved
from datas.sim.integrator import build_P

__all__ = ["element_tension", "element_drag", "tether_forces"]

FloatArray = NDArray[np.float64]


def element_tension(
    r_a: ArrayLike, r_b: ArrayLike, v_a: ArrayLike, v_b: ArrayLike, l0: float, EA: float, BA: float
) -> float:
    """Tension of one element from node a to node b (N): ``EA eps + BA d(eps)/dt``, or 0 slack.

    Parameters
    ----------
    r_a, r_b : (3,) array
        End positions (m).
    v_a, v_b : (3,) array
        End velocities (m/s).
    l0 : float
        Unstretched length (m).
    EA : float
        Axial stiffness (N).
    BA : float
        Damping on strain rate (N s).
    """
    d = np.asarray(r_b, float) - np.asarray(r_a, float)
    dv = np.asarray(v_b, float) - np.asarray(v_a, float)
    T = kn.element_tension(d[0], d[1], d[2], dv[0], dv[1], dv[2], l0, EA, BA)[0]
    return float(T)


def element_drag(
    r_a: ArrayLike,
    r_b: ArrayLike,
    v_a: ArrayLike,
    v_b: ArrayLike,
    wind: ArrayLike,
    rho: float,
    C_dn: float,
    d: float,
) -> FloatArray:
    """Normal drag on the whole element (N), ``0.5 rho C_dn d l |v_n| v_n``.

    Parameters
    ----------
    r_a, r_b, v_a, v_b : (3,) array
        End positions (m) and velocities (m/s).
    wind : (3,) array
        Wind at the element's mid-height (m/s).
    rho : float
        Air density (kg/m^3).
    C_dn : float
        Normal drag coefficient.
    d : float
        Diameter (m).
    """
    ra, rb = np.asarray(r_a, float), np.asarray(r_b, float)
    vm = 0.5 * (np.asarray(v_a, float) + np.asarray(v_b, float))
    vr = np.asarray(wind, float) - vm
    seg = rb - ra
    l = float(np.linalg.norm(seg))
    e = seg / l
    f = kn.element_drag(vr[0], vr[1], vr[2], e[0], e[1], e[2], l, 0.5 * rho * C_dn * d)
    return np.array(f)


def tether_forces(
    res: Resolved,
    node_r: ArrayLike,
    node_v: ArrayLike | None = None,
    r_c: ArrayLike = (0.0, 0.0, 0.0),
    v_c: ArrayLike = (0.0, 0.0, 0.0),
    beta: float = 0.0,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Forces of the tether on its free nodes and on the confluence point (N).

    Parameters
    ----------
    res : Resolved
        Parameters (:func:`datas.sim.config.resolve`).
    node_r, node_v : (n - 1, 3) arrays
        Free node positions (m) and velocities (m/s, default 0).
    r_c, v_c : (3,) arrays
        Confluence point (node n) position and velocity.
    beta : float
        Wind-direction meander (rad).

    Returns
    -------
    F_nodes : (n - 1, 3) array
        Tension and drag on each free node (gravity excluded).
    F_c : (3,) array
        Force on the confluence point: ``-T_n e_n`` plus half of element n's drag.
    T : (n,) array
        Tension of each element, winch first.
    """
    n = res.n
    Xn = np.zeros(6 * (n - 1))
    Xn[: 3 * (n - 1)] = np.asarray(node_r, float).reshape(-1)
    if node_v is not None:
        Xn[3 * (n - 1) :] = np.asarray(node_v, float).reshape(-1)
    P = build_P(res)
    F = np.empty((n + 1, 3))
    T = np.empty(n)
    kn.tether_forces_eval(
        Xn, P, np.asarray(r_c, float), np.asarray(v_c, float), float(beta), 0, F, T
    )
    return F[1:n].copy(), F[n].copy(), T
