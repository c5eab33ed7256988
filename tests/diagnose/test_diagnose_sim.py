"""`datas diagnose` end to end on simulated flights (CI-sized: --quick, short segments)."""

from __future__ import annotations

import json
import subprocess
import sys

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


def test_hidden_vertical_gusts_are_named(tmp_path):
    path = _flight(tmp_path, "gusts", Effects(vertical_gusts_sigma_w=1.0), 32)
    out = tmp_path / "diag"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "datas",
            "diagnose",
            str(path),
            "--quick",
            "--seeds",
            "6",
            "--out",
            str(out),
            "--json",
            str(tmp_path / "d.json"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((tmp_path / "d.json").read_text())
    assert doc["verdict"] == "mismatch"
    assert doc["candidates"][0]["effect"] == "vertical_gusts"
    assert [c["effect"] for c in doc["chosen"]] == ["vertical_gusts"]
    sigma_w = doc["chosen"][0]["params"]["sigma_w"]
    assert 0.6 < sigma_w < 1.4
    assert doc["fit"]["heldout_after"] < doc["fit"]["heldout_before"]
    assert {"verdict", "mismatches", "candidates", "chosen", "fit", "explanation"} <= set(doc)
    assert (out / "report.html").exists() and (out / "mismatch_before.png").exists()
