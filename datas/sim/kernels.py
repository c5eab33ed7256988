"""All compiled code of the simulator (``@njit(cache=True)``, float64 arrays and scalars only).

The state vector ``X`` (length ``6 n + 6``) is, for ``n`` elements and ``nf = n - 1`` free
nodes::

    X[0 : 3 nf]          positions r_1 .. r_{n-1} of the free tether nodes, node-major
                         (x1, y1, z1, x2, ...), inertial frame (x downwind, y transverse, z up), m
    X[3 nf : 6 nf]       their velocities, m/s
    X[6 nf + 0 : + 3]    aerostat CG position (x, y, z), m
    X[6 nf + 3 : + 6]    Z-Y-X Euler angles (phi, theta, psi), rad
    X[6 nf + 6 : + 9]    CG velocity in the body frame (u, v, w), m/s
    X[6 nf + 9 : + 12]   body rates (p, q, r), rad/s

Node 0 (the winch) is fixed at the origin; node n is the confluence point ``r_T`` on the
aerostat. Element j (0-based) joins node j to node j + 1.

Parameters reach the kernels as one float64 array ``P`` indexed by the ``P_*`` constants
below, and the time-varying inputs as ``W`` (shape (4, N_w)): u', v', w' at the aerostat (m/s)
and the wind-direction meander beta (rad, positive = the wind comes from further clockwise),
sampled every ``P[P_DTW]`` seconds and interpolated linearly.

The hot spot is :func:`rhs_parts` (tether element loop plus the aerostat's equations 6-7);
it allocates nothing and creates no array views (each view costs reference counting in
numba): right-hand sides go to a row of a 2-D array, small vectors travel as scalars.
The stepping loops :func:`run_rk4` and :func:`run_imex` record the
state at the output rate, update the lateral force's trailing RMS and check for NaN each step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

jit = njit(cache=True, error_model="numpy")

# ---- indices into the parameter array P --------------------------------------------------
P_N = 0  # number of elements n
P_L0 = 1  # unstretched element length l0 = L / n, m
P_MNODE = 2  # mass of a free node mu L / n, kg
P_EA = 3  # axial stiffness, N
P_BA = 4  # internal damping (on strain rate), N s
P_DT = 5  # tether diameter d, m
P_CDN = 6  # tether normal drag coefficient
P_RHO = 7  # air density, kg/m^3
P_G = 8  # gravity, m/s^2
P_UREF = 9  # mean wind at z_ref, m/s
P_MSH = 10  # shear exponent m
P_ZREF = 11  # reference height, m
P_ZMIN = 12  # lowest height of the power law, m
P_ME = 13  # effective mass m_e = m + C_a rho V, kg
P_MASS = 14  # mass m, kg
P_FB = 15  # buoyancy F_B, N
P_IXX = 16
P_IYY = 17
P_IZZ = 18  # inertia, kg m^2
P_RBZ = 19  # r_B (body z), m
P_RDZ = 20  # r_D (body z), m
P_RTZ = 21  # r_T (body z), m
P_CD = 22  # aerostat drag coefficient
P_AREA = 23  # frontal area, m^2
P_DTW = 24  # sample interval of W, s
P_OMN = 26  # omega_n of the lateral force, rad/s (eq. 5)
P_FMAX = 27  # gain * F_max, N
P_F0C = 28  # gain * 2 sqrt(2) m_e zeta_y omega_n^2: F_0 = P_F0C * y_rms, N/m
P_LATON = 29  # 1.0 if the lateral force is on
P_HRK4 = 30  # RK4's step (s) for an IMEX step that fails in sub-steps too (0: none)
P_SIZE = 32

# ---- columns of the recorded output -----------------------------------------------------
O_T = 0  # time, s
O_X = 1  # CG x, y, z (1..3), m
O_EUL = 4  # phi, theta, psi (4..6), rad
O_V = 7  # CG inertial velocity (7..9), m/s
O_W = 10  # body rates p, q, r (10..12), rad/s
O_TTOP = 13  # tension of element n (top), N
O_TBOT = 14  # tension of element 1 (winch), N
O_FLAT = 15  # lateral force applied, N
O_WIND = 16  # wind at r_D (16..18), inertial, m/s
O_SIZE = 19

# ---- ring-buffer state of the lateral force --------------------------------------------
RS_COUNT = 0
RS_HEAD = 1
RS_S1 = 2
RS_S2 = 3
RS_AMP = 4
RS_SIZE = 5

# ---- scratch array wk (outputs of rhs_parts for the recorder) ---------------------------
WK_WIND = 0  # wind at r_D (0..2), m/s
WK_FLAT = 3  # lateral force, N
WK_SIZE = 4

# ---- ARK3(2)4L[2]SA (Kennedy & Carpenter 2003), explicit (AE) / implicit (AI) tableaux ---
ARK_GAMMA = 1767732205903.0 / 4055673282236.0
ARK_C = np.array([0.0, 1767732205903.0 / 2027836641118.0, 0.6, 1.0])
ARK_AE = np.array(
    [
        [0.0, 0.0, 0.0, 0.0],
        [1767732205903.0 / 2027836641118.0, 0.0, 0.0, 0.0],
        [5535828885825.0 / 10492691773637.0, 788022342437.0 / 10882634858940.0, 0.0, 0.0],
        [
            6485989280629.0 / 16251701735622.0,
            -4246266847089.0 / 9704473918619.0,
            10755448449292.0 / 10357097424841.0,
            0.0,
        ],
    ]
)
ARK_AI = np.array(
    [
        [0.0, 0.0, 0.0, 0.0],
        [ARK_GAMMA, ARK_GAMMA, 0.0, 0.0],
        [2746238789719.0 / 10658868560708.0, -640167445237.0 / 6845629431997.0, ARK_GAMMA, 0.0],
        [
            1471266399579.0 / 7840856788654.0,
            -4482444167858.0 / 7529755066697.0,
            11266239266428.0 / 11593286722821.0,
            ARK_GAMMA,
        ],
    ]
)
ARK_B = ARK_AI[3].copy()

NEWTON_TOL = 1e-7  # m/s, on the node-velocity correction (~1e-6 N in tension)
NEWTON_MAXIT = 12
NEWTON_REFRESH = 4  # iterations with the step's frozen Jacobian before refreshing it
MAX_SUBSTEPS = 8  # a step whose Newton fails is retried as 2, 4, ... up to this many
# (and then, where P[P_HRK4] > 0, by RK4 at that step: the page's own scheme)

# status codes of the loops
ST_OK = 0
ST_NAN = 1
ST_NEWTON = 2


@jit
def U_mean(z, U_ref, m, z_ref, z_min):
    """Power-law mean wind U(z) = U_ref (z / z_ref)^m, z floored at z_min (m/s), eq. 1."""
    if z < z_min:
        z = z_min
    if m == 0.0:
        return U_ref
    return U_ref * (z / z_ref) ** m


@jit
def euler_R(phi, theta, psi, R):
    """Body-to-inertial rotation of the Z-Y-X Euler angles into R (3, 3),
    R = Rz(psi) Ry(theta) Rx(phi); returns (cos phi, sin phi, cos theta, sin theta)."""
    cf = math.cos(phi)
    sf = math.sin(phi)
    ct = math.cos(theta)
    st = math.sin(theta)
    cp = math.cos(psi)
    sp = math.sin(psi)
    R[0, 0] = ct * cp
    R[0, 1] = sf * st * cp - cf * sp
    R[0, 2] = cf * st * cp + sf * sp
    R[1, 0] = ct * sp
    R[1, 1] = sf * st * sp + cf * cp
    R[1, 2] = cf * st * sp - sf * cp
    R[2, 0] = -st
    R[2, 1] = sf * ct
    R[2, 2] = cf * ct
    return cf, sf, ct, st


@jit
def wind_at(t, W, dtw):
    """u', v', w' (m/s) and beta (rad) at time t, linear between the samples of W."""
    nw = W.shape[1]
    s = t / dtw
    if s <= 0.0:
        i = 0
        f = 0.0
    else:
        i = int(s)
        if i >= nw - 1:
            i = nw - 2
            f = 1.0
        else:
            f = s - i
    return (
        W[0, i] + f * (W[0, i + 1] - W[0, i]),
        W[1, i] + f * (W[1, i + 1] - W[1, i]),
        W[2, i] + f * (W[2, i + 1] - W[2, i]),
        W[3, i] + f * (W[3, i + 1] - W[3, i]),
    )


