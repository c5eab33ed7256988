"""The flight file: writer, reader, check and recover against the contract."""

from __future__ import annotations

import datetime as dt
import io
import json
import threading

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from datas.errors import FlightFormatError
from datas.flight import (
    PAPER_AEROSTAT,
    SCHEMA_NAMES,
    FlightInfo,
    FlightWriter,
    Site,
    TimeInfo,
    check_flight,
    gpst_seconds,
    read_flight,
    recover_flight,
    schema_json,
)
from datas.gpstime import GPS_EPOCH_POSIX_NS, gpst_ns_to_week_tow, utc_datetime_to_gpst_ns

T0 = utc_datetime_to_gpst_ns(dt.datetime(2004, 11, 4, 15, 0, 0, tzinfo=dt.UTC))
SITE = Site(45.4215, -73.9358, 35.2, winch_east_m=2.0, winch_north_m=-1.0, winch_up_m=-1.5)
META = dict(
    flight=FlightInfo("test flight", "2004-11-04", "simulated", "made by a test"),
    site=SITE,
    aerostat=PAPER_AEROSTAT,
    time_info=TimeInfo(13, "simulated: exact"),
)


def _baseline(i: int) -> dict:
    return {
        "east_m": -6.0 + 0.01 * i,
        "north_m": 0.5,
        "up_m": 16.0,
        "sigma_east_m": 0.02,
        "sigma_north_m": 0.02,
        "sigma_up_m": 0.02,
        "quality": "simulated",
    }


def write_contract_flight(path, seconds: float = 20.0, chunk_size: int = 256 * 1024) -> dict:
    """A flight with every message type of the contract; returns the counts written."""
    counts: dict[str, int] = {}

    def put(w, topic, schema, payload, t):
        w.write(topic, schema, payload, gpst_ns=t)
        counts[topic] = counts.get(topic, 0) + 1

    with FlightWriter(path, chunk_size=chunk_size, validate=True, **META) as w:
        put(w, "/events", "datas.Event", {"kind": "tether_length", "value": 15.0, "text": ""}, T0)
        for i in range(int(seconds * 10)):
            t = T0 + i * 100_000_000
            put(w, "/dgps/rover_enu", "datas.Baseline", _baseline(i), t)
            if i % 2 == 0:
                put(
                    w,
                    "/loadcell/tension",
                    "datas.Tension",
                    {"tension_n": 160.0 + i, "raw": f"+{(160.0 + i) / 4.448:07.2f} lbf"},
                    t,
                )
                for h in (3, 5, 10):
                    put(
                        w,
                        f"/wind/{h}m/speed",
                        "datas.WindSpeed",
                        {"speed_mps": 4.0 + 0.01 * h, "height_m": float(h)},
                        t,
                    )
            if i % 20 == 0:
                for h in (3, 5, 10):
                    put(
                        w,
                        f"/wind/{h}m/direction",
                        "datas.WindDirection",
                        {"direction_deg": 76.95, "height_m": float(h)},
                        t,
                    )
                week, tow = gpst_ns_to_week_tow(t)
                put(
                    w,
                    "/gnss/base/position",
                    "datas.GnssPosition",
                    {
                        "gps_week": week,
                        "tow_s": tow,
                        "lat_deg": SITE.base_lat_deg,
                        "lon_deg": SITE.base_lon_deg,
                        "height_m": SITE.base_height_m,
                        "sigma_lat_m": 0.5,
                        "sigma_lon_m": 0.5,
                        "sigma_height_m": 0.9,
                        "solution_status": "SOL_COMPUTED",
                        "position_type": "SINGLE",
                        "num_sats": 8,
                    },
                    t,
                )
                put(
                    w,
                    "/diagnostics/rover",
                    "datas.Diagnostics",
                    {
                        "connected": True,
                        "bytes": 100 * i,
                        "messages": i,
                        "bad_frames": 0,
                        "reconnects": 0,
                        "dropped": 0,
                        "clock_offset_ms": 0.1,
                        "text": "ok",
                    },
                    t,
                )
                put(
                    w,
                    "/daq/pmd1208fs/voltages",
                    "datas.VoltageBlock",
                    {
                        "rate_hz": 300.0,
                        "channels": ["speed_10m", "dir_10m"],
                        "volts": [[0.1, -0.1, 0.05], [1.2, 1.2, 1.21]],
                    },
                    t,
                )
                put(w, "/raw/rover", "datas.RawBytes", {"data_b64": "qkQSHA=="}, t)
        put(w, "/wind/10m/vertical", "datas.WindVertical", {"w_mps": 0.1, "height_m": 10.0}, T0)
        put(w, "/sim/truth/aerostat", "datas.SimTruth", {"cg_m": [1.0, 2.0, 3.0]}, T0)
    return counts


