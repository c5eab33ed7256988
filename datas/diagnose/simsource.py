"""Ensembles of simulated flights configured from a recording, as the diagnosis needs them.

:func:`configure_from_recording` reads what a validation must take from the recorded
flight (wind statistics and profile from its anemometers, tether lengths and durations
from its segments, the aerostat from its metadata) and returns the baseline
configuration, the flight's shape and the sampling uncertainty of the configured
conditions. :class:`SimSummarySource` simulates flights under effect settings (common
random numbers: the seed fixes the turbulence and the nuisance draws), writes each as a
flight file, and reads back the same summary statistics as from the recording.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from contextlib import ExitStack
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from datas.diagnose.summaries import SummaryConfig, flight_summaries
from datas.errors import FlightFormatError
from datas.flight import Flight, read_flight
from datas.postproc.analysis import FlightAnalysis
from datas.sim.config import AerostatParams, Effects, SimConfig, WindParams
from datas.sim.effect_names import effects_from_page_params
from datas.sim.output import FlightSpec, flight_in_memory, simulate_flight

__all__ = [
    "Nuisance",
    "intensity_estimate_ratio",
    "configure_from_recording",
    "effects_from_settings",
    "SimSummarySource",
    "simulate_summaries",
    "member_flight",
]


def effects_from_settings(settings: dict[str, dict[str, float]]) -> Effects:
    """Effects from ``{effect id: {page parameter: value}}`` (the page's names and units)."""
    return effects_from_page_params(settings)


@dataclass(frozen=True)
class Nuisance:
    """Standard deviations of the configured conditions' sampling errors.

    The conditions a validation configures from a recording are estimates (diagnosis-notes.md:
    over 30 minutes m scatters by about +-0.03 and U10 by about 3 %). Measured under the
    baseline page (24 simulated Flight 9 flights of three segments each, 120 s spin-up):

    ==============  =========  =======  =======
    recorded        sd U10     sd m     sd I
    ==============  =========  =======  =======
    3 x 3 min       2.95 %     0.027    6.2 %
    3 x 5 min       2.25 %     0.021    4.4 %
    3 x 10 min      1.30 %     0.013    3.3 %
    ==============  =========  =======  =======

    (the notes' +-0.03 is about two of these sd). :meth:`for_duration` interpolates them as
    powers of the recorded duration and widens them by ``margin`` (25 %), for flights made by
    other implementations of the page. Each ensemble member draws its conditions from these
    (the same draw for the same seed).
    """

    U_ref_rel: float
    m: float
    I_rel: float

    @classmethod
    def for_duration(cls, seconds: float, margin: float = 1.25) -> Nuisance:
        r = 1800.0 / max(seconds, 60.0)
        return cls(
            U_ref_rel=margin * 0.013 * r**0.68,
            m=margin * 0.0127 * r**0.62,
            I_rel=margin * 0.033 * r**0.52,
        )


def intensity_estimate_ratio(seconds: float) -> float:
    """Mean of the measured over the true intensity for ``seconds`` of recorded segments.

    The flight's intensity (the 10 m anemometer's sd over its mean) reads low on short
    records, which lack the spectrum's lowest band: measured under the baseline page (as for
    :class:`Nuisance`), 0.930 for 3 x 3 min, 0.951 for 3 x 5 min, 0.964 for 3 x 10 min,
    i.e. 1 - 0.036 (1800 s / T)^0.55. The configured intensity is the measured one over
    this ratio, so that the ensemble is as turbulent as the flight was.
    """
    return 1.0 - 0.036 * (1800.0 / max(seconds, 60.0)) ** 0.55


def configure_from_recording(a: FlightAnalysis) -> tuple[SimConfig, FlightSpec, Nuisance]:
    """The baseline configuration and flight shape a recording implies."""
    if a.wind is None:
        raise FlightFormatError(
            f"{a.path}: no anemometer data: the simulation cannot be configured from it"
        )
    if not a.segments:
        raise FlightFormatError(f"{a.path}: no segment of constant tether length to simulate")
    m = a.wind.shear_exponent if a.wind.shear_exponent is not None else 0.11
    recorded_s = float(sum(s.duration_s for s in a.segments))
    wind = WindParams(
        U_ref=a.wind.u10_mps,
        I=a.wind.intensity / intensity_estimate_ratio(recorded_s),
        m=max(m, 0.0),
        direction_deg=a.wind.direction_deg if a.wind.direction_deg is not None else 0.0,
    )
    flight = read_flight(a.path, topics=["/events"])
    aero = flight.aerostat
    aerostat = AerostatParams()
    if aero is not None:
        aerostat = replace(
            aerostat,
            D=aero.diameter_m,
            V=aero.volume_m3,
            F_L=aero.net_lift_n,
            r_Tz=aero.extra.get("confluence_from_cg_m", aerostat.r_Tz),
            r_Bz=aero.extra.get("buoyancy_and_pressure_centre_from_cg_m", aerostat.r_Bz),
        )
    site = flight.site
    if site is not None:
        aerostat = replace(aerostat, r_Az=site.antenna_to_cg_m)
    cfg = SimConfig(aerostat=aerostat, wind=wind)
    lengths = tuple(s.tether_length_m for s in a.segments)
    durations = tuple(round(s.duration_s, 1) for s in a.segments)
    spec = FlightSpec(
        lengths_m=lengths, segment_s=durations, name="ensemble member", truth_rate_hz=0.0
    )
    total = float(sum(durations))
    return cfg, spec, Nuisance.for_duration(total)


def _member_config(cfg: SimConfig, nuisance: Nuisance | None, seed: int) -> SimConfig:
    """The member's conditions: the configured ones plus its nuisance draw (fixed by seed)."""
    if nuisance is None:
        return cfg
    g = np.random.default_rng(np.random.SeedSequence([seed, 424242]))
    dU, dm, dI = g.standard_normal(3)
    w = cfg.wind
    wind = replace(
        w,
        U_ref=max(w.U_ref * (1 + nuisance.U_ref_rel * dU), 0.1),
        m=max(w.m + nuisance.m * dm, 0.0),
        I=max(w.I * (1 + nuisance.I_rel * dI), 0.0),
    )
    return replace(cfg, wind=wind)


def member_flight(
    cfg: SimConfig,
    spec: FlightSpec,
    settings: dict[str, dict[str, float]],
    seed: int,
    nuisance: Nuisance | None,
) -> Flight:
    """One ensemble member as a recording: simulated, and as its flight file would read.

    The member is built in memory exactly as :func:`~datas.flight.read_flight` would read
    it from its file (:func:`~datas.sim.output.flight_in_memory`), so that its path through
    the analysis is that of a recorded flight, without writing and reading the file (15 % of
    a member's time). ``wind_shear``'s exponent is relative to the member's configured one.
    """
    member = _member_config(cfg, nuisance, seed)
    eff = effects_from_settings(settings)
    if eff.wind_shear_m is not None:
        eff = replace(eff, wind_shear_m=max(eff.wind_shear_m + member.wind.m - cfg.wind.m, 0.0))
    flight = simulate_flight(replace(member, effects=eff), spec, seed)
    return flight_in_memory(flight, truth=False, name=f"<ensemble member, seed {seed}>")


def simulate_summaries(
    cfg: SimConfig,
    spec: FlightSpec,
    settings: dict[str, dict[str, float]],
    seed: int,
    nuisance: Nuisance | None,
    summary_cfg: SummaryConfig,
) -> pd.Series:
    """One ensemble member's summary statistics (key -> value)."""
    s = flight_summaries(member_flight(cfg, spec, settings, seed, nuisance), summary_cfg)
    return pd.Series(s["value"].to_numpy(), index=s["key"].to_numpy())


class SimSummarySource:
    """A :class:`datas.diagnose.engine.SummarySource` backed by the simulator.

    ``executor`` runs the members; without one, :func:`datas.ensemble.make_executor`
    makes one from ``workers`` and ``cluster`` (a process pool ``workers`` wide by default,
    a Dask cluster for ``cluster``) and closes it with the source. The results do not
    depend on which runs them.
    """

    def __init__(
        self,
        cfg: SimConfig,
        spec: FlightSpec,
        nuisance: Nuisance | None,
        summary_cfg: SummaryConfig | None = None,
        workers: int = 2,
        executor: Executor | None = None,
        on_member: Callable[[], None] | None = None,
        cluster: str | None = None,
    ) -> None:
        from datas.ensemble import make_executor, resolve_cluster

        self.cfg, self.spec, self.nuisance = cfg, spec, nuisance
        self.summary_cfg = summary_cfg or SummaryConfig()
        self._stack = ExitStack()
        if executor is None and (workers > 1 or resolve_cluster(cluster) is not None):
            executor = self._stack.enter_context(make_executor(workers, cluster))
        self.executor = executor
        self.on_member = on_member
        self.members = 0

    def close(self) -> None:
        self._stack.close()

    def __enter__(self) -> SimSummarySource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def summaries(
        self, settings: dict[str, dict[str, float]], seeds: Sequence[int]
    ) -> list[pd.Series]:
        """One Series of summaries per seed, at ``settings``."""
        return self.summaries_many([(settings, seeds)])[0]

    def summaries_many(
        self, requests: Sequence[tuple[dict[str, dict[str, float]], Sequence[int]]]
    ) -> list[list[pd.Series]]:
        """:meth:`summaries` of several settings, all members submitted at once (so that
        the workers stay busy across settings that have fewer members than workers)."""
        args = [
            (self.cfg, self.spec, settings, s, self.nuisance, self.summary_cfg)
            for settings, seeds in requests
            for s in seeds
        ]
        flat: list[pd.Series] = []
        if self.executor is None:
            for a in args:
                flat.append(simulate_summaries(*a))
                self._tick()
        else:
            futures = [self.executor.submit(simulate_summaries, *a) for a in args]
            for f in futures:
                flat.append(f.result())
                self._tick()
        out, i = [], 0
        for _, seeds in requests:
            out.append(flat[i : i + len(seeds)])
            i += len(seeds)
        return out

    def _tick(self) -> None:
        self.members += 1
        if self.on_member is not None:
            self.on_member()

    @staticmethod
    def segment_of(key: str) -> float:
        return float(key.split("/", 1)[0].removesuffix("m"))
