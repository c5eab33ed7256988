"""`datas diagnose` on a simulated baseline flight (CI-sized: --quick, short segments).

A hidden effect found end to end through the command line is checked by the demo test
(tests/test_cli.py): the bundled flight carries vertical gusts.
"""

from __future__ import annotations

import pytest

from datas.diagnose.run import DiagnoseOptions, diagnose_flight
from datas.sim.config import Effects, SimConfig
from datas.sim.output import FlightSpec, simulate_flight, write_flight

SPEC = FlightSpec(segment_s=150.0)
QUICK = DiagnoseOptions(seeds=6, workers=2, quick=True)


def _flight(tmp_path, name: str, effects: Effects, seed: int):
    path = tmp_path / f"{name}.mcap"
    write_flight(path, simulate_flight(SimConfig(effects=effects), SPEC, seed), notes="")
    return path


def test_a_baseline_flight_is_consistent(tmp_path):
    res, ctx = diagnose_flight(_flight(tmp_path, "base", Effects(), 31), QUICK)
    assert res.verdict == "consistent", (res.loss, res.threshold, res.mismatches[:5])
    assert res.chosen == []
    assert ctx["conditions"]["U_ref"] == pytest.approx(4.55, rel=0.15)
