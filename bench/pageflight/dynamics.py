"""The equations of motion (numba), RK4, static equilibrium and the linear model.

State (size 6(n-1) + 13): positions of free nodes 1..n-1, their velocities, then the CG's
inertial position and inertial velocity, the body-to-inertial unit quaternion (w, x, y, z) and
the body angular rates (p, q, r). Frame: x downwind along the segment's nominal mean wind,
y = z cross x, z up; origin at the winch (node 0).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bench.pageflight import params as prm

# parameter-vector slots
P_N, P_L0, P_EA, P_BA, P_MNODE, P_TD, P_CDN, P_RHO, P_G, P_FB = range(10)
P_MASS, P_ME, P_IXX, P_IZZ, P_RB, P_RT, P_AREA, P_CD, P_UREF, P_SHEAR = range(10, 20)
P_RANT, P_WN = 20, 21
P_SIZE = 22

# columns of the 100 Hz record
R_T, R_CG, R_ANT, R_TTOP, R_TBOT, R_FAMP, R_EZ = 0, 1, 4, 7, 8, 9, 10
R_SIZE = 13


def param_vector(ph: prm.Physics) -> np.ndarray:
    P = np.zeros(P_SIZE)
    P[P_N] = ph.n
    P[P_L0] = ph.L / ph.n
    P[P_EA] = ph.EA
    P[P_BA] = prm.TETHER_BA
    P[P_MNODE] = prm.TETHER_MU * ph.L / ph.n
    P[P_TD] = prm.TETHER_D
    P[P_CDN] = prm.TETHER_CDN
    P[P_RHO] = prm.RHO
    P[P_G] = prm.G
    P[P_FB] = prm.BUOYANCY
    P[P_MASS] = prm.MASS
    P[P_ME] = ph.m_e
    P[P_IXX] = prm.IXX
    P[P_IZZ] = prm.IZZ
    P[P_RB] = prm.R_B
    P[P_RT] = prm.R_T
    P[P_AREA] = prm.AREA
    P[P_CD] = ph.C_D
    P[P_UREF] = ph.U_ref
    P[P_SHEAR] = ph.shear
    P[P_RANT] = prm.R_ANT
    P[P_WN] = ph.omega_n
    return P


@njit(cache=True, fastmath=True, error_model="numpy")
def _umean(z, uref, shear):
    if z < 0.1:
        z = 0.1
    return uref * (z / 10.0) ** shear


@njit(cache=True, fastmath=True, error_model="numpy")
def _interp(arr, dt, t):
    s = t / dt
    i = int(s)
    if i < 0:
        return arr[0]
    if i >= arr.shape[0] - 1:
        return arr[arr.shape[0] - 1]
    f = s - i
    return arr[i] * (1.0 - f) + arr[i + 1] * f


@njit(cache=True, fastmath=True, error_model="numpy")
def _tension(dx, dy, dz, dvx, dvy, dvz, l0, EA, BA):
    """(T, l) of an element from its end-to-end vector and rate; slack: 0; never pushes."""
    l = math.sqrt(dx * dx + dy * dy + dz * dz)
    eps = l / l0 - 1.0
    if eps <= 0.0:
        return 0.0, l
    ldot = (dx * dvx + dy * dvy + dz * dvz) / l
    T = EA * eps + BA * ldot / l0
    if T < 0.0:
        T = 0.0
    return T, l


@njit(cache=True, fastmath=True, error_model="numpy")
def rhs(t, y, dy, P, turb, dtw, md, dtm, famp, fn):
    """dy = f(t, y). ``turb`` rows u', v', w' at step dtw; ``md`` meander (rad) at dtm;
    ``famp`` the lateral-force amplitude (N); ``fn`` work array (n+1, 3)."""
    n = int(P[P_N])
    nf = n - 1
    a = 6 * nf
    rho = P[P_RHO]
    g = P[P_G]
    uref = P[P_UREF]
    shear = P[P_SHEAR]
    l0 = P[P_L0]
    EA = P[P_EA]
    BA = P[P_BA]

    up = _interp(turb[0], dtw, t)
    vp = _interp(turb[1], dtw, t)
    wp = _interp(turb[2], dtw, t)
    dl = _interp(md, dtm, t)
    eux = math.cos(dl)
    euy = -math.sin(dl)
    # cross-wind unit: z x e_u
    evx = -euy
    evy = eux

    # -- aerostat kinematics
    cx, cy, cz = y[a], y[a + 1], y[a + 2]
    vx, vy, vz = y[a + 3], y[a + 4], y[a + 5]
    qw, qx, qy, qz = y[a + 6], y[a + 7], y[a + 8], y[a + 9]
    qn = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw *= qn
    qx *= qn
    qy *= qn
    qz *= qn
    wbx, wby, wbz = y[a + 10], y[a + 11], y[a + 12]
    R00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    R01 = 2.0 * (qx * qy - qw * qz)
    R02 = 2.0 * (qx * qz + qw * qy)
    R10 = 2.0 * (qx * qy + qw * qz)
    R11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    R12 = 2.0 * (qy * qz - qw * qx)
    R20 = 2.0 * (qx * qz - qw * qy)
    R21 = 2.0 * (qy * qz + qw * qx)
    R22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    # body z axis in the inertial frame; every offset lies along it
    ezx, ezy, ezz = R02, R12, R22
    wix = R00 * wbx + R01 * wby + R02 * wbz
    wiy = R10 * wbx + R11 * wby + R12 * wbz
    wiz = R20 * wbx + R21 * wby + R22 * wbz

    # centre of pressure (= buoyancy) and its velocity
    rb = P[P_RB]
    dxp, dyp, dzp = rb * ezx, rb * ezy, rb * ezz
    vdx = vx + (wiy * dzp - wiz * dyp)
    vdy = vy + (wiz * dxp - wix * dzp)
    vdz = vz + (wix * dyp - wiy * dxp)
    zd = cz + dzp
    ud = _umean(zd, uref, shear) + up
    wxd = ud * eux + vp * evx - vdx
    wyd = ud * euy + vp * evy - vdy
    wzd = wp - vdz
    vr = math.sqrt(wxd * wxd + wyd * wyd + wzd * wzd)
    kd = 0.5 * rho * P[P_AREA] * P[P_CD] * vr
    FDx, FDy, FDz = kd * wxd, kd * wyd, kd * wzd
    FB = P[P_FB]
    Fly = famp * math.sin(P[P_WN] * t)

    # confluence point (node n)
    rt = P[P_RT]
    tx, ty, tz = rt * ezx, rt * ezy, rt * ezz
    pnx, pny, pnz = cx + tx, cy + ty, cz + tz
    vnx = vx + (wiy * tz - wiz * ty)
    vny = vy + (wiz * tx - wix * tz)
    vnz = vz + (wix * ty - wiy * tx)

    for i in range(n + 1):
        fn[i, 0] = 0.0
        fn[i, 1] = 0.0
        fn[i, 2] = 0.0

    kdn = 0.5 * rho * P[P_CDN] * P[P_TD]
    # elements j = 1..n between nodes j-1 and j
    ax, ay, az, avx, avy, avz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0  # node 0: the winch
    for j in range(1, n + 1):
        if j < n:
            k = 3 * (j - 1)
            bx, by, bz = y[k], y[k + 1], y[k + 2]
            k += 3 * nf
            bvx, bvy, bvz = y[k], y[k + 1], y[k + 2]
        else:
            bx, by, bz = pnx, pny, pnz
            bvx, bvy, bvz = vnx, vny, vnz
        ex, ey, ez = bx - ax, by - ay, bz - az
        T, l = _tension(ex, ey, ez, bvx - avx, bvy - avy, bvz - avz, l0, EA, BA)
        il = 1.0 / l
        tux, tuy, tuz = ex * il, ey * il, ez * il
        # drag on the mean wind at mid-height, normal component only
        um = _umean(0.5 * (az + bz), uref, shear)
        rx = um * eux - 0.5 * (avx + bvx)
        ry = um * euy - 0.5 * (avy + bvy)
        rz = -0.5 * (avz + bvz)
        rt_ = rx * tux + ry * tuy + rz * tuz
        nx, ny, nz = rx - rt_ * tux, ry - rt_ * tuy, rz - rt_ * tuz
        kk = 0.5 * kdn * l * math.sqrt(nx * nx + ny * ny + nz * nz)
        fn[j - 1, 0] += T * tux + kk * nx
        fn[j - 1, 1] += T * tuy + kk * ny
        fn[j - 1, 2] += T * tuz + kk * nz
        fn[j, 0] += -T * tux + kk * nx
        fn[j, 1] += -T * tuy + kk * ny
        fn[j, 2] += -T * tuz + kk * nz
        ax, ay, az, avx, avy, avz = bx, by, bz, bvx, bvy, bvz

    # free nodes
    mn = P[P_MNODE]
    for j in range(1, n):
        k = 3 * (j - 1)
        dy[k] = y[k + 3 * nf]
        dy[k + 1] = y[k + 1 + 3 * nf]
        dy[k + 2] = y[k + 2 + 3 * nf]
        dy[k + 3 * nf] = fn[j, 0] / mn
        dy[k + 1 + 3 * nf] = fn[j, 1] / mn
        dy[k + 2 + 3 * nf] = fn[j, 2] / mn - g

    # aerostat: forces
    Ftx, Fty, Ftz = fn[n, 0], fn[n, 1], fn[n, 2]
    me = P[P_ME]
    dy[a] = vx
    dy[a + 1] = vy
    dy[a + 2] = vz
    dy[a + 3] = (FDx + Ftx) / me
    dy[a + 4] = (FDy + Fly + Fty) / me
    dy[a + 5] = (FDz + FB - P[P_MASS] * g + Ftz) / me
    # moments about the CG (inertial): offset x force
    Px, Py, Pz = FDx, FDy + Fly, FDz + FB
    Mx = (dyp * Pz - dzp * Py) + (ty * Ftz - tz * Fty)
    My = (dzp * Px - dxp * Pz) + (tz * Ftx - tx * Ftz)
    Mz = (dxp * Py - dyp * Px) + (tx * Fty - ty * Ftx)
    # to the body frame (R^T)
    mbx = R00 * Mx + R10 * My + R20 * Mz
    mby = R01 * Mx + R11 * My + R21 * Mz
    mbz = R02 * Mx + R12 * My + R22 * Mz
    I1 = P[P_IXX]
    I3 = P[P_IZZ]
    dy[a + 10] = (mbx - (I3 - I1) * wby * wbz) / I1
    dy[a + 11] = (mby - (I1 - I3) * wbx * wbz) / I1
    dy[a + 12] = mbz / I3
    # quaternion: qdot = 0.5 q (x) (0, w_b)
    dy[a + 6] = -0.5 * (qx * wbx + qy * wby + qz * wbz)
    dy[a + 7] = 0.5 * (qw * wbx + qy * wbz - qz * wby)
    dy[a + 8] = 0.5 * (qw * wby + qz * wbx - qx * wbz)
    dy[a + 9] = 0.5 * (qw * wbz + qx * wby - qy * wbx)


@njit(cache=True, fastmath=True, error_model="numpy")
def _record(y, P, rec, i, t, famp):
    n = int(P[P_N])
    nf = n - 1
    a = 6 * nf
    qw, qx, qy, qz = y[a + 6], y[a + 7], y[a + 8], y[a + 9]
    ezx = 2.0 * (qx * qz + qw * qy)
    ezy = 2.0 * (qy * qz - qw * qx)
    ezz = 1.0 - 2.0 * (qx * qx + qy * qy)
    rec[i, R_T] = t
    for k in range(3):
        rec[i, R_CG + k] = y[a + k]
    rec[i, R_ANT] = y[a] + P[P_RANT] * ezx
    rec[i, R_ANT + 1] = y[a + 1] + P[P_RANT] * ezy
    rec[i, R_ANT + 2] = y[a + 2] + P[P_RANT] * ezz
    rec[i, R_EZ] = ezx
    rec[i, R_EZ + 1] = ezy
    rec[i, R_EZ + 2] = ezz
    rec[i, R_FAMP] = famp
    # top element: node n-1 to the confluence point
    wbx, wby, wbz = y[a + 10], y[a + 11], y[a + 12]
    R00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    R01 = 2.0 * (qx * qy - qw * qz)
    R10 = 2.0 * (qx * qy + qw * qz)
    R11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    R20 = 2.0 * (qx * qz - qw * qy)
    R21 = 2.0 * (qy * qz + qw * qx)
    wix = R00 * wbx + R01 * wby + ezx * wbz
    wiy = R10 * wbx + R11 * wby + ezy * wbz
    wiz = R20 * wbx + R21 * wby + ezz * wbz
    rt = P[P_RT]
    tx, ty, tz = rt * ezx, rt * ezy, rt * ezz
    px, py, pz = y[a] + tx, y[a + 1] + ty, y[a + 2] + tz
    vx = y[a + 3] + (wiy * tz - wiz * ty)
    vy = y[a + 4] + (wiz * tx - wix * tz)
    vz = y[a + 5] + (wix * ty - wiy * tx)
    if nf > 0:
        k = 3 * (nf - 1)
        bx, by, bz = y[k], y[k + 1], y[k + 2]
        k += 3 * nf
        bvx, bvy, bvz = y[k], y[k + 1], y[k + 2]
    else:
        bx, by, bz, bvx, bvy, bvz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    T, _ = _tension(
        px - bx, py - by, pz - bz, vx - bvx, vy - bvy, vz - bvz, P[P_L0], P[P_EA], P[P_BA]
    )
    rec[i, R_TTOP] = T
    if nf > 0:
        T1, _ = _tension(
            y[0], y[1], y[2], y[3 * nf], y[3 * nf + 1], y[3 * nf + 2], P[P_L0], P[P_EA], P[P_BA]
        )
    else:
        T1 = T
    rec[i, R_TBOT] = T1


@njit(cache=True, fastmath=True, error_model="numpy")
def integrate(
    y,
    P,
    turb,
    dtw,
    md,
    dtm,
    dt,
    steps_per_rec,
    nrec,
    lat_every,
    lat_window,
    f0_per_yamp,
    fmax,
    gain,
):
    """RK4 at the fixed step ``dt`` from t = 0; a record every ``steps_per_rec`` steps
    (``nrec`` + 1 records, the first at t = 0). Every ``lat_every`` records the CG's y enters a
    ring buffer of ``lat_window`` samples (the trailing 60 s) and the lateral amplitude
    gain * min(F_0, F_max) is refreshed; it is held between refreshes."""
    nst = y.shape[0]
    n = int(P[P_N])
    a = 6 * (n - 1)
    fn = np.zeros((n + 1, 3))
    k1 = np.empty(nst)
    k2 = np.empty(nst)
    k3 = np.empty(nst)
    k4 = np.empty(nst)
    yt = np.empty(nst)
    rec = np.empty((nrec + 1, R_SIZE))
    ring = np.zeros(lat_window)
    rs = 0.0
    rss = 0.0
    cnt = 0
    head = 0
    famp = 0.0
    h2 = 0.5 * dt
    for irec in range(nrec + 1):
        t0 = irec * steps_per_rec * dt
        if irec % lat_every == 0:
            yy = y[a + 1]
            if cnt == lat_window:
                old = ring[head]
                rs -= old
                rss -= old * old
            else:
                cnt += 1
            ring[head] = yy
            rs += yy
            rss += yy * yy
            head = (head + 1) % lat_window
            mean = rs / cnt
            var = rss / cnt - mean * mean
            if var < 0.0:
                var = 0.0
            f0 = f0_per_yamp * math.sqrt(2.0) * math.sqrt(var)
            famp = gain * min(f0, fmax)
        _record(y, P, rec, irec, t0, famp)
        if irec == nrec:
            break
        for s in range(steps_per_rec):
            t = t0 + s * dt
            rhs(t, y, k1, P, turb, dtw, md, dtm, famp, fn)
            for i in range(nst):
                yt[i] = y[i] + h2 * k1[i]
            rhs(t + h2, yt, k2, P, turb, dtw, md, dtm, famp, fn)
            for i in range(nst):
                yt[i] = y[i] + h2 * k2[i]
            rhs(t + h2, yt, k3, P, turb, dtw, md, dtm, famp, fn)
            for i in range(nst):
                yt[i] = y[i] + dt * k3[i]
            rhs(t + dt, yt, k4, P, turb, dtw, md, dtm, famp, fn)
            for i in range(nst):
                y[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            qn = 1.0 / math.sqrt(y[a + 6] ** 2 + y[a + 7] ** 2 + y[a + 8] ** 2 + y[a + 9] ** 2)
            for i in range(4):
                y[a + 6 + i] *= qn
    return rec


# -- static equilibrium ---------------------------------------------------------------------


def static_equilibrium(ph: prm.Physics, iterations: int = 60) -> np.ndarray:
    """The state at rest under the mean wind along +x (no turbulence, no lateral force).

    Shooting from the aerostat down: the aerostat's force balance gives the top element's
    tension vector, its moment balance the tilt of the body axis; each node's balance then gives
    the next element below. The whole configuration is shifted so node 0 sits on the winch and
    the loads that depend on height (drags) are recomputed, until the shift vanishes.
    """
    n = ph.n
    l0 = ph.L / n
    mn = prm.TETHER_MU * ph.L / n
    kdn = 0.5 * prm.RHO * prm.TETHER_CDN * prm.TETHER_D
    c = np.array([0.0, 0.0, ph.L + 0.0])
    nodes = np.zeros((n + 1, 3))
    elem_drag = np.zeros((n + 1, 3))  # drag of element j (index j), total
    W = np.array([0.0, 0.0, -prm.MASS * prm.G])
    FBv = np.array([0.0, 0.0, prm.BUOYANCY])
    ez = np.array([0.0, 0.0, 1.0])
    for _ in range(iterations):
        for _inner in range(3):
            zD = c[2] + prm.R_B * ez[2]
            FD = np.array([0.5 * prm.RHO * prm.AREA * ph.C_D * ph.u_mean(zD) ** 2, 0.0, 0.0])
            # moment balance: ez parallel to (r_B - r_T)(F_B + F_D) - r_T W
            v = (prm.R_B - prm.R_T) * (FBv + FD) - prm.R_T * W
            ez = v / np.linalg.norm(v)
        F_conf = -(FBv + W + FD)  # what the tether exerts at the confluence point
        nodes[n] = c + prm.R_T * ez
        f_down = F_conf - 0.5 * elem_drag[n]  # element n's pull on the aerostat
        for j in range(n, 0, -1):
            T = np.linalg.norm(f_down)
            lj = l0 * (1.0 + T / ph.EA)
            nodes[j - 1] = nodes[j] + lj * f_down / T
            if j > 1:
                # node j-1: -f_down (element j pulls it up) + f (element j-1) + loads = 0
                loads = (
                    np.array([0.0, 0.0, -mn * prm.G]) + 0.5 * elem_drag[j] + 0.5 * elem_drag[j - 1]
                )
                f_down = f_down - loads
        shift = nodes[0].copy()
        c = c - shift
        nodes -= shift
        # element drags from this geometry
        for j in range(1, n + 1):
            e = nodes[j] - nodes[j - 1]
            l = np.linalg.norm(e)
            tu = e / l
            um = ph.u_mean(0.5 * (nodes[j, 2] + nodes[j - 1, 2]))
            r = np.array([um, 0.0, 0.0])
            nv = r - (r @ tu) * tu
            elem_drag[j] = kdn * l * np.linalg.norm(nv) * nv
        if np.linalg.norm(shift) < 1e-13:
            break
    # quaternion: rotation of z onto ez about y
    beta = math.atan2(ez[0], ez[2])
    y = np.zeros(6 * (n - 1) + 13)
    for j in range(1, n):
        y[3 * (j - 1) : 3 * j] = nodes[j]
    a = 6 * (n - 1)
    y[a : a + 3] = c
    y[a + 6] = math.cos(beta / 2)
    y[a + 8] = math.sin(beta / 2)
    return y


# -- linear model ---------------------------------------------------------------------------


def _qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = p
    w2, x2, y2, z2 = q
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def jacobian(y0: np.ndarray, P: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian in the reduced 6n + 6 state (orientation as a small
    rotation vector in the body frame), with no turbulence and no lateral force."""
    n = int(P[P_N])
    a = 6 * (n - 1)
    q0 = y0[a + 6 : a + 10].copy()
    q0c = q0 * np.array([1, -1, -1, -1])
    turb = np.zeros((3, 4))
    md = np.zeros(4)
    fn = np.zeros((n + 1, 3))
    m = a + 12

    def full(x: np.ndarray) -> np.ndarray:
        y = np.empty(a + 13)
        y[: a + 6] = x[: a + 6]
        d = x[a + 6 : a + 9]
        dq = np.array([1.0, *(0.5 * d)])
        dq /= np.linalg.norm(dq)
        y[a + 6 : a + 10] = _qmul(q0, dq)
        y[a + 10 : a + 13] = x[a + 9 : a + 12]
        return y

    def f(x: np.ndarray) -> np.ndarray:
        y = full(x)
        dy = np.empty_like(y)
        rhs(0.0, y, dy, P, turb, 1.0, md, 1.0, 0.0, fn)
        out = np.empty(m)
        out[: a + 6] = dy[: a + 6]
        out[a + 6 : a + 9] = 2.0 * _qmul(q0c, dy[a + 6 : a + 10])[1:]
        out[a + 9 : a + 12] = dy[a + 10 : a + 13]
        return out

    x0 = np.zeros(m)
    x0[: a + 6] = y0[: a + 6]
    x0[a + 9 :] = y0[a + 10 :]
    J = np.empty((m, m))
    for i in range(m):
        h = eps * max(1.0, abs(x0[i]))
        xp = x0.copy()
        xm = x0.copy()
        xp[i] += h
        xm[i] -= h
        J[:, i] = (f(xp) - f(xm)) / (2 * h)
    return J


def rk4_stable_step(eigs: np.ndarray) -> float:
    """Largest h with |R(h lambda)| <= 1 for every eigenvalue (R: RK4's amplification)."""

    def amp(z: complex) -> float:
        return abs(1 + z + z * z / 2 + z**3 / 6 + z**4 / 24)

    hmax = math.inf
    for lam in eigs:
        if abs(lam) < 1e-6:
            continue
        lo, hi = 0.0, 10.0 / abs(lam)
        if amp(hi * lam) <= 1.0 + 1e-12:
            continue
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            if amp(mid * lam) <= 1.0 + 1e-12:
                lo = mid
            else:
                hi = mid
        hmax = min(hmax, lo)
    return hmax


def residual(y: np.ndarray, P: np.ndarray) -> float:
    """max |dy| at the state y with no turbulence and no lateral force."""
    n = int(P[P_N])
    dy = np.empty_like(y)
    rhs(0.0, y, dy, P, np.zeros((3, 4)), 1.0, np.zeros(4), 1.0, 0.0, np.zeros((n + 1, 3)))
    return float(np.max(np.abs(dy)))
