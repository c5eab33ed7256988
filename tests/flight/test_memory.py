"""The in-memory flight is the flight file read back: frame for frame, dtype for dtype."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from datas.errors import FlightFormatError
from datas.flight import FlightInfo, FlightWriter, read_flight
from datas.flight.memory import FlightBuilder
from datas.sim.config import SimConfig
from datas.sim.output import (
    DEFAULT_SITE,
    FlightSpec,
    flight_in_memory,
    simulate_flight,
    write_flight,
)

T0 = 1_100_000_000 * 10**9  # GPST ns (2014)


def assert_same_flight(a, b) -> None:
    assert list(a.topics) == list(b.topics)
    assert a.schemas == b.schemas
    assert a.metadata == b.metadata
    for topic in a.topics:
        pd.testing.assert_frame_equal(a.topics[topic], b.topics[topic], check_exact=True, obj=topic)


def both(tmp_path, calls) -> tuple:
    """Apply ``calls`` to a writer (then read the file) and to a builder."""
    info = FlightInfo("t", "2004-11-04", "simulated")
    with FlightWriter(tmp_path / "f.mcap", flight=info, site=DEFAULT_SITE) as w:
        calls(w)
    with FlightBuilder("f", flight=info, site=DEFAULT_SITE) as b:
        calls(b)
    return read_flight(tmp_path / "f.mcap"), b.flight()


def test_a_simulated_flight_in_memory_is_its_file_read_back(tmp_path):
    spec = FlightSpec(lengths_m=(15.0, 30.0), segment_s=60.0, spinup_s=20.0)
    sim = simulate_flight(SimConfig(), spec, seed=3)
    for truth in (False, True):
        path = write_flight(tmp_path / f"sim-{truth}.mcap", sim, truth=truth)
        on_file, in_memory = read_flight(path), flight_in_memory(sim, truth=truth)
        assert_same_flight(on_file, in_memory)
        assert len(in_memory.topics["/loadcell/tension"]) > 500


def test_nulls_infinities_types_and_mixed_blocks(tmp_path):
    """NaN and infinity (JSON null), a column null throughout, ints and floats across blocks,
    constants, vectors, strings, bools, single messages among columns, an empty write."""

    def calls(w):
        t = T0 + np.arange(5) * 200_000_000
        w.write_columns(
            "/loadcell/tension",
            "datas.Tension",
            t,
            {
                "tension_n": [1.0, math.nan, math.inf, -math.inf, 2.5],
                "raw": ["a", "b", "", "", "e"],
            },
        )
        w.write_columns(
            "/loadcell/tension",
            "datas.Tension",
            t + 10**9,
            {"tension_n": np.array([3, 4, 5, 6, 7]), "raw": np.array(list("vwxyz"), dtype=object)},
            constants={"overload": False},
        )
        w.write("/loadcell/tension", "datas.Tension", {"tension_n": None, "raw": "?"},
                gpst_ns=T0 - 10**9)  # fmt: skip
        w.write_columns("/wind/3m/speed", "datas.WindSpeed", t, {"speed_mps": [math.nan] * 5},
                        constants={"height_m": np.float64(3.0)})  # fmt: skip
        w.write_columns("/wind/5m/speed", "datas.WindSpeed", [], {"speed_mps": []})
        w.write_columns("/x/vec", "datas.Custom", t[:2], {"v": np.array([[1.0, math.nan], [2, 3]])},
                        publish_time_ns=[5, 6])  # fmt: skip
        w.write("/events", "datas.Event", {"kind": "note", "value": None, "text": "x"},
                gpst_ns=T0, publish_time_ns=7)  # fmt: skip

    on_file, in_memory = both(tmp_path, calls)
    assert_same_flight(on_file, in_memory)
    assert "/wind/5m/speed" not in in_memory.topics  # nothing written, no channel
    ten = in_memory.topics["/loadcell/tension"]
    assert ten.index.is_monotonic_increasing and ten["tension_n"].isna().sum() == 4


def test_the_builder_refuses_what_the_writer_refuses():
    b = FlightBuilder("f")
    with pytest.raises(FlightFormatError, match="contract gives it schema datas.Tension"):
        b.write_columns("/loadcell/tension", "datas.WindSpeed", [T0], {"speed_mps": [1.0]})
    with pytest.raises(FlightFormatError, match="column raw has 1 values for 2 times"):
        b.write_columns("/loadcell/tension", "datas.Tension", [T0, T0 + 1], {"raw": ["a"]})
    with pytest.raises(FlightFormatError, match="not strings"):
        b.add_metadata("datas.flight", {"name": 3})
