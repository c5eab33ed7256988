"""Soak: a long replay with faults at random times (fixed seed): every reading outside the
outages is recorded, and the recorder's memory does not grow.

The suite runs a short one (7 minutes of flight, the fixture looped three times, at 25x:
about 25 s), in this process: the recorder and the fake devices together must not grow by
10 MB. The 2-hour soaks are ``make bench`` (bench/bench_recorder.py), or this file with
``DATAS_SLOW=1`` (the ``slow`` tests below; ``make test`` skips them): the recorder alone, in
a process of its own (its memory is the criterion), and every fault kind in this process.
"""

from __future__ import annotations

import os
import sys

import pytest

from bench.bench_recorder import RSS_LIMIT_MB, SOAK_SPEED, run_recorder_soak, run_soak

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="ptys, /proc")


def check(soak) -> None:
    for line in soak.lines():
        print(line)
    r = soak.result
    assert r.ok, (r.devices, r.tension, r.wind, r.recorder.errors)
    for d in (*r.devices, *r.tension):
        assert d.missing_outside_outages == 0 and d.extra == 0, d
    assert all(d.stamp_errors == 0 and d.dropped == 0 for d in r.devices)
    assert soak.faults >= 5 and len({o.kind for o in r.outages}) >= 3
    assert soak.probe.growth_mb < RSS_LIMIT_MB, soak.probe.rss


def test_a_short_soak_with_random_faults(gnss_demo):
    check(run_soak(hours=0.12, speed=SOAK_SPEED, seed=9, fixture=gnss_demo))


slow = pytest.mark.skipif(os.environ.get("DATAS_SLOW") != "1", reason="2 h at 25x: DATAS_SLOW=1")


@pytest.mark.slow
@slow
def test_a_two_hour_soak_of_the_recorder_alone(gnss_demo):
    soak = run_recorder_soak(hours=2.0, speed=SOAK_SPEED, fixture=gnss_demo)
    for line in soak.lines():
        print(line)
    assert soak.accounted and soak.growth_mb < RSS_LIMIT_MB


@pytest.mark.slow
@slow
def test_a_two_hour_soak_with_every_fault_kind(gnss_demo):
    soak = run_soak(hours=2.0, speed=SOAK_SPEED, fixture=gnss_demo)
    for line in soak.lines():
        print(line)
    assert soak.accounted
