"""A simulated flight: segments simulated in turn and written as a flight file to the contract.

:func:`simulate_flight` runs one segment per tether length (each from its static
equilibrium, the first ``spinup_s`` dropped as the baseline page says) and
:func:`write_flight` turns them into the same topics an acquired flight has
(``/dgps/rover_enu``, ``/loadcell/tension``, ``/wind/<h>m/*``, ``/events``, the metadata
records), plus ``/sim/truth/aerostat``. Every analysis then reads a simulated flight as it
reads a recorded one.
"""

from __future__ import annotations

import datetime as dt
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from datas.flight import AerostatInfo, Flight, FlightInfo, FlightWriter, Site, TimeInfo
from datas.flight.memory import FlightBuilder
from datas.gpstime import leap_seconds_at_gpst, utc_datetime_to_gpst_ns
from datas.sim.config import SimConfig
from datas.sim.instruments import anemometers, loadcell_tension, rover_enu, sim_to_enu
from datas.sim.run import SegmentResult, simulate_segment

__all__ = [
    "FlightSpec",
    "SimulatedFlight",
    "simulate_flight",
    "write_flight",
    "flight_in_memory",
    "DEFAULT_SITE",
]

LBF_N = 4.4482216152605  # the SY016 reports pounds-force
#: A plausible site for simulated flights (a field near Montreal), winch beside the base.
DEFAULT_SITE = Site(
    base_lat_deg=45.4290,
    base_lon_deg=-73.9390,
    base_height_m=30.0,
    winch_east_m=2.0,
    winch_north_m=-1.5,
    winch_up_m=-1.0,
    antenna_to_cg_m=-1.23,
    tower_east_m=-25.0,
    tower_north_m=10.0,
)


@dataclass(frozen=True)
class FlightSpec:
    """The shape of a simulated flight: segments, their lengths and durations, the clock.

    ``segment_s`` is the recorded part of each segment, after ``spinup_s`` of settling from
    the static equilibrium; ``gap_s`` of winch motion (not simulated) separates segments.
    """

    lengths_m: tuple[float, ...] = (15.0, 30.0, 45.0)
    segment_s: float | tuple[float, ...] = 600.0
    spinup_s: float = 120.0
    gap_s: float = 30.0
    start_utc: dt.datetime = dt.datetime(2004, 11, 4, 15, 0, 0, tzinfo=dt.UTC)
    name: str = "simulated flight"
    site: Site = DEFAULT_SITE
    truth_rate_hz: float = 2.0

    def durations(self) -> tuple[float, ...]:
        if isinstance(self.segment_s, tuple):
            if len(self.segment_s) != len(self.lengths_m):
                raise ValueError("segment_s must give one duration per tether length")
            return self.segment_s
        return tuple(float(self.segment_s) for _ in self.lengths_m)


@dataclass
class SimulatedFlight:
    """The segments of a simulated flight and where they sit in time (s from the start)."""

    config: SimConfig
    spec: FlightSpec
    seed: int
    segments: list[SegmentResult] = field(default_factory=list)
    starts_s: list[float] = field(default_factory=list)  # start of each simulated segment


def segment_seed(seed: int, index: int) -> int:
    """The seed of segment ``index`` of flight ``seed`` (independent turbulence per segment)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def simulate_flight(
    config: SimConfig,
    spec: FlightSpec,
    seed: int,
    progress: Callable[[float, float], None] | None = None,
    record_nodes: bool = False,
) -> SimulatedFlight:
    """Simulate every segment of ``spec`` under ``config`` (one realisation, ``seed``)."""
    out = SimulatedFlight(config, spec, seed)
    durations = spec.durations()
    total = sum(d + spec.spinup_s for d in durations)
    done = 0.0
    t0 = 0.0
    for i, (L, dur) in enumerate(zip(spec.lengths_m, durations, strict=True)):
        sim_s = spec.spinup_s + dur

        def seg_progress(t: float, _T: float, base: float = done) -> None:
            if progress is not None:
                progress(base + t, total)

        res = simulate_segment(
            config,
            L,
            sim_s,
            segment_seed(seed, i),
            t0_s=t0,
            flight_seed=seed,
            record_nodes=record_nodes,
            progress=seg_progress,
        )
        out.segments.append(res)
        out.starts_s.append(t0)
        done += sim_s
        t0 += sim_s + spec.gap_s
    if progress is not None:
        progress(total, total)
    return out


def _aerostat_info(config: SimConfig) -> AerostatInfo:
    a, w = config.aerostat, config.wind
    F_B = w.rho * a.V * w.g
    return AerostatInfo(
        diameter_m=a.D,
        volume_m3=a.V,
        net_lift_n=a.F_L,
        free_lift_n=172.7,
        mass_kg=(F_B - a.F_L) / w.g,
        extra={
            "air_density_kg_m3": w.rho,
            "drag_coefficient": a.C_D,
            "ixx_kg_m2": a.Ixx,
            "iyy_kg_m2": a.Ixx,
            "izz_kg_m2": a.Izz,
            "confluence_from_cg_m": a.r_Tz,
            "buoyancy_and_pressure_centre_from_cg_m": a.r_Bz,
            "cg_from_bottom_m": -a.r_Az,
        },
    )


def write_flight(
    path: str | os.PathLike[str],
    flight: SimulatedFlight,
    notes: str = "",
    truth: bool = True,
) -> Path:
    """Write ``flight`` as a flight file to the contract of flight-format.md."""
    p = Path(path)
    with FlightWriter(p, **_records(flight, notes), chunk_size=512 * 1024) as w:
        _write_messages(w, flight, truth)
    return p


def flight_in_memory(
    flight: SimulatedFlight, notes: str = "", truth: bool = True, name: str = "<simulated>"
) -> Flight:
    """``flight`` as :func:`~datas.flight.read_flight` would read the file
    :func:`write_flight` writes, without the file (:class:`~datas.flight.memory.FlightBuilder`)."""
    with FlightBuilder(name, **_records(flight, notes)) as b:
        _write_messages(b, flight, truth)
    return b.flight()


def _records(flight: SimulatedFlight, notes: str) -> dict[str, Any]:
    """The metadata records of a simulated flight's file."""
    spec = flight.spec
    gpst0 = utc_datetime_to_gpst_ns(spec.start_utc)
    return {
        "flight": FlightInfo(spec.name, spec.start_utc.date().isoformat(), "simulated", notes),
        "site": spec.site,
        "aerostat": _aerostat_info(flight.config),
        "time_info": TimeInfo(leap_seconds_at_gpst(gpst0), "simulated: exact GPST"),
    }