class TestSchemas:
    def test_every_schema_is_a_valid_json_schema(self):
        for name in SCHEMA_NAMES:
            s = schema_json(name)
            jsonschema.validators.validator_for(s).check_schema(s)
            assert s["title"] == name
            assert {"gps_week", "tow_s"} <= set(s["required"])

    def test_writer_rejects_a_payload_that_breaks_its_schema(self, tmp_path):
        with FlightWriter(tmp_path / "f.mcap", validate=True, **META) as w:
            with pytest.raises(FlightFormatError, match="/loadcell/tension.*datas.Tension"):
                w.write(
                    "/loadcell/tension",
                    "datas.Tension",
                    {"tension_n": "heavy", "raw": ""},
                    gpst_ns=T0,
                )

    def test_writer_refuses_a_topic_under_the_wrong_schema(self, tmp_path):
        with FlightWriter(tmp_path / "f.mcap", **META) as w:
            with pytest.raises(FlightFormatError, match="contract gives it schema datas.Tension"):
                w.write(
                    "/loadcell/tension",
                    "datas.WindSpeed",
                    {"speed_mps": 1.0, "height_m": 3.0},
                    gpst_ns=T0,
                )


class TestRoundTrip:
    def test_every_topic_reads_back_indexed_by_gpst(self, tmp_path):
        path = tmp_path / "flight.mcap"
        counts = write_contract_flight(path)
        f = read_flight(path)
        assert not f.truncated and f.problems == []
        assert {t: len(df) for t, df in f.topics.items()} == counts
        enu = f.topics["/dgps/rover_enu"]
        assert enu.index.name == "gpst"
        # log time is GPST on the POSIX scale: the index shows 15:00:13 for 15:00:00 UTC.
        assert enu.index[0] == np.datetime64("2004-11-04T15:00:13")
        np.testing.assert_allclose(gpst_seconds(enu)[:3], (T0 + np.arange(3) * 1e8) / 1e9)
        np.testing.assert_allclose(enu["east_m"].to_numpy()[:3], [-6.0, -5.99, -5.98])
        assert enu["gps_week"].iloc[0] == 1295
        tension = f["/loadcell/tension"]
        assert tension["raw"].iloc[0] == "+0035.97 lbf"
        volts = f["/daq/pmd1208fs/voltages"]["volts"].iloc[0]
        assert volts == [[0.1, -0.1, 0.05], [1.2, 1.2, 1.21]]
        assert f.wind_heights() == [3.0, 5.0, 10.0]

    def test_metadata_come_back_typed(self, tmp_path):
        path = tmp_path / "flight.mcap"
        write_contract_flight(path, seconds=2)
        f = read_flight(path)
        assert f.flight_info == META["flight"]
        assert f.site == SITE
        assert f.aerostat.diameter_m == 3.5 and f.aerostat.extra["ixx_kg_m2"] == 25.64
        assert f.time_info == TimeInfo(13, "simulated: exact")

    def test_topic_selection(self, tmp_path):
        path = tmp_path / "flight.mcap"
        write_contract_flight(path, seconds=2)
        f = read_flight(path, topics=["/loadcell/tension"])
        assert list(f.topics) == ["/loadcell/tension"]

    def test_nan_is_written_as_null_and_read_as_nan(self, tmp_path):
        path = tmp_path / "nan.mcap"
        with FlightWriter(path, **META) as w:
            for i, x in enumerate([1.0, float("nan"), 3.0]):
                w.write(
                    "/loadcell/tension",
                    "datas.Tension",
                    {"tension_n": x, "raw": ""},
                    gpst_ns=T0 + i,
                )
        col = read_flight(path)["/loadcell/tension"]["tension_n"]
        assert col.dtype == np.float64
        assert np.isnan(col.iloc[1]) and col.iloc[2] == 3.0
        # ...and check calls it what it is: a reading that breaks the schema.
        report = check_flight(path)
        assert any("1 message(s) do not match datas.Tension" in v for v in report.violations)

    def test_writer_is_thread_safe(self, tmp_path):
        path = tmp_path / "threads.mcap"
        n, threads = 2000, 4
        with FlightWriter(path, chunk_size=4096, **META) as w:

            def work(k: int) -> None:
                for i in range(n):
                    w.write(
                        f"/diagnostics/dev{k}",
                        "datas.Diagnostics",
                        {
                            "connected": True,
                            "bytes": i,
                            "messages": i,
                            "bad_frames": 0,
                            "reconnects": 0,
                            "dropped": 0,
                            "clock_offset_ms": None,
                            "text": "",
                        },
                        gpst_ns=T0 + i * 1_000_000,
                    )

            ts = [threading.Thread(target=work, args=(k,)) for k in range(threads)]
            for t in ts:
                t.start()
            for t in ts:
                t.join()
        f = read_flight(path)
        for k in range(threads):
            df = f.topics[f"/diagnostics/dev{k}"]
            assert df["messages"].tolist() == list(range(n))

    def test_write_columns_equals_write(self, tmp_path):
        a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
        t = T0 + np.arange(50) * 200_000_000
        x = np.linspace(150, 170, 50)
        with FlightWriter(a, **META) as w:
            for ti, xi in zip(t, x, strict=True):
                w.write(
                    "/wind/5m/speed",
                    "datas.WindSpeed",
                    {"speed_mps": float(xi) / 40, "height_m": 5.0},
                    gpst_ns=int(ti),
                )
        with FlightWriter(b, **META) as w:
            w.write_columns(
                "/wind/5m/speed",
                "datas.WindSpeed",
                t,
                {"speed_mps": x / 40},
                constants={"height_m": 5.0},
            )
        fa, fb = read_flight(a)["/wind/5m/speed"], read_flight(b)["/wind/5m/speed"]
        assert (
            fa.drop(columns="publish_time_ns")
            .sort_index(axis=1)
            .equals(fb.drop(columns="publish_time_ns").sort_index(axis=1))
        )


