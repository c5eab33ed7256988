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
    """Members whose seed is in ``bad`` fail as the integrator does; the rest give their
    seed as their one summary."""

    def fake(cfg, spec, settings, seed, nuisance, summary_cfg):
        if seed in settings.get("bad", ()):
            raise SimulationError(f"implicit stage did not converge (seed {seed})")
        return pd.Series({"15m/x/mean_m": float(seed)})

    monkeypatch.setattr(simsource, "simulate_summaries", fake)
    return SimSummarySource(SimConfig(), FlightSpec(), None, workers=1)


def test_a_member_that_fails_is_left_out_and_counted(source: SimSummarySource) -> None:
    (ens,) = source.summaries_many([({"bad": (2,)}, [1, 2, 3, 4])])
    assert [s.get("15m/x/mean_m") for s in ens] == [1.0, None, 3.0, 4.0]
    assert source.failed == ["implicit stage did not converge (seed 2)"]
    assert source.members == 4  # the progress counts it too


def test_an_ensemble_that_loses_more_than_a_quarter_is_an_error(
    source: SimSummarySource,
) -> None:
    with pytest.raises(SimulationError, match=r"2 of 4 simulated flights failed.*seed 3"):
        source.summaries_many([({}, [1]), ({"bad": (2, 3)}, [1, 2, 3, 4])])
