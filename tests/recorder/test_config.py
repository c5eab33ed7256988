"""FIELD.toml: the paper's set-up loads; every error is one line naming its key."""

from __future__ import annotations

import tomllib

import pytest

from datas.errors import ConfigError
from datas.recorder.cli import main
from datas.recorder.config import (
    RecorderConfigError,
    dump_config,
    load_config,
    parse_config,
)
from tests.recorder.conftest import ROOT

FIELD = ROOT / "examples" / "FIELD.toml"

MINIMAL = {
    "flight": {"name": "t"},
    "site": {"base_lat_deg": 45.0, "base_lon_deg": -73.0, "base_height_m": 30.0},
    "devices": {"base": {"type": "novatel", "url": "/dev/ttyS0"}},
}


def with_(**changes):
    """MINIMAL with `changes` merged into its tables (device keys under devices.base)."""
    doc = {k: dict(v) for k, v in MINIMAL.items()}
    doc["devices"] = {"base": dict(MINIMAL["devices"]["base"])}
    for key, value in changes.items():
        table, _, name = key.partition("__")
        if table == "base":
            doc["devices"]["base"][name] = value
        else:
            doc.setdefault(table, {})[name] = value
    return doc


def errors_of(doc) -> tuple[str, ...]:
    with pytest.raises(RecorderConfigError) as e:
        parse_config(doc, where="FIELD.toml")
    return e.value.errors


class TestFieldToml:
    def test_the_papers_set_up_loads(self):
        cfg = load_config(FIELD)
        assert cfg.device_names == ("base", "rover", "loadcell", "tower")
        base, rover, cell, tower = cfg.devices
        assert base.url == "/dev/ttyS0" and base.baud == 115200 and base.discipline
        assert rover.url.startswith("socket://") and rover.clock_path == "rover"
        assert rover.nominal_period_s == 0.1 and rover.watchdog_s == 2.0
        assert "LOG COM1 BESTPOSB ONTIME 0.1" in rover.commands
        assert base.topic == "/gnss/base/position" and rover.topic == "/gnss/rover/position"
        assert cfg.clock.reference_path == "base"
        assert cfg.output.base_dir == FIELD.parent
        assert cfg.site.antenna_to_cg_m == -1.23
        # the load cell on the SeriaLan's second port: the rover's path latency
        assert cell.type == "sy016" and cell.url == "socket://192.168.0.20:10002"
        assert cell.clock_path == "rover" and cell.topic == "/loadcell/tension"
        assert cell.schema == "datas.Tension" and cell.nominal_period_s == 0.2
        assert cell.loadcell.unit == "lbf" and cell.loadcell.capacity_n == 333.6
        # the PMD-1208FS and the three 05103s
        q = tower.daq
        assert tower.type == "daq" and tower.url == "daq://pmd1208fs" and q.rate_hz == 300.0
        assert [a.height_m for a in q.anemometers] == [3.0, 5.0, 10.0]
        assert all(a.declination_deg == -14.2 for a in q.anemometers)
        assert q.daq_config().names == ("ws_3m", "wd_3m", "ws_5m", "wd_5m", "ws_10m", "wd_10m")
        assert q.daq_config().block_len == 30 and tower.topic == "/daq/tower/voltages"
        assert [(d.speed_channel, d.direction_channel) for d in q.decoders()] == [
            (0, 1), (2, 3), (4, 5)
        ]  # fmt: skip

    def test_dump_reads_back_the_same(self):
        cfg = load_config(FIELD)
        again = parse_config(tomllib.loads(dump_config(cfg)), base_dir=cfg.output.base_dir)
        assert again == cfg

    def test_line_device_round_trips(self):
        doc = with_()
        doc["devices"]["cell"] = {
            "type": "line",
            "url": "socket://10.0.0.2:10002",
            "topic": "/loadcell/tension",
            "schema": "datas.Tension",
            "value_field": "tension_n",
            "scale": 4.448,
            "raw_field": "raw",
            "constants": {"note": "SY016"},
        }
        cfg = parse_config(doc)
        cell = cfg.device("cell")
        assert cell.type == "line" and not cell.discipline and cell.clock_path == "base"
        assert parse_config(tomllib.loads(dump_config(cfg))) == cfg