class TestOtherWriters:
    def test_a_file_written_with_the_bare_mcap_library_reads_and_checks(self, tmp_path):
        """Another program that follows flight-format.md, using only `mcap`."""
        path = tmp_path / "other.mcap"
        with open(path, "wb") as fh:
            w = Writer(fh, compression=CompressionType.ZSTD)
            w.start(profile="", library="some other program")
            sid = w.register_schema(
                "datas.Baseline", "jsonschema", json.dumps(schema_json("datas.Baseline")).encode()
            )
            ch = w.register_channel("/dgps/rover_enu", "json", sid)
            sid2 = w.register_schema("datas.Tension", "jsonschema", b"{}")
            ch2 = w.register_channel("/loadcell/tension", "json", sid2)
            for i in range(30):
                gpst = T0 + i * 100_000_000
                week, tow = gpst_ns_to_week_tow(gpst)
                body = {"gps_week": week, "tow_s": tow, **_baseline(i)}
                w.add_message(
                    ch,
                    gpst + GPS_EPOCH_POSIX_NS,
                    json.dumps(body).encode(),
                    gpst + GPS_EPOCH_POSIX_NS,
                )
                if i % 2 == 0:
                    w.add_message(
                        ch2,
                        gpst + GPS_EPOCH_POSIX_NS,
                        json.dumps(
                            {"gps_week": week, "tow_s": tow, "tension_n": 150.0, "raw": "150"}
                        ).encode(),
                        0,
                    )
            for rec in META.values():
                w.add_metadata(rec.RECORD, rec.to_record())
            w.finish()
        f = read_flight(path)
        assert len(f["/dgps/rover_enu"]) == 30 and len(f["/loadcell/tension"]) == 15
        assert f.site == SITE
        report = check_flight(path)
        assert report.ok, report.violations

    def test_week_tow_that_disagree_with_log_time_are_a_violation(self, tmp_path):
        path = tmp_path / "utc.mcap"
        with FlightWriter(path, **META) as w:
            # a program that stamped UTC instead of GPST: 13 s off
            week, tow = gpst_ns_to_week_tow(T0)
            w.write(
                "/dgps/rover_enu",
                "datas.Baseline",
                {"gps_week": week, "tow_s": tow - 13, **_baseline(0)},
                gpst_ns=T0,
            )
        report = check_flight(path)
        assert any("disagree with the log time" in v for v in report.violations)


