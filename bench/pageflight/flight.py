"""A whole simulated flight: segments, anemometers, instruments, the MCAP file."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from bench.pageflight import dynamics as dyn
from bench.pageflight import params as prm
from bench.pageflight import wind as wnd
from bench.pageflight.mcapout import FlightFile
from bench.pageflight.segment import DROP, REC_DT, paper_stats, simulate_segment

GPS_EPOCH_POSIX = 315_964_800
LEAP_SECONDS = 18  # GPST - UTC since 2017

SITE = {
    "base_lat_deg": 45.3,
    "base_lon_deg": -75.9,
    "base_height_m": 61.7,
    "winch_east_m": 12.0,
    "winch_north_m": -5.0,
    "winch_up_m": -1.5,
    "antenna_to_cg_m": prm.R_ANT,
    "tower_east_m": -38.5,
    "tower_north_m": 21.0,
}

# stamp phases (s) within each instrument's period; latencies (ns) host arrival after stamp
DGPS_RATE, DGPS_LAT = 10.0, 42_000_000
TENSION_PHASE, TENSION_LAT = 0.137, 11_000_000
WIND_PHASE, WIND_LAT = 0.05, 6_000_000


def _rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, *key]))


def _sim_to_enu(direction_from_deg: float) -> np.ndarray:
    """Rows: ENU components of the simulation's x (downwind), y, z."""
    th = math.radians(direction_from_deg)
    return np.array(
        [[-math.sin(th), -math.cos(th), 0.0], [math.cos(th), -math.sin(th), 0.0], [0, 0, 1.0]]
    )


