"""A flight written by bench.pageflight (an independent program) reads and analyses."""

from __future__ import annotations

import json

from bench.pageflight import write_page_flight
from datas.cli import main as datas_main
from datas.flight import read_flight


def test_pageflight_reads_and_analyses(tmp_path):
    path = tmp_path / "page.mcap"
    summary = write_page_flight(path, lengths=(30.0, 45.0), minutes=1.0, seed=5, gap_s=20.0)
    assert [s["L"] for s in summary["segments"]] == [30.0, 45.0]

    fl = read_flight(path)
    assert "/dgps/rover_enu" in fl.topics and "/loadcell/tension" in fl.topics
    assert len(fl.topics["/dgps/rover_enu"]) == 2 * 600
    assert fl.metadata["datas.flight"]["source"] == "simulated"
    assert not fl.truncated

    js = tmp_path / "analysis.json"
    rc = datas_main(["analyze", str(path), "--out", str(tmp_path / "rep"), "--json", str(js)])
    assert rc in (0, None)
    segs = json.loads(js.read_text())["segments"]
    assert sorted(round(s["tether_length_m"]) for s in segs) == [30, 45]
    for s in segs:
        # the page's Flight 9: angles about 0.6 rad, tension about 170 N (one minute: loose)
        assert 0.35 < s["tether_angle_rad"] < 0.85, s["tether_angle_rad"]
        assert 130.0 < s["tension_mean_n"] < 210.0, s["tension_mean_n"]


def test_the_diagnosis_statistics_do_not_depend_on_the_date(tmp_path):
    """The same page flight dated 2004 and 2024 gives the same summaries: float GPST stamps
    (7.7e8 against 1.4e9 s) once put a Welch bin on either side of a band edge."""
    from datas.diagnose.summaries import flight_summaries

    out = []
    for year in (2004, 2024):
        path = tmp_path / f"page{year}.mcap"
        write_page_flight(
            path, lengths=(45.0,), minutes=2.0, seed=7, start_utc=f"{year}-09-17T14:05:00Z"
        )
        df = flight_summaries(read_flight(path))
        out.append(dict(zip(df["key"], df["value"], strict=True)))
    old, new = out
    assert old.keys() == new.keys()
    assert any("log_power[0.1,0.2]" in k for k in old)
    worst = max(old, key=lambda k: abs(old[k] - new[k]))
    assert abs(old[worst] - new[worst]) < 1e-3, (worst, old[worst], new[worst])