def _write_messages(w: FlightWriter | FlightBuilder, flight: SimulatedFlight, truth: bool) -> None:
    """Every message of ``flight``, to a writer (or a builder)."""
    spec, cfg = flight.spec, flight.config
    site = spec.site
    gpst0 = utc_datetime_to_gpst_ns(spec.start_utc)
    rng = np.random.default_rng(np.random.SeedSequence([flight.seed, 7_777]))
    winch = (site.winch_east_m, site.winch_north_m, site.winch_up_m)
    direction = cfg.wind.direction_deg
    for res, t_start in zip(flight.segments, flight.starts_s, strict=True):
        keep_from = spec.spinup_s

        def ns(t_rel: np.ndarray, _t0: float = t_start) -> np.ndarray:
            return gpst0 + np.round((_t0 + t_rel) * 1e9).astype(np.int64)

        w.write(
            "/events",
            "datas.Event",
            {"kind": "tether_length", "value": res.L, "text": ""},
            gpst_ns=int(ns(np.array([keep_from]))[0]),
        )
        rover = rover_enu(res, rng, winch_enu_m=winch)
        k = rover.t_s >= keep_from
        n = int(k.sum())
        w.write_columns(
            "/dgps/rover_enu",
            "datas.Baseline",
            ns(rover.t_s[k]),
            {
                "east_m": rover.east_m[k],
                "north_m": rover.north_m[k],
                "up_m": rover.up_m[k],
                "sigma_east_m": np.full(n, rover.sigma_m),
                "sigma_north_m": np.full(n, rover.sigma_m),
                "sigma_up_m": np.full(n, rover.sigma_m),
            },
            constants={"quality": rover.quality},
        )
        ten = loadcell_tension(res, rng)
        k = ten.t_s >= keep_from
        raw = [f"{x / LBF_N:+08.2f} lbf" for x in ten.tension_n[k]]
        w.write_columns(
            "/loadcell/tension",
            "datas.Tension",
            ns(ten.t_s[k]),
            {"tension_n": ten.tension_n[k], "raw": np.array(raw, dtype=object)},
        )
        for a in anemometers(res):
            ks = a.t_speed_s > keep_from
            kd = a.t_direction_s > keep_from
            h = float(a.height_m)
            w.write_columns(
                f"/wind/{h:g}m/speed",
                "datas.WindSpeed",
                ns(a.t_speed_s[ks]),
                {"speed_mps": np.maximum(a.speed_mps[ks], 0.0)},
                constants={"height_m": h},
            )
            w.write_columns(
                f"/wind/{h:g}m/direction",
                "datas.WindDirection",
                ns(a.t_direction_s[kd]),
                {"direction_deg": a.direction_deg[kd]},
                constants={"height_m": h},
            )
        if truth:
            step = max(1, int(round(cfg.output_rate_hz / spec.truth_rate_hz)))
            sel = np.flatnonzero(res.t_s >= keep_from)[::step]
            cg = sim_to_enu(res.cg_m[sel], direction)
            wind = sim_to_enu(res.wind_aerostat_mps[sel], direction)
            nodes = None
            if res.node_positions_m is not None:
                nodes = sim_to_enu(res.node_positions_m[sel], direction)
            for j, i in enumerate(sel):
                payload = {
                    "cg_m": cg[j].tolist(),
                    "euler_rad": res.euler_rad[i].tolist(),
                    "wind_mps": wind[j].tolist(),
                    "tension_n": float(res.tension_top_n[i]),
                }
                if nodes is not None:
                    payload["nodes_m"] = nodes[j].tolist()
                w.write(
                    "/sim/truth/aerostat",
                    "datas.SimTruth",
                    payload,
                    gpst_ns=int(ns(np.array([res.t_s[i]]))[0]),
                )
        end = t_start + res.duration_s
        w.write(
            "/events",
            "datas.Event",
            {"kind": "winch", "value": None, "text": "out"},
            gpst_ns=int(gpst0 + round(end * 1e9)),
        )


def flight_duration_s(spec: FlightSpec) -> float:
    """Simulated seconds of a flight (spin-ups included)."""
    return float(sum(d + spec.spinup_s for d in spec.durations()))