def write_page_flight(
    path: str | Path,
    lengths: tuple[float, ...] = (15.0, 30.0, 45.0),
    minutes: float = 5.0,
    U_ref: float = 4.55,
    I: float = 0.22,
    m: float = 0.11,
    seed: int = 0,
    effects: dict[str, dict[str, float]] | None = None,
    direction_from_deg: float = 247.3,
    gap_s: float = 75.0,
    start_utc: str = "2024-09-17T14:05:00Z",
    dt_factor: float = 0.6,
    truth: bool = False,
    speed_floor: bool = False,
) -> dict[str, Any]:
    """Simulate the page's baseline (plus ``effects``) and write a flight file.

    Returns a summary: per segment the truth statistics of the page's table, the step, the
    wall time; and the flight-time layout of the segments.

    ``speed_floor``: with ``True``, the cups do not turn backwards: U(h) + u'_h is floored
    at 0 before the interval average. The default is the page's literal U(h) + u'_h, which
    can average below 0 at 3 or 5 m in a 0.2 s interval, about once a flight (``datas``
    refused such a file until its WindSpeed schema allowed it).
    """
    eff = prm.Effects.parse(effects)
    D_seg = float(minutes) * 60.0
    start = datetime.fromisoformat(start_utc.replace("Z", "+00:00")).astimezone(UTC)
    t0_gpst_ns = (int(start.timestamp()) + LEAP_SECONDS - GPS_EPOCH_POSIX) * 10**9

    def gns(t_flight: float) -> int:
        return t0_gpst_ns + int(round(t_flight * 1e9))

    # segment layout on the flight time line (0 = first segment's first kept sample)
    starts = []
    t = 0.0
    for _ in lengths:
        starts.append(t)
        t = math.ceil(t + D_seg + gap_s)
    t_end = starts[-1] + D_seg
    wind_t0 = -30.0 + WIND_PHASE
    wind_t1 = t_end + 10.0

    # direction meander: one realisation for the whole flight, sampled at 0.1 s
    mdt = 0.1
    m_t0 = -DROP - 5.0
    meander_deg = None
    if eff.on("wind_direction_meander"):
        mp = eff.params["wind_direction_meander"]
        meander_deg = wnd.meander(_rng(seed, 3), mp["sigma_theta"], mp["tau"], wind_t1 - m_t0, mdt)

    def meander_at(tf: np.ndarray) -> np.ndarray:
        if meander_deg is None:
            return np.zeros_like(tf)
        return np.interp(tf, m_t0 + mdt * np.arange(meander_deg.size), meander_deg)

    ff = FlightFile(path, LEAP_SECONDS)
    rot = _sim_to_enu(direction_from_deg)
    winch = np.array([SITE["winch_east_m"], SITE["winch_north_m"], SITE["winch_up_m"]])
    pos_sigma = eff.get("position_noise", "sigma", prm.POSITION_SIGMA)
    offset = eff.get("tension_time_offset", "offset", 0.0)
    rng_pos = _rng(seed, 4)
    rng_ten = _rng(seed, 5)
    summary: dict[str, Any] = {"segments": [], "effects": eff.params, "seed": seed}

    for k, (L, s0) in enumerate(zip(lengths, starts, strict=True)):
        ph = eff.physics(float(L), U_ref, m, I)
        md = None
        if meander_deg is not None:
            n_md = int(math.ceil((DROP + D_seg + 3.0) / mdt)) + 2
            md = np.radians(meander_at(s0 - DROP + mdt * np.arange(n_md)))
        seg = simulate_segment(
            ph, D_seg, _rng(seed, 1, k), meander_rad=md, meander_dt=mdt, dt_factor=dt_factor
        )
        rec = seg.records
        # events
        ff.add(
            "/events",
            "datas.Event",
            gns(s0),
            {"kind": "tether_length", "value": float(L), "text": f"{L:g} m"},
        )
        if k + 1 < len(lengths):
            way = "out" if lengths[k + 1] > L else "in"
            ff.add(
                "/events",
                "datas.Event",
                gns(s0 + D_seg + 0.5),
                {"kind": "winch", "value": None, "text": way},
            )
            ff.add(
                "/events",
                "datas.Event",
                gns(starts[k + 1] - 1.5),
                {"kind": "winch", "value": None, "text": "stop"},
            )
        # DGPS: the antenna at 10 Hz on whole tenths of a GPST second
        nd = int(round(D_seg * DGPS_RATE))
        idx = np.rint((DROP + np.arange(nd) / DGPS_RATE) / REC_DT).astype(int)
        ant = rec[idx, dyn.R_ANT : dyn.R_ANT + 3] @ rot + winch
        ant = ant + pos_sigma * rng_pos.standard_normal(ant.shape)
        for i in range(nd):
            e, n_, u = ant[i]
            ff.add(
                "/dgps/rover_enu",
                "datas.Baseline",
                gns(s0 + i / DGPS_RATE),
                {
                    "east_m": round(float(e), 4),
                    "north_m": round(float(n_), 4),
                    "up_m": round(float(u), 4),
                    "sigma_east_m": prm.POSITION_SIGMA,
                    "sigma_north_m": prm.POSITION_SIGMA,
                    "sigma_up_m": prm.POSITION_SIGMA,
                    "quality": "simulated",
                },
                DGPS_LAT,
            )
        # load cell: 5 Hz on the host clock's phase; stamped t, taken at t - offset
        nt = int(math.floor((D_seg - TENSION_PHASE) / 0.2)) + 1
        ts = TENSION_PHASE + 0.2 * np.arange(nt)
        ten = np.interp(DROP + ts - offset, rec[:, dyn.R_T], rec[:, dyn.R_TTOP])
        ten = ten + prm.TENSION_SIGMA * rng_ten.standard_normal(nt)
        for i in range(nt):
            tn = float(ten[i])
            ff.add(
                "/loadcell/tension",
                "datas.Tension",
                gns(s0 + float(ts[i])),
                {"tension_n": round(tn, 3), "raw": f"{tn:+09.2f}N"},
                TENSION_LAT,
            )
        if truth:
            for i in range(0, nd):
                j = idx[i]
                cg = rec[j, dyn.R_CG : dyn.R_CG + 3]
                ff.add(
                    "/sim/truth/aerostat",
                    "datas.Event",
                    gns(s0 + i / DGPS_RATE),
                    {"kind": "cg_sim_xyz", "value": float(rec[j, dyn.R_TTOP]), "text": str(cg)},
                )
        st = paper_stats(seg, D_seg)
        summary["segments"].append(
            {
                "L": float(L),
                "start_s": s0,
                "dt": seg.dt,
                "stable_dt": seg.stable_dt,
                "z_a": seg.z_a,
                "wall_s": seg.wall_s,
                "sim_per_wall": (DROP + D_seg + 2.0) / seg.wall_s,
                "stats": st,
            }
        )

    # anemometers: continuous over the whole flight, one realisation per height
    span = wind_t1 - wind_t0
    tw = wind_t0 + wnd.DT_WIND * np.arange(int(math.ceil(span / wnd.DT_WIND)) + 2)
    sig = I * U_ref
    for ih, h in enumerate(prm.ANEMOMETER_HEIGHTS):
        Uh = U_ref * (h / 10.0) ** m
        Lu = prm.l_u(h)
        r = _rng(seed, 2, ih)
        u = Uh + wnd.synthesize(r, "u", sig, Lu, Uh, span)[: tw.size]
        v = wnd.synthesize(r, "v", 0.78 * sig, 0.5 * Lu, Uh, span)[: tw.size]
        # my y is z x (downwind): +v' turns the wind counter-clockwise, the FROM bearing down
        dev = -np.degrees(np.arctan2(v, u)) + meander_at(tw)
        name = f"{h:g}"
        nb = 8  # samples in 0.2 s
        nblk = (tw.size - 1) // nb
        uu = np.maximum(u, 0.0) if speed_floor else u
        sp = uu[1 : 1 + nb * nblk].reshape(nblk, nb).mean(axis=1)
        tsp = tw[nb * np.arange(1, nblk + 1)]
        for i in range(nblk):
            ff.add(
                f"/wind/{name}m/speed",
                "datas.WindSpeed",
                gns(float(tsp[i])),
                {"speed_mps": round(float(sp[i]), 3), "height_m": float(h)},
                WIND_LAT,
            )
        nb = 80  # samples in 2 s
        nblk = (tw.size - 1) // nb
        # circular mean of the bearings (the arithmetic mean while they stay within a few
        # tens of degrees; no jump when U + u' < 0 turns one through 180)
        blk = np.radians(dev[1 : 1 + nb * nblk]).reshape(nblk, nb)
        dd = np.degrees(np.arctan2(np.sin(blk).mean(axis=1), np.cos(blk).mean(axis=1)))
        tdd = tw[nb * np.arange(1, nblk + 1)]
        for i in range(nblk):
            ff.add(
                f"/wind/{name}m/direction",
                "datas.WindDirection",
                gns(float(tdd[i])),
                {
                    "direction_deg": round(float((direction_from_deg + dd[i]) % 360.0), 2),
                    "height_m": float(h),
                },
                WIND_LAT,
            )

    ff.metadata(
        "datas.flight",
        {
            "name": Path(path).stem,
            "date": start.date().isoformat(),
            "source": "simulated",
            "notes": "written by bench.pageflight, an independent implementation of "
            "docs/baseline-model.md",
        },
    )
    ff.metadata("datas.site", {k: f"{v:g}" for k, v in SITE.items()})
    ff.metadata(
        "datas.aerostat",
        {
            "diameter_m": f"{prm.DIAMETER:g}",
            "volume_m3": f"{prm.VOLUME:g}",
            "net_lift_n": f"{prm.NET_LIFT:g}",
            "free_lift_n": f"{prm.FREE_LIFT:g}",
            "mass_kg": f"{prm.MASS:.2f}",
            "drag_coefficient": f"{prm.CD:g}",
            "ixx_kg_m2": f"{prm.IXX:g}",
            "iyy_kg_m2": f"{prm.IXX:g}",
            "izz_kg_m2": f"{prm.IZZ:g}",
            "confluence_from_cg_m": f"{prm.R_T:g}",
            "buoyancy_and_pressure_centre_from_cg_m": f"{prm.R_B:g}",
            "cg_from_bottom_m": f"{-prm.R_ANT:g}",
            "air_density_kg_m3": f"{prm.RHO:g}",
        },
    )
    ff.metadata(
        "datas.time",
        {
            "leap_seconds": str(LEAP_SECONDS),
            "clock": "simulated: host stamps are exact GPST; uncertainty 0 ms",
        },
    )
    ff.close()
    summary["path"] = str(path)
    summary["direction_from_deg"] = direction_from_deg
    return summary