class TestAcquisitionDevices:
    def cell(self, **kw):
        doc = with_()
        doc["devices"]["cell"] = {"type": "sy016", "url": "socket://10.0.0.2:10002"} | kw
        return doc

    def tower(self, **kw):
        doc = with_()
        doc["devices"]["tower"] = {"type": "daq"} | kw
        return doc

    def test_sy016_defaults_and_calibration(self):
        cfg = parse_config(self.cell())
        cell = cfg.device("cell")
        assert cell.topic == "/loadcell/tension" and cell.schema == "datas.Tension"
        assert cell.watchdog_s == 2.0 and cell.clock_path == "base" and not cell.discipline
        assert cell.loadcell.unit == "lbf" and cell.loadcell.table is None
        table = [[0.0, 0.0], [10.0, 10.2], [80.0, 81.0]]
        cell = parse_config(self.cell(unit="N", table=table)).device("cell")
        assert cell.loadcell.table == ((0.0, 0.0), (10.0, 10.2), (80.0, 81.0))
        cols = parse_config(self.cell(value_columns=[0, 8], unit_columns=[9, 12]))
        assert cols.device("cell").loadcell.value_columns == (0, 8)
        for c in (cfg, parse_config(self.cell(unit="N", table=table))):
            assert parse_config(tomllib.loads(dump_config(c))) == c

    def test_daq_defaults_are_the_papers_tower(self):
        cfg = parse_config(self.tower(backend="uldaq", declination_deg=-14.0))
        t = cfg.device("tower")
        assert t.url == "daq://uldaq" and t.watchdog_s == 2.0 and t.nominal_period_s == 0.1
        assert [a.height_m for a in t.daq.anemometers] == [3.0, 5.0, 10.0]
        assert all(a.declination_deg == -14.0 for a in t.daq.anemometers)
        assert parse_config(tomllib.loads(dump_config(cfg))) == cfg
        fast = parse_config(self.tower(rate_hz=1000.0)).device("tower").daq
        assert fast.daq_config().block_len == 100

    def test_daq_with_excitation_and_pps(self):
        anems = [{"height_m": 2.0, "speed_channel": 0, "direction_channel": 1,
                  "excitation_channel": 2, "vane_offset_deg": 15.0}]  # fmt: skip
        cfg = parse_config(self.tower(anemometers=anems, pps_channel=7, usb_latency_ms=1.0))
        q = cfg.device("tower").daq
        assert q.daq_config().names == ("ws_2m", "wd_2m", "ex_2m", "pps")
        (d,) = q.decoders()
        assert (d.speed_channel, d.direction_channel, d.excitation_channel) == (0, 1, 2)
        assert d.vane_offset_deg == 15.0 and q.pps().channel == 3
        assert parse_config(tomllib.loads(dump_config(cfg))) == cfg

    def test_fake_capture_is_taken_from_the_config_folder(self, tmp_path):
        doc = self.tower(backend="fake", capture="cap.npz")
        (line,) = errors_of(doc)
        assert line.startswith("FIELD.toml: devices.tower.capture: ") and "cap.npz" in line
        (tmp_path / "cap.npz").write_bytes(b"")
        cfg = parse_config(doc, base_dir=tmp_path)
        assert cfg.device("tower").daq.capture == str(tmp_path / "cap.npz")

    @pytest.mark.parametrize(
        "kind, change, key, words",
        [
            ("cell", {"unit": "lbs."}, "devices.cell.unit", "must be one of lbf"),
            ("cell", {"capacity_n": -1.0}, "devices.cell.capacity_n", "> 0"),
            ("cell", {"safe_overload": 0.5}, "devices.cell.safe_overload", ">= 1"),
            ("cell", {"table": [[1, 2]]}, "devices.cell.table", "at least two pairs"),
            ("cell", {"table": "x"}, "devices.cell.table", "[number, value] pairs"),
            ("cell", {"table": [[0, 0], [1, 1]], "scale": 2.0}, "devices.cell.table",
             "not both"),
            ("cell", {"pattern": "(?P<val>\\d+)"}, "devices.cell.pattern", "no group named"),
            ("cell", {"unit_columns": [9, 12]}, "devices.cell.unit_columns", "value_columns"),
            ("cell", {"value_columns": [5, 2]}, "devices.cell.value_columns", "start < end"),
            ("cell", {"discipline": True}, "devices.cell.discipline", "cannot discipline"),
            ("cell", {"units": "N"}, "devices.cell.units", "did you mean unit?"),
            ("cell", {"topic": "/wind/3m/speed"}, "devices.cell.topic", "datas.WindSpeed"),
            ("tower", {"backend": "pmd1208"}, "devices.tower.backend", "did you mean pmd1208fs"),
            ("tower", {"rate_hz": 10000.0}, "devices.tower.rate_hz", "beyond the DAQ's 50000"),
            ("tower", {"rate_hz": 10.0}, "devices.tower.rate_hz", ">= 20 Hz"),
            ("tower", {"mode": "diff"}, "devices.tower.mode", "single_ended or differential"),
            ("tower", {"declination_deg": 200.0}, "devices.tower.declination_deg", "<= 180"),
            ("tower", {"url": "/dev/ttyS1"}, "devices.tower.url", "unknown key"),
            ("tower", {"capture": "x.npz"}, "devices.tower.capture", "only the fake backend"),
            ("tower", {"block_s": 0.001}, "devices.tower.block_s", ">= 0.01"),
            ("tower", {"watchdog_s": 0.05}, "devices.tower.watchdog_s", "longer than block_s"),
            ("tower", {"anemometers": []}, "devices.tower.anemometers", "non-empty list"),
            ("tower", {"anemometers": [{"height_m": 3.0, "speed_channel": 0}]},
             "devices.tower.anemometers[0].direction_channel", "is required"),
            ("tower", {"anemometers": [{"height_m": 3.0, "speed_channel": 0,
                                        "direction_channel": 9}]},
             "devices.tower.anemometers[0].direction_channel", "does not exist"),
            ("tower", {"anemometers": [{"height_m": 3.0, "speed_channel": 0,
                                        "direction_channel": 1, "vane_ofset_deg": 3.0}]},
             "devices.tower.anemometers[0].vane_ofset_deg", "did you mean vane_offset_deg"),
            ("tower", {"mode": "differential", "pps_channel": 6}, "devices.tower.pps_channel",
             "does not exist"),
        ],
    )  # fmt: skip
    def test_typos_and_impossible_values_are_one_line_each(self, kind, change, key, words):
        doc = self.cell(**change) if kind == "cell" else self.tower(**change)
        errs = errors_of(doc)
        assert any(e.startswith(f"FIELD.toml: {key}: ") and words in e for e in errs), errs
        assert all("\n" not in e for e in errs)

    def test_two_anemometers_on_one_input_or_height(self):
        anems = [
            {"height_m": 3.0, "speed_channel": 0, "direction_channel": 1},
            {"height_m": 3.0, "speed_channel": 1, "direction_channel": 2},
        ]
        errs = errors_of(self.tower(anemometers=anems))
        assert any("anemometers[1].height_m: 3 m is already anemometers[0]" in e for e in errs)
        assert any(
            "anemometers[1].speed_channel: input 1 is already anemometers[0].direction_channel" in e
            for e in errs
        )

    def test_two_towers_cannot_write_the_same_wind_topics(self):
        doc = self.tower()
        doc["devices"]["mast"] = {"type": "daq", "backend": "uldaq"}
        errs = errors_of(doc)
        assert any(
            e.startswith("FIELD.toml: devices.mast.anemometers[0].height_m: /wind/3m/speed is")
            for e in errs
        )


