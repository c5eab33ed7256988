"""One constant-length segment: wind at the aerostat, static start, RK4, 100 Hz record."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from bench.pageflight import dynamics as dyn
from bench.pageflight import params as prm
from bench.pageflight import wind as wnd

REC_DT = 0.01  # s, the truth record (every instrument is sampled from it)
LAT_DT = 0.05  # s, the CG's y enters the trailing-60-s RMS at this rate
DROP = 120.0  # s, dropped at every segment start


@dataclass
class Segment:
    physics: prm.Physics
    dt: float
    stable_dt: float
    z_a: float
    records: np.ndarray  # (N, R_SIZE), t from the static start
    wall_s: float
    drop: float = DROP

    @property
    def t(self) -> np.ndarray:
        return self.records[:, dyn.R_T]

    def kept(self) -> np.ndarray:
        """The records after the drop."""
        return self.records[self.records[:, dyn.R_T] >= self.drop - 1e-9]


def stable_step(ph: prm.Physics) -> tuple[float, np.ndarray]:
    y0 = dyn.static_equilibrium(ph)
    P = dyn.param_vector(ph)
    eig = np.linalg.eigvals(dyn.jacobian(y0, P))
    return dyn.rk4_stable_step(eig), y0


def simulate_segment(
    ph: prm.Physics,
    duration: float,
    rng: np.random.Generator,
    meander_rad: np.ndarray | None = None,
    meander_dt: float = 0.1,
    dt_factor: float = 0.6,
    drop: float = DROP,
    tail: float = 2.0,
) -> Segment:
    """Simulate ``drop + duration + tail`` seconds from the static equilibrium.

    ``meander_rad``: the direction offset (rad, positive = wind FROM direction clockwise)
    sampled at ``meander_dt`` from this segment's static start, or None.
    """
    wall0 = time.perf_counter()
    h_stab, y0 = stable_step(ph)
    spr = int(math.ceil(REC_DT / (dt_factor * h_stab)))
    dt = REC_DT / spr
    total = drop + duration + tail
    nrec = int(round(total / REC_DT))
    z_a = float(y0[6 * (ph.n - 1) + 2])
    Ua = ph.u_mean(z_a)
    sig_u = ph.sigma_ratio * ph.I * ph.U_ref
    Lu = ph.length_ratio * prm.l_u(z_a)
    turb = np.zeros((3, int(math.ceil(total / wnd.DT_WIND)) + 2))
    turb[0] = wnd.synthesize(rng, "u", sig_u, Lu, Ua, total)
    turb[1] = wnd.synthesize(rng, "v", 0.78 * sig_u, 0.5 * Lu, Ua, total)
    if ph.sigma_w > 0:
        turb[2] = wnd.synthesize(rng, "v", ph.sigma_w, ph.L_w, Ua, total)
    if meander_rad is None:
        md = np.zeros(4)
        mdt = 1e3
    else:
        # FROM clockwise by d turns the downwind vector clockwise by d too: the dynamics
        # take that clockwise angle (e_u = (cos d, -sin d))
        md = np.asarray(meander_rad, dtype=float)
        mdt = meander_dt
    m_e = ph.m_e
    wn = ph.omega_n
    zeta = prm.RHO * prm.AREA * Ua * ph.C_D / (4.0 * m_e * wn)
    f0_per_yamp = 2.0 * m_e * zeta * wn**2
    fmax = 0.5 * prm.RHO * Ua**2 * prm.AREA * prm.C_YMAX
    lat_every = int(round(LAT_DT / REC_DT))
    lat_window = int(round(60.0 / LAT_DT))
    P = dyn.param_vector(ph)
    y = y0.copy()
    rec = dyn.integrate(
        y,
        P,
        turb,
        wnd.DT_WIND,
        md,
        mdt,
        dt,
        spr,
        nrec,
        lat_every,
        lat_window,
        f0_per_yamp,
        fmax,
        ph.lateral_gain,
    )
    return Segment(ph, dt, h_stab, z_a, rec, time.perf_counter() - wall0, drop)


def paper_stats(seg: Segment, window: float = 600.0) -> dict[str, float]:
    """The reference table's statistics over ``window`` s after the drop, from the truth.

    Paper's convention: x into the wind (= -x here), y transverse (= -y, right-handed with z
    up), CG relative to the winch; theta = the time mean of the winch-to-CG line's angle from
    the vertical; T = tension of the top element.
    """
    r = seg.records
    sel = (r[:, dyn.R_T] >= seg.drop - 1e-9) & (r[:, dyn.R_T] < seg.drop + window - 1e-9)
    r = r[sel]
    x = -r[:, dyn.R_CG]
    y = -r[:, dyn.R_CG + 1]
    z = r[:, dyn.R_CG + 2]
    T = r[:, dyn.R_TTOP]
    th = np.arctan2(np.hypot(x, y), z)
    return {
        "x": float(x.mean()),
        "y": float(y.mean()),
        "z": float(z.mean()),
        "sigma_x": float(x.std()),
        "sigma_y": float(y.std()),
        "sigma_z": float(z.std()),
        "theta": float(th.mean()),
        "T": float(T.mean()),
        "sigma_T": float(T.std()),
        "theta_of_mean": float(math.atan2(math.hypot(x.mean(), y.mean()), z.mean())),
        "F_lat_mean": float(r[:, dyn.R_FAMP].mean()),
    }
