"""datas.sim: the tethered-aerostat simulator of the baseline model (``baseline-model.md``).

Lumped-mass tether (n elements, spring-dashpot, slack, gravity, normal drag in the mean wind)
and a 6-DOF rigid aerostat (buoyancy, weight, drag at r_D with turbulence, tether at r_T,
isotropic added mass; paper eqs. 6-7), the lateral force of Section IV F, von Karman
turbulence, static start, RK4 (reference) or the fast IMEX scheme.

Layout (as MoorDyn's): :mod:`~datas.sim.config` (parameters and effects),
:mod:`~datas.sim.environment` (wind), :mod:`~datas.sim.line` and :mod:`~datas.sim.body`
(forces), :mod:`~datas.sim.kernels` (all compiled code), :mod:`~datas.sim.integrator`
(state vector, static equilibrium, step selection, schemes), :mod:`~datas.sim.run`
(:func:`simulate_segment`), :mod:`~datas.sim.instruments` (what the flight file records),
:mod:`~datas.sim.stats` (the page's segment statistics), :mod:`~datas.sim.linear` (Table 5).

Example
-------
>>> from datas.sim import SimConfig, simulate_segment, segment_stats
>>> r = simulate_segment(SimConfig(), L=45.0, duration_s=720.0, seed=0)  # doctest: +SKIP
>>> segment_stats(r).theta  # doctest: +SKIP
0.62...
"""

from datas.sim.config import (
    EFFECT_IDS,
    EFFECT_PARAMETERS,
    SCHEMES,
    AerostatParams,
    Effects,
    LateralForceParams,
    Resolved,
    SimConfig,
    TetherParams,
    WindParams,
    flight9,
    resolve,
)
from datas.sim.instruments import (
    AnemometerSeries,
    RoverSeries,
    TensionSeries,
    anemometers,
    loadcell_tension,
    rover_enu,
    sim_to_enu,
)
from datas.sim.integrator import (
    Model,
    create_time_scheme,
    rk4_stable_step,
    state_index,
    static_equilibrium,
)
from datas.sim.linear import LinearModel, linearize, rk4_stable_step_jacobian
from datas.sim.run import SegmentResult, simulate_segment
from datas.sim.stats import STAT_NAMES, SegmentStats, ensemble_stats, segment_stats

__all__ = [
    "AerostatParams",
    "TetherParams",
    "WindParams",
    "LateralForceParams",
    "Effects",
    "SimConfig",
    "Resolved",
    "resolve",
    "flight9",
    "EFFECT_IDS",
    "EFFECT_PARAMETERS",
    "SCHEMES",
    "simulate_segment",
    "SegmentResult",
    "segment_stats",
    "ensemble_stats",
    "SegmentStats",
    "STAT_NAMES",
    "rover_enu",
    "loadcell_tension",
    "anemometers",
    "sim_to_enu",
    "RoverSeries",
    "TensionSeries",
    "AnemometerSeries",
    "Model",
    "state_index",
    "static_equilibrium",
    "rk4_stable_step",
    "create_time_scheme",
    "linearize",
    "LinearModel",
    "rk4_stable_step_jacobian",
]
