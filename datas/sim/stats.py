"""Segment statistics in the convention of the paper's tables and the baseline page.

x points INTO the wind (the simulation's x is downwind, so x = -x_sim: an aerostat blown
downwind has negative x), y transverse (right-handed with z up, y = -y_sim), z up; positions
of the CG relative to the winch; theta is the mean over samples of the angle of the
winch-to-CG line from the vertical, ``atan2(sqrt(x^2 + y^2), z)``; T is the tension of the
top element (n). The first ``t_drop_s`` (120 s) are dropped; standard deviations are
population ones (ddof = 0) over the samples kept.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from datas.errors import SimulationError
from datas.sim.run import SegmentResult

__all__ = ["SegmentStats", "STAT_NAMES", "segment_stats", "ensemble_stats"]

#: The statistics of the page's Flight 9 table, in its order.
STAT_NAMES: tuple[str, ...] = ("x", "z", "sigma_x", "sigma_y", "sigma_z", "theta", "T", "sigma_T")


@dataclass(frozen=True)
class SegmentStats:
    """Statistics of one segment (paper's convention; m, rad, N).

    Attributes
    ----------
    L : float
        Tether length (m).
    x, y, z : float
        Mean CG position relative to the winch (m), x into the wind.
    sigma_x, sigma_y, sigma_z : float
        Standard deviations of the CG position (m).
    theta : float
        Mean angle of the winch-to-CG line from the vertical (rad).
    T, sigma_T : float
        Mean and standard deviation of the top element's tension (N).
    A_star : float
        Normalised lateral amplitude sqrt(2) sigma_y / D (eq. 4).
    n_samples : int
        Samples used.
    """

    L: float
    x: float
    y: float
    z: float
    sigma_x: float
    sigma_y: float
    sigma_z: float
    theta: float
    T: float
    sigma_T: float
    A_star: float
    n_samples: int

    def as_dict(self) -> dict[str, float]:
        """The fields as a dict."""
        return asdict(self)


def segment_stats(result: SegmentResult, t_drop_s: float = 120.0) -> SegmentStats:
    """Statistics of a simulated segment after dropping its first ``t_drop_s`` seconds.

    Parameters
    ----------
    result : SegmentResult
    t_drop_s : float
        Start dropped (s); 120 s on the baseline page.

    Returns
    -------
    SegmentStats
    """
    keep = result.t_s >= t_drop_s - 1e-9
    if np.count_nonzero(keep) < 2:
        raise SimulationError(
            f"segment of {result.duration_s} s has fewer than 2 samples after t_drop_s = "
            f"{t_drop_s} s"
        )
    cg = result.cg_m[keep]
    x = -cg[:, 0]  # into the wind
    y = -cg[:, 1]  # right-handed with z up
    z = cg[:, 2]
    T = result.tension_top_n[keep]
    theta = np.arctan2(np.hypot(x, y), z)
    D = result.config.aerostat.D
    return SegmentStats(
        L=result.L,
        x=float(np.mean(x)),
        y=float(np.mean(y)),
        z=float(np.mean(z)),
        sigma_x=float(np.std(x)),
        sigma_y=float(np.std(y)),
        sigma_z=float(np.std(z)),
        theta=float(np.mean(theta)),
        T=float(np.mean(T)),
        sigma_T=float(np.std(T)),
        A_star=float(np.sqrt(2.0) * np.std(y) / D),
        n_samples=int(x.size),
    )


def ensemble_stats(stats: Sequence[SegmentStats]) -> dict[str, tuple[float, float]]:
    """Mean and standard deviation (ddof = 1) across an ensemble, per statistic.

    Returns
    -------
    dict
        ``{name: (mean, std)}`` for every name of :data:`STAT_NAMES` plus ``y`` and ``A_star``.
    """
    if len(stats) < 2:
        raise SimulationError(f"an ensemble needs at least 2 segments, got {len(stats)}")
    out = {}
    for name in (*STAT_NAMES, "y", "A_star"):
        v = np.array([getattr(s, name) for s in stats])
        out[name] = (float(np.mean(v)), float(np.std(v, ddof=1)))
    return out
