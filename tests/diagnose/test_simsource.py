"""The ensemble source: a member the integrator cannot follow is left out, not fatal."""

from __future__ import annotations

import pandas as pd
import pytest

from datas.diagnose import simsource
from datas.diagnose.simsource import SimSummarySource
from datas.errors import SimulationError
from datas.sim.config import SimConfig
from datas.sim.output import FlightSpec


@pytest.fixture
def source(monkeypatch: pytest.MonkeyPatch) -> SimSummarySource:
    """Members with added mass fail as the integrator does where their seed is at most
    C_a (2.5: seed 2; 3.5: seeds 2 and 3); the rest give their seed as their one summary."""

    def fake(cfg, spec, settings, seed, nuisance, summary_cfg):
        if 1 < seed <= settings.get("added_mass", {}).get("C_a", 0.0):
            raise SimulationError("implicit stage did not converge at t = 101.0 s")
        return pd.Series({"15m/x/mean_m": float(seed)})

    monkeypatch.setattr(simsource, "simulate_summaries", fake)
    return SimSummarySource(SimConfig(), FlightSpec(), None, workers=1)


def test_a_member_that_fails_is_left_out_and_counted(source: SimSummarySource) -> None:
    (ens,) = source.summaries_many([({"added_mass": {"C_a": 2.5}}, [1, 2, 3, 4])])
    assert [s.get("15m/x/mean_m") for s in ens] == [1.0, None, 3.0, 4.0]
    # the reason names the member: its seed and effect settings
    assert source.failed == [
        "seed 2 at added_mass C_a=2.5: implicit stage did not converge at t = 101.0 s"
    ]
    assert source.members == 4  # the progress counts it too


def test_an_ensemble_that_loses_more_than_a_quarter_is_an_error(
    source: SimSummarySource,
) -> None:
    with pytest.raises(
        SimulationError,
        match=r"^2 of 4 simulated flights failed at added_mass C_a=3.5: seed 3 at added_mass",
    ):
        source.summaries_many([({}, [1]), ({"added_mass": {"C_a": 3.5}}, [1, 2, 3, 4])])