@jit
def body_point(X, iA, R, a):
    """Position (m) and inertial velocity (m/s) of the body point (0, 0, a): 6 scalars."""
    u = X[iA + 6] + X[iA + 10] * a  # body velocity of the point: v_b + omega x (0, 0, a)
    v = X[iA + 7] - X[iA + 9] * a
    w = X[iA + 8]
    return (
        X[iA + 0] + a * R[0, 2],
        X[iA + 1] + a * R[1, 2],
        X[iA + 2] + a * R[2, 2],
        R[0, 0] * u + R[0, 1] * v + R[0, 2] * w,
        R[1, 0] * u + R[1, 1] * v + R[1, 2] * w,
        R[2, 0] * u + R[2, 1] * v + R[2, 2] * w,
    )


@jit
def element_tension(dx, dy, dz, dvx, dvy, dvz, l0, EA, BA):
    """Tension T = EA eps + BA d(eps)/dt of one element while eps > 0, else 0 (N).

    (dx, dy, dz) is node b minus node a (m), (dvx, dvy, dvz) their velocity difference
    (m/s). Returns (T, l, ex, ey, ez): l the stretched length (m), e the unit vector a -> b.
    """
    l = math.sqrt(dx * dx + dy * dy + dz * dz)
    il = 1.0 / l
    ex = dx * il
    ey = dy * il
    ez = dz * il
    eps = (l - l0) / l0  # strain
    if eps <= 0.0:
        return 0.0, l, ex, ey, ez  # slack
    deps = (ex * dvx + ey * dvy + ez * dvz) / l0  # strain rate
    return EA * eps + BA * deps, l, ex, ey, ez


@jit
def element_drag(vrx, vry, vrz, ex, ey, ez, l, k_drag):
    """Normal drag 0.5 rho C_dn d l |v_n| v_n on the whole element (N), as (fx, fy, fz).

    (vrx, vry, vrz) is the wind minus the element's mid velocity; k_drag = 0.5 rho C_dn d.
    """
    vp = vrx * ex + vry * ey + vrz * ez
    nx = vrx - vp * ex
    ny = vry - vp * ey
    nz = vrz - vp * ez
    c = k_drag * l * math.sqrt(nx * nx + ny * ny + nz * nz)
    return c * nx, c * ny, c * nz