class TestBadFiles:
    def test_missing_empty_and_not_mcap(self, tmp_path):
        with pytest.raises(FlightFormatError, match="no such file"):
            read_flight(tmp_path / "nope.mcap")
        (tmp_path / "empty.mcap").write_bytes(b"")
        with pytest.raises(FlightFormatError, match="empty file"):
            read_flight(tmp_path / "empty.mcap")
        (tmp_path / "text.mcap").write_text("hello, this is not a flight\n")
        with pytest.raises(FlightFormatError, match="not an MCAP file"):
            read_flight(tmp_path / "text.mcap")
        with pytest.raises(FlightFormatError, match="is a folder"):
            read_flight(tmp_path)

    def test_missing_topic_and_metadata_are_named(self, tmp_path):
        path = tmp_path / "f.mcap"
        with FlightWriter(path, flight=META["flight"]) as w:
            w.write("/loadcell/tension", "datas.Tension", {"tension_n": 1.0, "raw": ""}, gpst_ns=T0)
        f = read_flight(path)
        with pytest.raises(
            FlightFormatError,
            match=r"f.mcap: no /dgps/rover_enu or "
            r"/gnss/rover/position topic \(needed for",
        ):
            f.require("/dgps/rover_enu", "/gnss/rover/position", purpose="positions")
        with pytest.raises(FlightFormatError, match="no metadata record datas.site"):
            f.require_metadata("datas.site")
        report = check_flight(path)
        assert (
            "no aerostat position: neither /dgps/rover_enu nor /gnss/rover/position"
            in report.violations
        )
        assert "metadata record datas.site is missing" in report.violations

    def test_bad_metadata_values_are_named(self, tmp_path):
        path = tmp_path / "f.mcap"
        with FlightWriter(path) as w:
            w.add_metadata(
                "datas.aerostat", {"diameter_m": "0", "volume_m3": "22.45", "net_lift_n": "lots"}
            )
        with pytest.raises(FlightFormatError, match="datas.aerostat.net_lift_n = 'lots' is not"):
            _ = read_flight(path).aerostat

    @pytest.mark.parametrize("cut_fraction", [0.3, 0.55, 0.8, 0.97])
    def test_a_file_cut_mid_chunk_keeps_every_complete_chunk(self, tmp_path, cut_fraction):
        path = tmp_path / "whole.mcap"
        counts = write_contract_flight(path, seconds=60, chunk_size=8 * 1024)
        data = path.read_bytes()
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[: int(len(data) * cut_fraction)])
        f = read_flight(cut)
        assert f.truncated
        n = len(f.topics.get("/dgps/rover_enu", []))
        whole = counts["/dgps/rover_enu"]
        # everything before the cut, less at most one chunk (~8 KiB of messages); a cut in
        # the summary at the end (0.97) loses no message at all
        assert whole * cut_fraction * 0.75 < n <= whole
        assert n < whole or cut_fraction > 0.9
        assert f.site == SITE  # metadata were written first, so they survive
        enu = f["/dgps/rover_enu"]
        np.testing.assert_allclose(enu["east_m"].to_numpy(), -6.0 + 0.01 * np.arange(n))
        report = check_flight(cut)
        assert report.truncated and not report.ok
        fixed = tmp_path / "fixed.mcap"
        r = recover_flight(cut, fixed)
        assert r.truncated and r.messages == sum(len(df) for df in f.topics.values())
        again = read_flight(fixed)
        assert not again.truncated
        assert len(again["/dgps/rover_enu"]) == n and again.site == SITE

    def test_a_corrupt_chunk_is_skipped_and_the_rest_kept(self, tmp_path):
        path = tmp_path / "whole.mcap"
        counts = write_contract_flight(path, seconds=60, chunk_size=8 * 1024)
        data = bytearray(path.read_bytes())
        with open(path, "rb") as fh:
            chunks = make_reader(fh).get_summary().chunk_indexes
        victim = chunks[len(chunks) // 2]
        mid = victim.chunk_start_offset + victim.chunk_length // 2
        data[mid : mid + 64] = b"\x00" * 64
        bad = tmp_path / "bad.mcap"
        bad.write_bytes(bytes(data))
        f = read_flight(bad)
        n = len(f.topics.get("/dgps/rover_enu", []))
        assert 0.8 * counts["/dgps/rover_enu"] < n < counts["/dgps/rover_enu"]
        assert any("corrupt" in p for p in f.problems)  # and it says what it skipped

    def test_a_corrupt_first_chunk_does_not_take_its_channels_with_it(self, tmp_path):
        """The first chunk defines the channels; the summary repeats them, and they are used."""
        path = tmp_path / "whole.mcap"
        counts = write_contract_flight(path, seconds=60, chunk_size=8 * 1024)
        data = bytearray(path.read_bytes())
        with open(path, "rb") as fh:
            first = make_reader(fh).get_summary().chunk_indexes[0]
        mid = first.chunk_start_offset + first.chunk_length // 2
        data[mid : mid + 16] = b"\xff" * 16
        bad = tmp_path / "bad.mcap"
        bad.write_bytes(bytes(data))
        f = read_flight(bad)
        n = len(f.topics.get("/dgps/rover_enu", []))
        assert 0.8 * counts["/dgps/rover_enu"] < n < counts["/dgps/rover_enu"]
        assert not any("unknown channel" in p for p in f.problems), f.problems
        assert f.schemas["/dgps/rover_enu"] == "datas.Baseline"
        fixed = tmp_path / "fixed.mcap"
        assert recover_flight(bad, fixed).messages == sum(len(df) for df in f.topics.values())
        assert check_flight(fixed).ok

    def test_recover_refuses_a_file_with_nothing_to_save(self, tmp_path):
        path = tmp_path / "whole.mcap"
        write_contract_flight(path, seconds=5)
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(path.read_bytes()[:600])  # the header and metadata only
        with pytest.raises(FlightFormatError, match="no message could be recovered"):
            recover_flight(cut, tmp_path / "fixed.mcap")
        assert not (tmp_path / "fixed.mcap").exists()
        with pytest.raises(FlightFormatError, match="no such file"):
            recover_flight(tmp_path / "nope.mcap", tmp_path / "fixed.mcap")
        assert not (tmp_path / "fixed.mcap").exists()

    def test_stream_output(self):
        buf = io.BytesIO()
        with FlightWriter(buf, **META) as w:
            w.write(
                "/events", "datas.Event", {"kind": "note", "value": None, "text": "hi"}, gpst_ns=T0
            )
        assert buf.getvalue().startswith(b"\x89MCAP0\r\n")
