"""The aerostat as one rigid body: frames and force functions, from Python.

Body z axis up along the axis of symmetry, origin at the CG; every force acts at a point on
that axis (buoyancy at ``r_B``, drag and the lateral force at ``r_D = r_B``, the tether at the
confluence point ``r_T``), so the moment of a body-frame force F at (0, 0, a) is
``(-a F_y, a F_x, 0)`` and yaw is neutral. Equations of motion (paper eqs. 6-7) in the body
frame: ``m_e (dv_b/dt + omega x v_b) = F``, ``I domega/dt + omega x (I omega) = M``, with the
isotropic effective mass ``m_e = m + C_a rho V`` in translation only. The compiled version is
:func:`datas.sim.kernels.rhs_parts`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from datas.sim import kernels as kn

__all__ = [
    "rotation_matrix",
    "body_point",
    "buoyancy_moment",
    "aerostat_drag",
    "point_moment",
]

FloatArray = NDArray[np.float64]


def rotation_matrix(phi: float, theta: float, psi: float) -> FloatArray:
    """Body-to-inertial rotation of Z-Y-X Euler angles (rad): ``Rz(psi) Ry(theta) Rx(phi)``."""
    R = np.empty((3, 3))
    kn.euler_R(float(phi), float(theta), float(psi), R)
    return R


def body_point(
    cg: ArrayLike, euler: ArrayLike, vb: ArrayLike, omega: ArrayLike, a: float
) -> tuple[FloatArray, FloatArray]:
    """Inertial position (m) and velocity (m/s) of the body point (0, 0, a).

    Parameters
    ----------
    cg : (3,) array
        CG position (m).
    euler : (3,) array
        phi, theta, psi (rad).
    vb : (3,) array
        CG velocity in the body frame (m/s).
    omega : (3,) array
        Body rates p, q, r (rad/s).
    a : float
        Position of the point on the body z axis (m).
    """
    XA = np.zeros(12)
    XA[0:3] = cg
    XA[3:6] = euler
    XA[6:9] = vb
    XA[9:12] = omega
    R = rotation_matrix(*XA[3:6])
    b = kn.body_point(XA, 0, R, float(a))
    return np.array(b[:3]), np.array(b[3:])


def point_moment(a: float, F_body: ArrayLike) -> FloatArray:
    """Moment about the CG (N m, body frame) of a body-frame force at (0, 0, a): r x F."""
    F = np.asarray(F_body, float)
    return np.array([-a * F[1], a * F[0], 0.0])


def buoyancy_moment(euler: ArrayLike, F_B: float, r_Bz: float) -> FloatArray:
    """Moment of the buoyancy about the CG (N m, body frame): ``r_B x R^T (0, 0, F_B)``.

    For a pitch theta alone it is ``(0, -r_Bz F_B sin(theta), 0)``: righting.
    """
    R = rotation_matrix(*np.asarray(euler, float))
    return point_moment(r_Bz, R.T @ np.array([0.0, 0.0, F_B]))


def aerostat_drag(V_rel: ArrayLike, rho: float, A: float, C_D: float) -> FloatArray:
    """Drag of the sphere (N), ``0.5 rho A C_D |V_rel| V_rel``, V_rel = wind - velocity of r_D."""
    V = np.asarray(V_rel, float)
    return 0.5 * rho * A * C_D * np.linalg.norm(V) * V
