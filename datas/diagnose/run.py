"""`datas diagnose` and `datas validate FLIGHT.mcap`: the simulator against a recording.

:func:`validate_flight` configures the baseline from the recording, runs an ensemble, and
compares every statistic of `datas analyze` (recorded value, ensemble mean and spread,
z-score). :func:`diagnose_flight` goes on to the diagnosis of :mod:`datas.diagnose.engine`
on the phase-free summaries; :func:`diagnose_paper` does it on the paper's Table 4.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from datas.diagnose.engine import DiagnosisResult, EngineConfig, run_diagnosis
from datas.diagnose.paper import load_paper_case
from datas.diagnose.simsource import (
    RECORD_PERIOD_FACTOR,
    Nuisance,
    SimSummarySource,
    configure_from_recording,
    member_flight,
)
from datas.diagnose.summaries import SummaryConfig, direction_offsets_test, flight_summaries
from datas.errors import ConfigError
from datas.flight import Flight, read_flight
from datas.postproc import analyze
from datas.postproc.analysis import analyze_flight
from datas.sim.config import SimConfig, WindParams
from datas.sim.output import FlightSpec

__all__ = [
    "DiagnoseOptions",
    "diagnose_flight",
    "diagnose_paper",
    "validate_flight",
    "ValidationRow",
]

Progress = Callable[[str, float], None]

#: The analysis statistics `datas validate` compares, per segment.
VALIDATED = (
    "x_m",
    "y_m",
    "z_m",
    "sigma_x_m",
    "sigma_y_m",
    "sigma_z_m",
    "tether_angle_rad",
    "cd",
    "cd_corrected",
    "a_star",
    "transverse_peak_hz",
    "tension_mean_n",
    "tension_sigma_n",
    "axial_peak_hz",
)


@dataclass(frozen=True)
class DiagnoseOptions:
    """How big the ensembles are and where they run."""

    seeds: int = 12
    signature_seeds: int = 6
    workers: int = 2
    quick: bool = False
    #: where the members run: None (local processes, or $DATAS_DASK_SCHEDULER),
    #: "tcp://HOST:PORT" (a Dask scheduler) or "local:N" (see datas.ensemble)
    cluster: str | None = None

    def __post_init__(self) -> None:
        if self.seeds < 3:
            raise ConfigError(f"--seeds = {self.seeds}; at least 3 are needed for a spread")
        if self.workers < 1:
            raise ConfigError(f"--workers = {self.workers}; expected >= 1")

    def engine(self) -> EngineConfig:
        if self.quick:
            return EngineConfig(
                seeds=min(self.seeds, 6),
                signature_seeds=3,
                max_candidates_fitted=2,
                refine_iterations=1,
                refine_beyond=0,
                null_extra=4,
            )
        return EngineConfig(seeds=self.seeds, signature_seeds=min(self.signature_seeds, self.seeds))


def _member_progress(
    progress: Progress | None,
) -> tuple[Progress | None, Callable[[], None] | None]:
    """The engine's phase messages, and a tick per simulated member that says how many
    are done (a phase may run dozens of members)."""
    if progress is None:
        return None, None
    state = {"msg": "", "frac": 0.0, "members": 0}

    def say(msg: str, frac: float) -> None:
        state["msg"], state["frac"] = msg, frac
        progress(msg, frac)

    def tick() -> None:
        state["members"] += 1
        progress(f"{state['msg']} ({state['members']} simulated flights)", state["frac"])

    return say, tick


def _recorded_summaries(recording: Path | Flight) -> pd.Series:
    flight = recording if isinstance(recording, Flight) else read_flight(recording)
    s = flight_summaries(flight, SummaryConfig())
    return pd.Series(s["value"].to_numpy(), index=s["key"].to_numpy())


def _exact_tests(flight: Flight) -> dict[str, float]:
    """The p-values of the tests of the recording alone, by the effect each speaks for."""
    t = direction_offsets_test(flight)
    return {} if t is None else {"wind_direction_meander": t.p}


def diagnose_flight(
    path: str | os.PathLike[str],
    options: DiagnoseOptions | None = None,
    progress: Progress | None = None,
) -> tuple[DiagnosisResult, dict[str, Any]]:
    """Diagnose the flight file at ``path``; returns the result and its context."""
    opt = options or DiagnoseOptions()
    t0 = time.perf_counter()
    p = Path(path)
    a = analyze(p)
    cfg, spec, nuisance = configure_from_recording(a)
    flight = read_flight(p)
    recorded = _recorded_summaries(flight)
    say, tick = _member_progress(progress)
    with SimSummarySource(
        cfg, spec, nuisance, workers=opt.workers, cluster=opt.cluster, on_member=tick
    ) as source:
        res = run_diagnosis(
            recorded,
            source,
            opt.engine(),
            say,
            baselines={"wind_shear": cfg.wind.m},
            exact=_exact_tests(flight),
        )
    context = {
        "flight": str(p),
        "conditions": {
            "U_ref": cfg.wind.U_ref,
            "I": cfg.wind.I,
            "m": cfg.wind.m,
            "direction_deg": cfg.wind.direction_deg,
        },
        "segments": [
            {"tether_length_m": L, "duration_s": d}
            for L, d in zip(spec.lengths_m, spec.durations(), strict=True)
        ],
        "nuisance": asdict(nuisance),
        "seeds": opt.engine().seeds,
        "failed_members": list(source.failed),
        "wall_time_s": time.perf_counter() - t0,
    }
    return res, context


class _PaperSource(SimSummarySource):
    """Summaries restricted to Table 4's moments."""

    def __init__(self, keys: list[str], *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.keys = keys

    def summaries_many(self, requests):  # type: ignore[override]
        return [[s.reindex(self.keys) for s in ens] for ens in super().summaries_many(requests)]


def diagnose_paper(
    options: DiagnoseOptions | None = None,
    progress: Progress | None = None,
    sigma_z_45_as_printed: bool = False,
) -> tuple[DiagnosisResult, dict[str, Any]]:
    """Diagnose the paper's Flight 9 from its Table 4 moments."""
    opt = options or DiagnoseOptions()
    t0 = time.perf_counter()
    case = load_paper_case(sigma_z_45_as_printed=sigma_z_45_as_printed)
    c = case.conditions
    cfg = SimConfig(
        wind=WindParams(
            U_ref=c["U_ref"],
            I=c["I"],
            m=c["m"],
            direction_deg=c["direction_deg"],
            period_factor=RECORD_PERIOD_FACTOR,  # a real flight's wind, as a recording's
        )
    )
    spec = FlightSpec(lengths_m=case.lengths_m, segment_s=case.duration_s, truth_rate_hz=0.0)
    # the paper's flight was about 30 minutes: its conditions carry that sampling error
    nuisance = Nuisance.for_duration(1800.0)
    keys = list(case.recorded.index)
    say, tick = _member_progress(progress)
    with _PaperSource(
        keys, cfg, spec, nuisance, workers=opt.workers, cluster=opt.cluster, on_member=tick
    ) as source:
        res = run_diagnosis(
            case.recorded,
            source,
            replace(opt.engine(), min_flagged=2),
            say,
            baselines={"wind_shear": cfg.wind.m},
        )
    context = {
        "flight": "paper: Flight 9, Table 4 (experiment)",
        "conditions": c,
        "notes": list(case.notes),
        "failed_members": list(source.failed),
        "wall_time_s": time.perf_counter() - t0,
        "caveat": "a table of 24 moments constrains the effects far less than a recording: "
        "several effects move the same moments, so the ranking's runners-up and the "
        "confounded pairs matter as much as the choice",
    }
    return res, context


@dataclass(frozen=True)
class ValidationRow:
    segment_m: float
    statistic: str
    recorded: float | None
    mean: float | None
    sd: float | None
    z: float | None


def _member_analysis(
    cfg: SimConfig, spec: FlightSpec, seed: int, nuisance: Nuisance | None
) -> dict[tuple[float, str], float]:
    a = analyze_flight(member_flight(cfg, spec, {}, seed, nuisance))
    out = {}
    for s in a.segments:
        d = s.to_json()
        for k in VALIDATED:
            v = d.get(k)
            if v is not None:
                out[(s.tether_length_m, k)] = float(v)
    return out


def validate_flight(
    path: str | os.PathLike[str],
    seeds: int = 8,
    workers: int = 2,
    progress: Progress | None = None,
    cluster: str | None = None,
) -> tuple[list[ValidationRow], dict[str, Any]]:
    """Every `datas analyze` statistic of the recording against a baseline ensemble.

    The members run on :func:`datas.ensemble.make_executor` (``workers`` local processes,
    or the Dask cluster ``cluster``).
    """
    from datas.ensemble import make_executor, resolve_cluster

    p = Path(path)
    a = analyze(p)
    cfg, spec, nuisance = configure_from_recording(a)
    say = progress or (lambda m, f: None)
    results = []
    if workers > 1 or resolve_cluster(cluster) is not None:
        with make_executor(workers, cluster) as ex:
            futs = [
                ex.submit(_member_analysis, cfg, spec, 2000 + i, nuisance) for i in range(seeds)
            ]
            for i, f in enumerate(futs):
                results.append(f.result())
                say(f"member {i + 1}/{seeds}", (i + 1) / seeds)
    else:
        for i in range(seeds):
            results.append(_member_analysis(cfg, spec, 2000 + i, nuisance))
            say(f"member {i + 1}/{seeds}", (i + 1) / seeds)
    rows = []
    for s in a.segments:
        d = s.to_json()
        for k in VALIDATED:
            vals = np.array(
                [r[(s.tether_length_m, k)] for r in results if (s.tether_length_m, k) in r]
            )
            rec = d.get(k)
            if len(vals) < 2:
                rows.append(ValidationRow(s.tether_length_m, k, rec, None, None, None))
                continue
            mu, sd = float(np.mean(vals)), float(np.std(vals, ddof=1))
            z = (
                None
                if rec is None or sd == 0
                else (float(rec) - mu) / (sd * np.sqrt(1 + 1 / len(vals)))
            )
            rows.append(ValidationRow(s.tether_length_m, k, rec, mu, sd, z))
    context = {
        "conditions": {
            "U_ref": cfg.wind.U_ref,
            "I": cfg.wind.I,
            "m": cfg.wind.m,
            "direction_deg": cfg.wind.direction_deg,
        },
        "seeds": seeds,
        "nuisance": asdict(nuisance),
    }
    return rows, context