@jit
def tether_loop(X, P, rcx, rcy, rcz, vcx, vcy, vcz, cb, sb, mode, F, T, E, Lc):
    """Forces of the tether on its nodes 0..n into F (n+1, 3) (N), one pass over elements.

    Every element: tension (into T, E, Lc) and normal drag in the mean wind at its
    mid-height (heading (cb, sb)), half to each end node. F[n] gets the force on the
    confluence point (rc, vc): half of element n's drag minus T_n e_n. With mode 0 the free
    nodes also get the internal forces T e of their two elements; with mode 1 (the explicit
    part of the IMEX split) the drag only. Gravity is not included. If mode is 2, drag is
    skipped (tensions and internal forces only).
    """
    n = int(P[P_N])
    nf = n - 1
    l0 = P[P_L0]
    EA = P[P_EA]
    BA = P[P_BA]
    U_ref = P[P_UREF]
    m_sh = P[P_MSH]
    z_ref = P[P_ZREF]
    z_min = P[P_ZMIN]
    k_drag = 0.5 * P[P_RHO] * P[P_CDN] * P[P_DT]
    ax = 0.0
    ay = 0.0
    az = 0.0
    avx = 0.0
    avy = 0.0
    avz = 0.0
    F[0, 0] = 0.0
    F[0, 1] = 0.0
    F[0, 2] = 0.0
    for j in range(n):
        if j < nf:
            b = 3 * j
            bx = X[b]
            by = X[b + 1]
            bz = X[b + 2]
            c = 3 * nf + b
            bvx = X[c]
            bvy = X[c + 1]
            bvz = X[c + 2]
        else:
            bx = rcx
            by = rcy
            bz = rcz
            bvx = vcx
            bvy = vcy
            bvz = vcz
        Tj, l, ex, ey, ez = element_tension(
            bx - ax, by - ay, bz - az, bvx - avx, bvy - avy, bvz - avz, l0, EA, BA
        )
        T[j] = Tj
        Lc[j] = l
        E[j, 0] = ex
        E[j, 1] = ey
        E[j, 2] = ez
        if mode != 2:
            Um = U_mean(0.5 * (az + bz), U_ref, m_sh, z_ref, z_min)
            hx, hy, hz = element_drag(
                Um * cb - 0.5 * (avx + bvx),
                Um * sb - 0.5 * (avy + bvy),
                -0.5 * (avz + bvz),
                ex,
                ey,
                ez,
                l,
                k_drag,
            )
            hx *= 0.5  # half to each end node
            hy *= 0.5
            hz *= 0.5
        else:
            hx = 0.0
            hy = 0.0
            hz = 0.0
        fx = Tj * ex
        fy = Tj * ey
        fz = Tj * ez
        if mode != 1 and j > 0:
            F[j, 0] += fx
            F[j, 1] += fy
            F[j, 2] += fz
        F[j, 0] += hx
        F[j, 1] += hy
        F[j, 2] += hz
        if mode != 1 or j == nf:
            F[j + 1, 0] = hx - fx
            F[j + 1, 1] = hy - fy
            F[j + 1, 2] = hz - fz
        else:
            F[j + 1, 0] = hx
            F[j + 1, 1] = hy
            F[j + 1, 2] = hz
        ax = bx
        ay = by
        az = bz
        avx = bvx
        avy = bvy
        avz = bvz


@jit
def rhs_parts(t, X, P, W, amp, mode, D, row, F, T, E, Lc, R, wk):
    """Right-hand side dX/dt of the whole model, or its explicit part, into D[row, :].

    Parameters
    ----------
    t : float
        Time (s).
    X : (6n+6,) array
        State (see the module docstring).
    P, W : arrays
        Parameters and wind inputs.
    amp : float
        Amplitude of the lateral force min(F_0, F_max) held over the step (N).
    mode : int
        0: the full right-hand side. 1: the explicit part of the IMEX split, i.e. without
        the tether's internal forces on the free nodes and without dr/dt = v of the nodes
        (both are the implicit part, :func:`implicit_part`); the aerostat is complete.
    D : (rows, 6n+6) array; row : int
        Output row.
    F : (n+1, 3); T, Lc : (n,); E : (n, 3); R : (3, 3); wk : (WK_SIZE,)
        Scratch; on return T, E, Lc hold each element's tension, direction and length,
        R the rotation, wk the wind at r_D and the lateral force.
    """
    iA = 6 * (int(P[P_N]) - 1)
    cf, sf, ct, st = euler_R(X[iA + 3], X[iA + 4], X[iA + 5], R)
    rhs_rotated(t, X, P, W, amp, mode, D, row, F, T, E, Lc, R, wk, cf, sf, ct, st)


