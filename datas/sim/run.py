"""Simulate one constant-length segment: :func:`simulate_segment` -> :class:`SegmentResult`."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from datas.errors import ConfigError, SimulationError
from datas.sim import kernels as kn
from datas.sim.config import Resolved, SimConfig, resolve
from datas.sim.environment import (
    AnemometerRaw,
    Streams,
    anemometer_inputs,
    meander_series,
    series_length,
    wind_inputs,
)
from datas.sim.integrator import (
    LateralCoefficients,
    Model,
    choose_step,
    create_time_scheme,
    lateral_coefficients,
    rk4_stable_step,
    static_equilibrium,
)

__all__ = ["SegmentResult", "simulate_segment"]

FloatArray = NDArray[np.float64]

#: Progress callback: (simulated seconds done, simulated seconds in total).
Progress = Callable[[float, float], None]


@dataclass(frozen=True)
class SegmentResult:
    """One simulated segment, recorded at ``config.output_rate_hz`` from t = 0.

    Frame: the simulation's (x downwind, y transverse, z up, origin at the winch);
    :mod:`datas.sim.stats` converts to the paper's convention, :mod:`datas.sim.instruments`
    to east-north-up with ``config.wind.direction_deg``.

    Attributes
    ----------
    config : SimConfig
    L : float
        Unstretched tether length (m).
    duration_s : float
        Simulated time (s), the static start at t = 0 included.
    seed : int
    flight_seed : int
        Seed of the flight-level meander realisation.
    t0_s : float
        Segment start within the flight (s), for the meander.
    scheme : str
    dt_s : float
        Integration step (s).
    t_s : (N,) array
        Output times (s).
    cg_m : (N, 3) array
        CG position (m).
    euler_rad : (N, 3) array
        phi, theta, psi (rad), Z-Y-X.
    cg_velocity_mps : (N, 3) array
        CG velocity, inertial (m/s).
    body_rates_radps : (N, 3) array
        p, q, r (rad/s).
    antenna_m : (N, 3) array
        GPS antenna (``r_A`` on the body axis) (m).
    tension_top_n : (N,) array
        Tension of element n, at the confluence point (N).
    tension_winch_n : (N,) array
        Tension of element 1, at the winch (N).
    lateral_force_n : (N,) array
        The lateral force applied along y (N).
    wind_aerostat_mps : (N, 3) array
        Wind at r_D, turbulence included (m/s).
    node_positions_m : (N, n - 1, 3) array or None
        Free node positions if recorded.
    X0 : (6n+6,) array
        The static equilibrium the run started from.
    lateral : LateralCoefficients
        z_a, U(z_a), omega_n, zeta_y, F_max of the segment.
    W : (4, N_w) array
        Wind input of the kernels (u', v', w' at the aerostat, beta), every ``wind_dt_s``.
    wind_dt_s : float
    anemometers : AnemometerRaw
    newton_iterations : float
        Mean Newton iterations per IMEX step (0 for RK4).
    split_steps : int
        IMEX steps whose implicit stages did not converge and were taken again as 2, 4 or
        8 sub-steps (0 for RK4).
    rk4_steps : int
        Those of them that did not converge in sub-steps either and were taken by RK4 at
        ``rk4_step_fraction`` of its stable step.
    wall_time_s : float
    """

    config: SimConfig
    L: float
    duration_s: float
    seed: int
    flight_seed: int
    t0_s: float
    scheme: str
    dt_s: float
    t_s: FloatArray
    cg_m: FloatArray
    euler_rad: FloatArray
    cg_velocity_mps: FloatArray
    body_rates_radps: FloatArray
    antenna_m: FloatArray
    tension_top_n: FloatArray
    tension_winch_n: FloatArray
    lateral_force_n: FloatArray
    wind_aerostat_mps: FloatArray
    node_positions_m: FloatArray | None
    X0: FloatArray
    lateral: LateralCoefficients
    W: FloatArray
    wind_dt_s: float
    anemometers: AnemometerRaw
    newton_iterations: float
    split_steps: int
    rk4_steps: int
    wall_time_s: float


def _antenna(cg: FloatArray, euler: FloatArray, r_Az: float) -> FloatArray:
    phi, theta, psi = euler[:, 0], euler[:, 1], euler[:, 2]
    ez = np.stack(
        [
            np.cos(phi) * np.sin(theta) * np.cos(psi) + np.sin(phi) * np.sin(psi),
            np.cos(phi) * np.sin(theta) * np.sin(psi) - np.sin(phi) * np.cos(psi),
            np.cos(phi) * np.cos(theta),
        ],
        axis=1,
    )
    return cg + r_Az * ez


def simulate_segment(
    config: SimConfig,
    L: float,
    duration_s: float,
    seed: int,
    *,
    t0_s: float = 0.0,
    flight_seed: int | None = None,
    record_nodes: bool = False,
    progress: Progress | None = None,
    chunk_s: float = 20.0,
    X_start: FloatArray | None = None,
) -> SegmentResult:
    """Simulate one segment of constant tether length from its static equilibrium.

    Parameters
    ----------
    config : SimConfig
        Parameters, effects and scheme (``config.scheme``: "imex" or "rk4").
    L : float
        Unstretched tether length (m).
    duration_s : float
        Simulated time (s), rounded up to whole output intervals. The page's segments are
        720 s: 120 s of start (dropped by :func:`datas.sim.stats.segment_stats`) + 600 s.
    seed : int
        Seed of the segment's turbulence and anemometers (``np.random.SeedSequence``).
    t0_s : float
        Start of the segment within its flight (s): where the segment sits in the flight's
        one meander realisation (``wind_direction_meander`` effect).
    flight_seed : int, optional
        Seed of the flight's meander realisation (default: ``seed``). Segments of one
        flight share it.
    record_nodes : bool
        Also record every free node's position.
    progress : callable, optional
        Called as ``progress(t_done_s, duration_s)`` after each chunk of ``chunk_s``.
    chunk_s : float
        Simulated seconds per call of the compiled loop.
    X_start : array, optional
        Start from this state (order of :func:`datas.sim.integrator.state_index`) instead
        of the static equilibrium; z_a (turbulence, lateral force) still comes from the
        static equilibrium. For perturbation studies and tests.

    Returns
    -------
    SegmentResult

    Raises
    ------
    ConfigError
        Bad L, duration or seed.
    SimulationError
        No static equilibrium, or a non-finite state (the message names the time and node).
    """
    if not (isinstance(duration_s, int | float) and math.isfinite(duration_s) and duration_s > 0):
        raise ConfigError(f"duration_s must be a finite number > 0 s, got {duration_s!r}")
    if not (isinstance(seed, int | np.integer) and seed >= 0):
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    if not (math.isfinite(t0_s) and t0_s >= 0):
        raise ConfigError(f"t0_s must be a finite number >= 0 s, got {t0_s!r}")
    wall0 = time.perf_counter()
    res = resolve(config, L)
    dtw = config.wind.dt_s
    seed = int(seed)
    flight_seed = seed if flight_seed is None else int(flight_seed)
    heights = config.wind.anemometer_heights
    streams = Streams.from_seed(seed, len(heights))
    turb = config.wind.turbulence

    # wind grid length, meander, static start
    n_w = series_length(duration_s, dtw)
    beta = meander_series(res, t0_s, n_w, dtw, flight_seed)
    X0 = static_equilibrium(Model(res, None, beta0=float(beta[0])))
    z_a = float(X0[6 * (res.n - 1) + 2])
    lat = lateral_coefficients(res, z_a)
    pf = config.wind.period_factor
    W = wind_inputs(res, z_a, duration_s, dtw, streams, beta, turb, pf)
    model = Model(res, W, dtw, lat)
    # the step of last resort of an IMEX step that fails in sub-steps too
    model.P[kn.P_HRK4] = config.rk4_step_fraction * rk4_stable_step(res)

    # step and output
    T_out = 1.0 / config.output_rate_hz
    dt, spo = choose_step(config, res, T_out)
    n_out = int(math.ceil(duration_s / T_out - 1e-9))
    duration = n_out * T_out
    scheme = create_time_scheme(config.scheme)
    out = np.zeros((n_out + 1, kn.O_SIZE))
    nodes = np.zeros((n_out + 1, 3 * (res.n - 1) if record_nodes else 0))
    nwin = max(1, int(round(res.window_s / T_out)))
    ring = np.zeros(nwin)
    rs = np.zeros(kn.RS_SIZE)
    info = np.zeros(5)
    X = X0.copy()
    if X_start is not None:
        X = np.array(X_start, dtype=np.float64)
        if X.shape != X0.shape or not np.all(np.isfinite(X)):
            raise ConfigError(f"X_start must be {X0.size} finite values, got shape {X.shape}")
    kn.record_first(X, model.P, model.W, out, nodes, ring, rs)

    chunk_out = max(1, int(round(chunk_s / T_out)))
    k_out = 1
    while k_out <= n_out:
        m = min(chunk_out, n_out + 1 - k_out)
        step0 = (k_out - 1) * spo
        st = scheme.run(
            X, step0, m * spo, dt, spo, model.P, model.W, out, nodes, k_out, ring, rs, info
        )
        if st != kn.ST_OK:
            raise _failure(st, info, res, config.scheme, dt)
        k_out += m
        if progress is not None:
            progress(min((k_out - 1) * T_out, duration), duration)

    anem = anemometer_inputs(
        res, heights, duration, dtw, streams, beta, config.wind.direction_deg, turb, pf
    )
    cg = out[:, kn.O_X : kn.O_X + 3].copy()
    eul = out[:, kn.O_EUL : kn.O_EUL + 3].copy()
    n_steps = n_out * spo
    return SegmentResult(
        config=config,
        L=float(L),
        duration_s=duration,
        seed=seed,
        flight_seed=flight_seed,
        t0_s=float(t0_s),
        scheme=config.scheme,
        dt_s=dt,
        t_s=out[:, kn.O_T].copy(),
        cg_m=cg,
        euler_rad=eul,
        cg_velocity_mps=out[:, kn.O_V : kn.O_V + 3].copy(),
        body_rates_radps=out[:, kn.O_W : kn.O_W + 3].copy(),
        antenna_m=_antenna(cg, eul, res.r_Az),
        tension_top_n=out[:, kn.O_TTOP].copy(),
        tension_winch_n=out[:, kn.O_TBOT].copy(),
        lateral_force_n=out[:, kn.O_FLAT].copy(),
        wind_aerostat_mps=out[:, kn.O_WIND : kn.O_WIND + 3].copy(),
        node_positions_m=nodes.reshape(n_out + 1, res.n - 1, 3) if record_nodes else None,
        X0=X0,
        lateral=lat,
        W=W,
        wind_dt_s=dtw,
        anemometers=anem,
        newton_iterations=float(info[2]) / n_steps if config.scheme == "imex" else 0.0,
        split_steps=int(info[3]),
        rk4_steps=int(info[4]),
        wall_time_s=time.perf_counter() - wall0,
    )


def _failure(st: int, info: FloatArray, res: Resolved, scheme: str, dt: float) -> SimulationError:
    t = info[0]
    if st == kn.ST_NAN:
        i = int(info[1])
        nf = res.n - 1
        if i < 3 * nf:
            where = f"position of tether node {i // 3 + 1}"
        elif i < 6 * nf:
            where = f"velocity of tether node {(i - 3 * nf) // 3 + 1}"
        else:
            names = ["x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]
            where = f"aerostat state {names[i - 6 * nf]}"
        return SimulationError(
            f"non-finite state at t = {t:.4f} s ({where}), L = {res.L} m, "
            f"scheme {scheme}, dt = {dt:.3g} s"
        )
    return SimulationError(
        f"implicit stage did not converge at t = {t:.4f} s, L = {res.L} m, dt = {dt:.3g} s "
        f"(nor in {kn.MAX_SUBSTEPS} sub-steps, nor by RK4 at its stable step)"
    )
