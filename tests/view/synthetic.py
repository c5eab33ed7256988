"""A small flight with what the bundled fixture lacks: device diagnostics (a stall and a
disconnection), a simulator's truth (tether nodes), DGPS quality changes, raw bytes."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np

from datas.flight import PAPER_AEROSTAT, FlightInfo, FlightWriter, Site, TimeInfo
from datas.gpstime import utc_datetime_to_gpst_ns

T0 = utc_datetime_to_gpst_ns(dt.datetime(2004, 11, 4, 15, 0, 0, tzinfo=dt.UTC))
SITE = Site(
    45.43,
    -73.94,
    30.0,
    winch_east_m=4.0,
    winch_north_m=-3.0,
    winch_up_m=-1.0,
    antenna_to_cg_m=-1.23,
    tower_east_m=-20.0,
    tower_north_m=10.0,
)
SECONDS = 60
N_NODES = 9  # inner tether nodes in each /sim/truth/tether message
STALLED = (20, 21, 22)  # diagnostics rows whose interval brought no new message
DISCONNECTED = (21, 22)
CLOCK_LOCKED_AT = 10  # the host clock locks to GPST after this many seconds


def write_synthetic(path: Path) -> dict[str, int]:
    """Write the flight; returns the number of messages per topic."""
    counts: dict[str, int] = {}

    def put(w: FlightWriter, topic: str, schema: str, payload: dict, t_ns: int) -> None:
        w.write(topic, schema, payload, gpst_ns=t_ns)
        counts[topic] = counts.get(topic, 0) + 1

    with FlightWriter(
        path,
        flight=FlightInfo("synthetic-view", "2004-11-04", "simulated", "tests/view"),
        site=SITE,
        aerostat=PAPER_AEROSTAT,
        time_info=TimeInfo(13, "simulated: exact"),
    ) as w:
        L = 30.0
        for k in range(SECONDS * 10):
            t = T0 + k * 100_000_000
            a = 0.2 * np.sin(2 * np.pi * k / 200)
            cg = np.array([-10.0 + a, 2.0 * a, 28.0])
            antenna = cg + np.array([SITE.winch_east_m, SITE.winch_north_m, SITE.winch_up_m])
            antenna[2] += SITE.antenna_to_cg_m
            put(
                w,
                "/dgps/rover_enu",
                "datas.Baseline",
                {
                    "east_m": antenna[0],
                    "north_m": antenna[1],
                    "up_m": antenna[2],
                    "sigma_east_m": 0.02,
                    "sigma_north_m": 0.02,
                    "sigma_up_m": 0.04,
                    "quality": "fixed" if k < 300 else "float",
                },
                t,
            )
            if k % 2 == 0:
                put(w, "/loadcell/tension", "datas.Tension", {"tension_n": 150.0 + a, "raw": ""}, t)
                put(
                    w,
                    "/wind/10m/speed",
                    "datas.WindSpeed",
                    {"speed_mps": 4.5 + a, "height_m": 10.0},
                    t,
                )
            if k % 5 == 0:
                nodes = [list(cg * (i + 1) / (N_NODES + 1)) for i in range(N_NODES)]
                put(
                    w,
                    "/sim/truth/tether",
                    "datas.SimTruth",
                    {"nodes_m": nodes, "cg_m": list(cg), "tension_n": 151.0 + a},
                    t,
                )
            if k % 20 == 0:
                put(
                    w,
                    "/wind/10m/direction",
                    "datas.WindDirection",
                    {"direction_deg": 80.0 + 5.0 * np.sin(k / 7.0), "height_m": 10.0},
                    t,
                )
        messages = 0
        for s in range(SECONDS):
            t = T0 + s * 1_000_000_000
            if s not in STALLED:
                messages += 10
            up = s not in DISCONNECTED
            diag = {
                "connected": up,
                "bytes": 80 * messages,
                "messages": messages,
                "bad_frames": 0,
                "reconnects": 1 if s > 22 else 0,
                "dropped": 0,
                "clock_offset_ms": 0.1 if up else None,
                "text": "ok" if up else "no data",
            }
            put(w, "/diagnostics/rover", "datas.Diagnostics", diag, t)
            # the recorder's extra fields (datas.recorder.daemon)
            load = dict(
                diag,
                connected=True,
                messages=5 * s,
                text="ok",
                gaps=s // 30,
                rate_hz=5.0,
                gap_s=0.0,
                last_gap_s=0.4,
                clock_locked=s >= CLOCK_LOCKED_AT,
                clock_uncertainty_ms=0.5,
                backlog=0,
            )
            put(w, "/diagnostics/loadcell", "datas.Diagnostics", load, t)
            put(w, "/raw/rover", "datas.RawBytes", {"data_b64": "qkQSHA=="}, t)
        put(w, "/events", "datas.Event", {"kind": "tether_length", "value": L, "text": ""}, T0)
        t_in = T0 + 50 * 1_000_000_000
        put(w, "/events", "datas.Event", {"kind": "winch", "value": None, "text": "in"}, t_in)
    return counts