@jit
def rhs_rotated(t, X, P, W, amp, mode, D, row, F, T, E, Lc, R, wk, cf, sf, ct, st):
    """:func:`rhs_parts` with the rotation R of X's Euler angles already in R (and their
    cosines and sines cf, sf, ct, st, as :func:`euler_R` returns them)."""
    n = int(P[P_N])
    nf = n - 1
    iA = 6 * nf
    rho = P[P_RHO]
    g = P[P_G]

    rcx, rcy, rcz, vcx, vcy, vcz = body_point(X, iA, R, P[P_RTZ])
    rDx, rDy, rDz, vDx, vDy, vDz = body_point(X, iA, R, P[P_RDZ])

    # wind inputs at t (turbulence at the aerostat, direction meander everywhere)
    up, vp, wp, beta = wind_at(t, W, P[P_DTW])
    if beta == 0.0:
        cb = 1.0
        sb = 0.0
    else:
        cb = math.cos(beta)
        sb = -math.sin(beta)  # wind heading (cb, sb): the mean direction rotated by beta

    # ---- tether: tensions, drag at the elements' mid-height (mean wind only) ----
    tether_loop(X, P, rcx, rcy, rcz, vcx, vcy, vcz, cb, sb, mode, F, T, E, Lc)
    inv_m = 1.0 / P[P_MNODE]
    for i in range(nf):
        b = 3 * i
        c = 3 * nf + b
        if mode == 0:
            D[row, b] = X[c]  # dr/dt = v
            D[row, b + 1] = X[c + 1]
            D[row, b + 2] = X[c + 2]
        else:
            D[row, b] = 0.0
            D[row, b + 1] = 0.0
            D[row, b + 2] = 0.0
        D[row, c] = F[i + 1, 0] * inv_m
        D[row, c + 1] = F[i + 1, 1] * inv_m
        D[row, c + 2] = F[i + 1, 2] * inv_m - g  # gravity
    # force of element n on the confluence point (tension toward node n-1 + half drag)
    Fcx = F[n, 0]
    Fcy = F[n, 1]
    Fcz = F[n, 2]

    # ---- aerostat: eqs. 6-7 ----
    UD = U_mean(rDz, P[P_UREF], P[P_MSH], P[P_ZREF], P[P_ZMIN])
    wx = (UD + up) * cb - vp * sb  # wind at r_D: (U + u') along, v' across, w' up
    wy = (UD + up) * sb + vp * cb
    wz = wp
    vrx = wx - vDx
    vry = wy - vDy
    vrz = wz - vDz
    cD = 0.5 * rho * P[P_AREA] * P[P_CD] * math.sqrt(vrx * vrx + vry * vry + vrz * vrz)
    FDx = cD * vrx  # drag F_D = 0.5 rho A C_D |V_rel| V_rel
    FDy = cD * vry
    FDz = cD * vrz
    Flat = 0.0
    if P[P_LATON] > 0.0:
        Flat = amp * math.sin(P[P_OMN] * t)  # Section IV F, along inertial y
    wk[WK_WIND] = wx
    wk[WK_WIND + 1] = wy
    wk[WK_WIND + 2] = wz
    wk[WK_FLAT] = Flat

    F_B = P[P_FB]
    # total inertial force: buoyancy, weight, drag, tether, lateral
    Fx = FDx + Fcx
    Fy = FDy + Fcy + Flat
    Fz = F_B - P[P_MASS] * g + FDz + Fcz
    # to the body frame: R^T F
    Fbx = R[0, 0] * Fx + R[1, 0] * Fy + R[2, 0] * Fz
    Fby = R[0, 1] * Fx + R[1, 1] * Fy + R[2, 1] * Fz
    Fbz = R[0, 2] * Fx + R[1, 2] * Fy + R[2, 2] * Fz
    # moments about the CG of body-frame forces at (0, 0, a): (-a F_y, a F_x, 0);
    # buoyancy at r_B (vertical F_B), drag and lateral force at r_D, tether at r_T
    aB = P[P_RBZ]
    aD = P[P_RDZ]
    aT = P[P_RTZ]
    GDy = FDy + Flat
    Mx = (
        -aB * (R[2, 1] * F_B)
        - aD * (R[0, 1] * FDx + R[1, 1] * GDy + R[2, 1] * FDz)
        - aT * (R[0, 1] * Fcx + R[1, 1] * Fcy + R[2, 1] * Fcz)
    )
    My = (
        aB * (R[2, 0] * F_B)
        + aD * (R[0, 0] * FDx + R[1, 0] * GDy + R[2, 0] * FDz)
        + aT * (R[0, 0] * Fcx + R[1, 0] * Fcy + R[2, 0] * Fcz)
    )
    Mz = 0.0

    u = X[iA + 6]
    v = X[iA + 7]
    w = X[iA + 8]
    p = X[iA + 9]
    q = X[iA + 10]
    r = X[iA + 11]
    m_e = P[P_ME]
    Ixx = P[P_IXX]
    Iyy = P[P_IYY]
    Izz = P[P_IZZ]
    # kinematics: position rate R v_b, Euler rates (Etkin)
    D[row, iA + 0] = R[0, 0] * u + R[0, 1] * v + R[0, 2] * w
    D[row, iA + 1] = R[1, 0] * u + R[1, 1] * v + R[1, 2] * w
    D[row, iA + 2] = R[2, 0] * u + R[2, 1] * v + R[2, 2] * w
    qr = q * sf + r * cf
    D[row, iA + 3] = p + qr * st / ct
    D[row, iA + 4] = q * cf - r * sf
    D[row, iA + 5] = qr / ct
    # eq. 6: m_e (du/dt + q w - r v) = F_bx, ...
    D[row, iA + 6] = Fbx / m_e - (q * w - r * v)
    D[row, iA + 7] = Fby / m_e - (r * u - p * w)
    D[row, iA + 8] = Fbz / m_e - (p * v - q * u)
    # eq. 7: Euler's equations
    D[row, iA + 9] = (Mx - (Izz - Iyy) * q * r) / Ixx
    D[row, iA + 10] = (My - (Ixx - Izz) * p * r) / Iyy
    D[row, iA + 11] = (Mz - (Iyy - Ixx) * p * q) / Izz


@jit
def implicit_part(X, P, D, row, F, T, E, Lc, R):
    """The implicit part of the IMEX split into D[row, :]: dr/dt = v and the internal tether
    forces / m_node on the free nodes (spring and dashpot of every element); zero for the
    aerostat."""
    n = int(P[P_N])
    nf = n - 1
    iA = 6 * nf
    euler_R(X[iA + 3], X[iA + 4], X[iA + 5], R)
    rcx, rcy, rcz, vcx, vcy, vcz = body_point(X, iA, R, P[P_RTZ])
    tether_loop(X, P, rcx, rcy, rcz, vcx, vcy, vcz, 1.0, 0.0, 2, F, T, E, Lc)
    implicit_from_tensions(X, P, D, row, T, E)