class TestErrors:
    def test_unknown_device_type_names_the_key_and_the_known_ones(self):
        (line,) = errors_of(with_(base__type="novatell"))
        assert line.startswith("FIELD.toml: devices.base.type: unknown device type 'novatell'")
        assert "did you mean novatel" in line and "line" in line

    def test_typo_in_a_key_suggests_the_right_one(self):
        (line,) = errors_of(with_(base__watchdog=3.0))
        assert line == "FIELD.toml: devices.base.watchdog: unknown key (did you mean watchdog_s?)"

    @pytest.mark.parametrize(
        "change, key, words",
        [
            ({"base__baud": -5}, "devices.base.baud", "must be an integer >= 50"),
            ({"base__baud": 9600.5}, "devices.base.baud", "must be an integer"),
            ({"base__watchdog_s": 0.0}, "devices.base.watchdog_s", "> 0"),
            ({"base__url": "tcp://1.2.3.4:5"}, "devices.base.url", "unknown URL scheme 'tcp'"),
            ({"base__url": "socket://host"}, "devices.base.url", "socket://HOST:PORT"),
            ({"base__commands": "LOG X"}, "devices.base.commands", "a list of strings"),
            ({"site__base_lat_deg": 95.0}, "site.base_lat_deg", "<= 90"),
            ({"output__path": "x/{nme}.mcap"}, "output.path", "unknown placeholder {nme}"),
            ({"output__path": "x.bin"}, "output.path", "must name an .mcap file"),
            ({"output__flush_interval_s": 60.0}, "output.flush_interval_s", "<= 10"),
            ({"clock__window_s": -1.0}, "clock.window_s", "> 0"),
            ({"clock__windw_s": 60.0}, "clock.windw_s", "did you mean window_s"),
            ({"recorder__queue_size": 0}, "recorder.queue_size", ">= 1"),
            ({"flight__date": "4/11/2004"}, "flight.date", "ISO date"),
        ],
    )
    def test_impossible_values_are_one_line_each(self, change, key, words):
        (line,) = errors_of(with_(**change))
        assert line.startswith(f"FIELD.toml: {key}: ") and words in line, line

    def test_every_error_is_reported_at_once(self):
        errs = errors_of(with_(base__type="gps", base__baud=0, site__base_lon_deg="x"))
        assert len(errs) == 3
        assert [e.split(": ")[1] for e in errs] == [
            "site.base_lon_deg",
            "devices.base.type",
            "devices.base.baud",
        ]

    def test_topics_follow_the_contract(self):
        doc = with_()
        doc["devices"]["cell"] = {
            "type": "line",
            "url": "/dev/ttyS1",
            "topic": "/loadcell/tension",
            "schema": "datas.WindSpeed",
            "value_field": "speed_mps",
        }
        (line,) = errors_of(doc)
        assert "devices.cell.topic" in line and "datas.Tension" in line

    def test_two_devices_on_one_port(self):
        doc = with_()
        doc["devices"]["rover"] = {"type": "novatel", "url": "/dev/ttyS0", "clock_path": "r"}
        (line,) = errors_of(doc)
        assert line.startswith(
            "FIELD.toml: devices.rover.url: /dev/ttyS0 is already opened by base"
        )

    def test_a_host_stamped_device_needs_a_path_of_known_latency(self):
        doc = with_()
        doc["devices"]["cell"] = {
            "type": "line",
            "url": "/dev/ttyS1",
            "topic": "/loadcell/tension",
            "schema": "datas.Tension",
            "value_field": "tension_n",
            "clock_path": "wlan",
        }
        (line,) = errors_of(doc)
        assert line.startswith("FIELD.toml: devices.cell.clock_path: 'wlan' is neither")
        doc["clock"] = {"path_latency_ms": {"wlan": 20.0}}
        assert parse_config(doc).device("cell").clock_path == "wlan"

    def test_the_reference_path_must_be_a_gnss_device(self):
        (line,) = errors_of(with_(clock__reference_path="rover"))
        assert line.startswith("FIELD.toml: clock.reference_path: 'rover'")

    def test_missing_tables(self):
        errs = errors_of({"flight": {"name": "x"}})
        assert any(e.startswith("FIELD.toml: site:") for e in errs)
        assert any(e.startswith("FIELD.toml: devices:") for e in errs)

    def test_missing_file_and_bad_toml(self, tmp_path):
        with pytest.raises(ConfigError, match="no such configuration file"):
            load_config(tmp_path / "nope.toml")
        bad = tmp_path / "bad.toml"
        bad.write_text("[flight\nname = 1")
        with pytest.raises(ConfigError, match="not valid TOML"):
            load_config(bad)

    def test_the_command_line_prints_every_error_on_one_line(self, tmp_path, capsys):
        bad = tmp_path / "FIELD.toml"
        bad.write_text(
            '[flight]\nname = "x"\n[site]\nbase_lat_deg = 1.0\nbase_lon_deg = 2.0\n'
            'base_height_m = 3.0\n[devices.base]\ntype = "novatel"\nurl = "/dev/ttyS0"\n'
            "baud = -1\nwatchdg_s = 2.0\n"
        )
        assert main(["acquire", "--config", str(bad)]) == 1
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1, err  # every problem, on one line naming the file once
        head = f"datas: error: {bad}: 2 configuration errors: "
        assert err[0].startswith(head + "devices.base.watchdg_s: unknown key"), err
        assert "; devices.base.baud: must be an integer" in err[0] and err[0].count(str(bad)) == 1