@jit
def implicit_from_tensions(X, P, D, row, T, E):
    """:func:`implicit_part` from the tensions T and directions E a tether loop at X left:
    the internal force on free node i is T_i e_i - T_{i-1} e_{i-1} (element j joins node
    j to node j + 1), the same sums as the loop's, so the same bits."""
    nf = int(P[P_N]) - 1
    iA = 6 * nf
    inv_m = 1.0 / P[P_MNODE]
    for i in range(nf):
        b = 3 * i
        c = 3 * nf + b
        for k in range(3):
            D[row, b + k] = X[c + k]
            D[row, c + k] = ((0.0 - T[i] * E[i, k]) + T[i + 1] * E[i + 1, k]) * inv_m
    for i in range(iA, iA + 12):
        D[row, i] = 0.0


# ---- small dense helpers ---------------------------------------------------------------
@jit
def inv3(A, out, i):
    """Inverse of the 3x3 matrix A into out[i] by cofactors."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    idet = 1.0 / det
    out[i, 0, 0] = c00 * idet
    out[i, 1, 0] = c01 * idet
    out[i, 2, 0] = c02 * idet
    out[i, 0, 1] = (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) * idet
    out[i, 1, 1] = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) * idet
    out[i, 2, 1] = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) * idet
    out[i, 0, 2] = (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) * idet
    out[i, 1, 2] = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) * idet
    out[i, 2, 2] = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) * idet


@jit
def build_newton(T, E, Lc, P, gH, Bm, Dinv, Mm, S3):
    """Factor the Newton matrix of an implicit stage, block-tridiagonal in the free nodes.

    For the stage equation v = Z_v + gH F_int(Z_r + gH v, v) / m_node, the Jacobian is
    J = I + (gH / m_node) (gH K + C), K and C the stiffness and damping of the elements:
    per element B_e = alpha e e^T + beta (I - e e^T) with alpha = (gH/m)(gH EA/l0 + BA/l0)
    (axial spring-dashpot) and beta = (gH/m) gH T / l (geometric stiffness). Node i's
    diagonal block is I + B_{i-1} + B_i, its coupling to node i + 1 is -B_i. Block
    Thomas factors: Dinv_i = (D_i - B_{i-1} Dinv_{i-1} B_{i-1})^-1 and Mm_i = B_{i-1} Dinv_{i-1}.
    """
    n = int(P[P_N])
    nf = n - 1
    c = gH / P[P_MNODE]
    a_ax = c * (gH * P[P_EA] / P[P_L0] + P[P_BA] / P[P_L0])
    for j in range(n):
        if T[j] > 0.0:
            al = a_ax
            be = c * gH * T[j] / Lc[j]
        else:
            al = 0.0
            be = 0.0
        for a in range(3):
            for b in range(3):
                ee = E[j, a] * E[j, b]
                Bm[j, a, b] = (al - be) * ee + (be if a == b else 0.0)
    for i in range(nf):  # free node i + 1: elements i and i + 1
        for a in range(3):
            for b in range(3):
                S3[a, b] = Bm[i, a, b] + Bm[i + 1, a, b]
            S3[a, a] += 1.0
        if i > 0:
            # Mm_i = B_i Dinv_{i-1} (element i couples node i and node i + 1)
            for a in range(3):
                for b in range(3):
                    s = 0.0
                    for k in range(3):
                        s += Bm[i, a, k] * Dinv[i - 1, k, b]
                    Mm[i, a, b] = s
            for a in range(3):
                for b in range(3):
                    s = 0.0
                    for k in range(3):
                        s += Mm[i, a, k] * Bm[i, k, b]
                    S3[a, b] -= s
        inv3(S3, Dinv, i)


@jit
def solve_newton(Bm, Dinv, Mm, nf, G, out):
    """Solve J x = G with the factors of :func:`build_newton` (G, out: (nf, 3))."""
    # forward: g'_i = g_i + Mm_i g'_{i-1}
    out[0, 0] = G[0, 0]
    out[0, 1] = G[0, 1]
    out[0, 2] = G[0, 2]
    for i in range(1, nf):
        for a in range(3):
            out[i, a] = (
                G[i, a]
                + Mm[i, a, 0] * out[i - 1, 0]
                + Mm[i, a, 1] * out[i - 1, 1]
                + Mm[i, a, 2] * out[i - 1, 2]
            )
    # back: x_i = Dinv_i (g'_i + B_{i+1} x_{i+1})
    x0 = 0.0
    x1 = 0.0
    x2 = 0.0
    for i in range(nf - 1, -1, -1):
        g0 = out[i, 0]
        g1 = out[i, 1]
        g2 = out[i, 2]
        if i < nf - 1:
            j = i + 1
            g0 += Bm[j, 0, 0] * x0 + Bm[j, 0, 1] * x1 + Bm[j, 0, 2] * x2
            g1 += Bm[j, 1, 0] * x0 + Bm[j, 1, 1] * x1 + Bm[j, 1, 2] * x2
            g2 += Bm[j, 2, 0] * x0 + Bm[j, 2, 1] * x1 + Bm[j, 2, 2] * x2
        x0 = Dinv[i, 0, 0] * g0 + Dinv[i, 0, 1] * g1 + Dinv[i, 0, 2] * g2
        x1 = Dinv[i, 1, 0] * g0 + Dinv[i, 1, 1] * g1 + Dinv[i, 1, 2] * g2
        x2 = Dinv[i, 2, 0] * g0 + Dinv[i, 2, 1] * g1 + Dinv[i, 2, 2] * g2
        out[i, 0] = x0
        out[i, 1] = x1
        out[i, 2] = x2


@jit
def solve_stage(Z, Y, gH, P, F, T, E, Lc, Bm, Dinv, Mm, S3, G, dlt, rc, vc):
    """Solve an implicit stage for the free nodes: Y = Z + gH f_I(Y) (aerostat part = Z's,
    so its confluence point ``rc``, ``vc`` (tuples, m and m/s) is Z's).

    Newton on the node velocities v with r = Z_r + gH v; the Jacobian factored by
    :func:`build_newton` for the step is reused, and refreshed if convergence is slow.
    It stops when the correction is below ``NEWTON_TOL``, or when the error left after it,
    estimated from the contraction rho = |d_k| / |d_(k-1)| of the last two as
    |d_k| rho / (1 - rho) (Hairer & Wanner, Solving ODEs II, IV.8), is: the correction
    that would only confirm convergence is not computed.
    Returns the number of iterations, or -1 without convergence.
    """
    n = int(P[P_N])
    nf = n - 1
    iA = 6 * nf
    N = iA + 12
    for i in range(iA, N):
        Y[i] = Z[i]
    rcx, rcy, rcz = rc
    vcx, vcy, vcz = vc
    c = gH / P[P_MNODE]
    for i in range(3 * nf):
        Y[3 * nf + i] = Z[3 * nf + i]
        Y[i] = Z[i] + gH * Z[3 * nf + i]
    d_prev = 0.0
    for it in range(NEWTON_MAXIT):
        tether_loop(Y, P, rcx, rcy, rcz, vcx, vcy, vcz, 1.0, 0.0, 2, F, T, E, Lc)
        if it == NEWTON_REFRESH:
            build_newton(T, E, Lc, P, gH, Bm, Dinv, Mm, S3)
        # right-hand side -G = Z_v + c F_int - v
        for i in range(nf):
            for k in range(3):
                G[i, k] = Z[3 * nf + 3 * i + k] + c * F[i + 1, k] - Y[3 * nf + 3 * i + k]
        solve_newton(Bm, Dinv, Mm, nf, G, dlt)
        dmax = 0.0
        for i in range(nf):
            for k in range(3):
                d = dlt[i, k]
                Y[3 * nf + 3 * i + k] += d
                Y[3 * i + k] += gH * d
                if abs(d) > dmax:
                    dmax = abs(d)
        if dmax < NEWTON_TOL:
            return it + 1
        if it > 0 and dmax < d_prev:
            rho = dmax / d_prev
            if dmax * rho < NEWTON_TOL * (1.0 - rho):
                return it + 1
        if not dmax < 1e30:
            return -1
        d_prev = dmax
    return -1


@jit
def record(t, X, P, W, amp, out, k, F, T, E, Lc, R, wk, D1, out_nodes):
    """Record the state at time t into row k of out (columns O_*) and of out_nodes."""
    rhs_parts(t, X, P, W, amp, 0, D1, 0, F, T, E, Lc, R, wk)
    n = int(P[P_N])
    nf = n - 1
    iA = 6 * nf
    out[k, O_T] = t
    for a in range(3):
        out[k, O_X + a] = X[iA + a]
        out[k, O_EUL + a] = X[iA + 3 + a]
        out[k, O_V + a] = D1[0, iA + a]
        out[k, O_W + a] = X[iA + 9 + a]
        out[k, O_WIND + a] = wk[WK_WIND + a]
    out[k, O_TTOP] = T[n - 1]
    out[k, O_TBOT] = T[0]
    out[k, O_FLAT] = wk[WK_FLAT]
    if out_nodes.shape[1] > 0:
        for i in range(3 * nf):
            out_nodes[k, i] = X[i]


@jit
def lateral_update(y, ring, rs, P):
    """Push the CG's lateral position y (m) into the trailing window; new amplitude (N).

    y_rms is the RMS about the window's mean (all samples so far before the window fills);
    F_0 = 2 Y_amp m_e zeta_y omega_n^2 with Y_amp = sqrt(2) y_rms, capped at F_max.
    """
    nwin = ring.shape[0]
    cnt = int(rs[RS_COUNT])
    head = int(rs[RS_HEAD])
    if cnt == nwin:
        old = ring[head]
        rs[RS_S1] -= old
        rs[RS_S2] -= old * old
    else:
        cnt += 1
    ring[head] = y
    rs[RS_S1] += y
    rs[RS_S2] += y * y
    head += 1
    if head == nwin:
        head = 0
        # re-sum once per window to stop round-off creeping into the running sums
        s1 = 0.0
        s2 = 0.0
        for i in range(cnt):
            s1 += ring[i]
            s2 += ring[i] * ring[i]
        rs[RS_S1] = s1
        rs[RS_S2] = s2
    rs[RS_COUNT] = cnt
    rs[RS_HEAD] = head
    mean = rs[RS_S1] / cnt
    var = rs[RS_S2] / cnt - mean * mean
    y_rms = math.sqrt(var) if var > 0.0 else 0.0
    amp = P[P_F0C] * y_rms
    if amp > P[P_FMAX]:
        amp = P[P_FMAX]
    if P[P_LATON] <= 0.0:
        amp = 0.0
    rs[RS_AMP] = amp
    return amp


@jit
def _first_bad(X):
    """Index of the first non-finite entry of X, or -1."""
    s = 0.0
    for i in range(X.shape[0]):
        s += X[i]
    if math.isfinite(s):
        return -1
    for i in range(X.shape[0]):
        if not math.isfinite(X[i]):
            return i
    return 0


@jit
def rk4_step(t, dt, X, P, W, amp, Kb, Xt, F, T, E, Lc, R, wk):
    """One classical RK4 step of the full right-hand side (in place on X); Kb is (4, N)."""
    N = X.shape[0]
    h = 0.5 * dt
    rhs_parts(t, X, P, W, amp, 0, Kb, 0, F, T, E, Lc, R, wk)
    for i in range(N):
        Xt[i] = X[i] + h * Kb[0, i]
    rhs_parts(t + h, Xt, P, W, amp, 0, Kb, 1, F, T, E, Lc, R, wk)
    for i in range(N):
        Xt[i] = X[i] + h * Kb[1, i]
    rhs_parts(t + h, Xt, P, W, amp, 0, Kb, 2, F, T, E, Lc, R, wk)
    for i in range(N):
        Xt[i] = X[i] + dt * Kb[2, i]
    rhs_parts(t + dt, Xt, P, W, amp, 0, Kb, 3, F, T, E, Lc, R, wk)
    c = dt / 6.0
    for i in range(N):
        X[i] += c * (Kb[0, i] + 2.0 * Kb[1, i] + 2.0 * Kb[2, i] + Kb[3, i])


@jit
def imex_step(t, H, X, P, W, amp, FE, FI, Z, Y, F, T, E, Lc, R, wk, Bm, Dinv, Mm, S3, G, dlt):
    """One ARK3(2)4L[2]SA step (in place on X); returns Newton iterations, or -1.

    Explicit stages for the aerostat, tether drag and gravity; L-stable ESDIRK stages for
    the tether's internal spring-dashpot forces (all free nodes at once, block-tridiagonal).
    """
    N = X.shape[0]
    nf = int(P[P_N]) - 1
    iA = 6 * nf
    gH = ARK_GAMMA * H
    # stage 1 = X; the Newton matrix of the step and the implicit part from X's geometry
    # (the tensions rhs_parts leaves)
    rhs_parts(t, X, P, W, amp, 1, FE, 0, F, T, E, Lc, R, wk)
    build_newton(T, E, Lc, P, gH, Bm, Dinv, Mm, S3)
    implicit_from_tensions(X, P, FI, 0, T, E)
    iters = 0
    igH = 1.0 / gH
    for s in range(1, 4):
        for i in range(N):
            acc = X[i]
            for j in range(s):
                acc += H * (ARK_AE[s, j] * FE[j, i] + ARK_AI[s, j] * FI[j, i])
            Z[i] = acc
        # the stage's aerostat is explicit: one rotation serves its solve and its rhs
        cf, sf, ct, st = euler_R(Z[iA + 3], Z[iA + 4], Z[iA + 5], R)
        rcx, rcy, rcz, vcx, vcy, vcz = body_point(Z, iA, R, P[P_RTZ])
        it = solve_stage(
            Z, Y, gH, P, F, T, E, Lc, Bm, Dinv, Mm, S3, G, dlt, (rcx, rcy, rcz), (vcx, vcy, vcz)
        )
        if it < 0:
            return -1
        iters += it
        for i in range(6 * nf):
            FI[s, i] = (Y[i] - Z[i]) * igH
        for i in range(6 * nf, N):
            FI[s, i] = 0.0
        rhs_rotated(t + ARK_C[s] * H, Y, P, W, amp, 1, FE, s, F, T, E, Lc, R, wk, cf, sf, ct, st)
    for i in range(N):
        acc = 0.0
        for j in range(4):
            acc += ARK_B[j] * (FE[j, i] + FI[j, i])
        X[i] += H * acc
    return iters


@jit
def imex_substeps(t, dt, X, P, W, amp, FE, FI, Z, Y, F, T, E, Lc, R, wk, Bm, Dinv, Mm, S3, G, dlt):
    """The step from t taken again as 2, 4, ... ``MAX_SUBSTEPS`` equal sub-steps, each try
    from the step's start X (a step whose implicit stages do not converge: a slack element
    snapping taut under a strong gust). Returns Newton iterations, or -1 (X at the start)."""
    X_start = X.copy()
    k = 2
    while k <= MAX_SUBSTEPS:
        h = dt / k
        it = 0
        for j in range(k):
            it_j = imex_step(
                t + j * h,
                h,
                X,
                P,
                W,
                amp,
                FE,
                FI,
                Z,
                Y,
                F,
                T,
                E,
                Lc,
                R,
                wk,
                Bm,
                Dinv,
                Mm,
                S3,
                G,
                dlt,
            )
            if it_j < 0:
                it = -1
                break
            it += it_j
        if it >= 0:
            return it
        X[:] = X_start
        k *= 2
    return -1


@jit
def rk4_substeps(t, dt, X, P, W, amp, Kb, Xt, F, T, E, Lc, R, wk):
    """The step from t by RK4 at ``P[P_HRK4]`` or less (the explicit scheme at its stable
    step needs no Newton: where a slack element snaps taut, the stage equations of the
    implicit one may have no solution). Returns True, or False (X at the start) where there
    is no such step or the state is no longer finite."""
    if P[P_HRK4] <= 0.0:
        return False
    X_start = X.copy()
    k = int(math.ceil(dt / P[P_HRK4] - 1e-9))
    h = dt / k
    for j in range(k):
        rk4_step(t + j * h, h, X, P, W, amp, Kb, Xt, F, T, E, Lc, R, wk)
    if _first_bad(X) >= 0:
        X[:] = X_start
        return False
    return True


@jit
def _scratch(n, N):
    F = np.empty((n + 1, 3))
    T = np.empty(n)
    E = np.empty((n, 3))
    Lc = np.empty(n)
    R = np.empty((3, 3))
    wk = np.empty(WK_SIZE)
    D1 = np.empty((1, N))
    return F, T, E, Lc, R, wk, D1


@jit
def run_rk4(X, step0, n_steps, dt, steps_per_out, P, W, out, out_nodes, k_out, ring, rs, info):
    """Advance X by n_steps RK4 steps from global step step0 (t = step * dt).

    Records every steps_per_out steps into out[k_out...], updates the lateral force after
    each record. Returns a status (ST_*); on NaN info = [time, first bad state index].
    """
    N = X.shape[0]
    n = int(P[P_N])
    F, T, E, Lc, R, wk, D1 = _scratch(n, N)
    Kb = np.empty((4, N))
    Xt = np.empty(N)
    amp = rs[RS_AMP]
    for s in range(n_steps):
        step = step0 + s
        t = step * dt
        rk4_step(t, dt, X, P, W, amp, Kb, Xt, F, T, E, Lc, R, wk)
        bad = _first_bad(X)
        if bad >= 0:
            info[0] = (step + 1) * dt
            info[1] = bad
            return ST_NAN
        if (step + 1) % steps_per_out == 0:
            tr = (step + 1) * dt
            record(tr, X, P, W, amp, out, k_out, F, T, E, Lc, R, wk, D1, out_nodes)
            amp = lateral_update(X[6 * (n - 1) + 1], ring, rs, P)
            k_out += 1
    return ST_OK


@jit
def run_imex(X, step0, n_steps, dt, steps_per_out, P, W, out, out_nodes, k_out, ring, rs, info):
    """As :func:`run_rk4` with :func:`imex_step`; info[2] accumulates Newton iterations,
    info[3] (where info has it) the steps that had to be split into sub-steps, info[4] those
    of them that RK4 took (:func:`rk4_substeps`)."""
    N = X.shape[0]
    n = int(P[P_N])
    nf = n - 1
    F, T, E, Lc, R, wk, D1 = _scratch(n, N)
    FE = np.empty((4, N))
    FI = np.empty((4, N))
    Z = np.empty(N)
    Y = np.empty(N)
    m = max(nf, 1)
    Bm = np.empty((n, 3, 3))
    Dinv = np.empty((m, 3, 3))
    Mm = np.empty((m, 3, 3))
    S3 = np.empty((3, 3))
    G = np.empty((m, 3))
    dlt = np.empty((m, 3))
    amp = rs[RS_AMP]
    iters = 0.0
    for s in range(n_steps):
        step = step0 + s
        t = step * dt
        it = imex_step(
            t, dt, X, P, W, amp, FE, FI, Z, Y, F, T, E, Lc, R, wk, Bm, Dinv, Mm, S3, G, dlt
        )
        split = it < 0
        if split:  # a failed step leaves X at its start
            it = imex_substeps(
                t, dt, X, P, W, amp, FE, FI, Z, Y, F, T, E, Lc, R, wk, Bm, Dinv, Mm, S3, G, dlt
            )
        if it < 0 and rk4_substeps(t, dt, X, P, W, amp, FE, Z, F, T, E, Lc, R, wk):
            it = 0
            if info.shape[0] > 4:
                info[4] += 1.0
        if it < 0:
            info[0] = t
            info[1] = -1.0
            info[2] += iters
            return ST_NEWTON
        if split and info.shape[0] > 3:
            info[3] += 1.0
        iters += it
        bad = _first_bad(X)
        if bad >= 0:
            info[0] = (step + 1) * dt
            info[1] = bad
            info[2] += iters
            return ST_NAN
        if (step + 1) % steps_per_out == 0:
            tr = (step + 1) * dt
            record(tr, X, P, W, amp, out, k_out, F, T, E, Lc, R, wk, D1, out_nodes)
            amp = lateral_update(X[6 * nf + 1], ring, rs, P)
            k_out += 1
    info[2] += iters
    return ST_OK


@jit
def record_first(X, P, W, out, out_nodes, ring, rs):
    """Record the initial state at t = 0 into row 0 and start the lateral window."""
    n = int(P[P_N])
    F, T, E, Lc, R, wk, D1 = _scratch(n, X.shape[0])
    record(0.0, X, P, W, 0.0, out, 0, F, T, E, Lc, R, wk, D1, out_nodes)
    lateral_update(X[6 * (n - 1) + 1], ring, rs, P)


@jit
def rhs_eval(t, X, P, W, amp, mode, dX, T_out):
    """Allocating wrapper of :func:`rhs_parts` for Python callers (tests, the Jacobian):
    mode 0 full, 1 explicit part, 2 implicit part; T_out (n,) gets the element tensions."""
    n = int(P[P_N])
    N = X.shape[0]
    F, T, E, Lc, R, wk, D1 = _scratch(n, N)
    if mode == 2:
        implicit_part(X, P, D1, 0, F, T, E, Lc, R)
    else:
        rhs_parts(t, X, P, W, amp, mode, D1, 0, F, T, E, Lc, R, wk)
    for i in range(N):
        dX[i] = D1[0, i]
    for j in range(n):
        T_out[j] = T[j]


@jit
def tether_forces_eval(Xn, P, rc, vc, beta, mode, F, T):
    """Wrapper of :func:`tether_loop` for Python callers: Xn holds the free nodes' positions
    then velocities (6 (n-1)); rc, vc the confluence point; mode 0 or 1 (meander beta)."""
    n = int(P[P_N])
    E = np.empty((n, 3))
    Lc = np.empty(n)
    tether_loop(
        Xn,
        P,
        rc[0],
        rc[1],
        rc[2],
        vc[0],
        vc[1],
        vc[2],
        math.cos(beta),
        -math.sin(beta),
        mode,
        F,
        T,
        E,
        Lc,
    )
