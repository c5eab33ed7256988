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
        assert cfg.device_names == ("base", "rover")  # the load cell is a disabled placeholder
        base, rover = cfg.devices
        assert base.url == "/dev/ttyS0" and base.baud == 115200 and base.discipline
        assert rover.url.startswith("socket://") and rover.clock_path == "rover"
        assert rover.nominal_period_s == 0.1 and rover.watchdog_s == 2.0
        assert "LOG COM1 BESTPOSB ONTIME 0.1" in rover.commands
        assert base.topic == "/gnss/base/position" and rover.topic == "/gnss/rover/position"
        assert cfg.clock.reference_path == "base"
        assert cfg.output.base_dir == FIELD.parent
        assert cfg.site.antenna_to_cg_m == -1.23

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

    def test_the_command_line_prints_one_line_per_error(self, tmp_path, capsys):
        bad = tmp_path / "FIELD.toml"
        bad.write_text(
            '[flight]\nname = "x"\n[site]\nbase_lat_deg = 1.0\nbase_lon_deg = 2.0\n'
            'base_height_m = 3.0\n[devices.base]\ntype = "novatel"\nurl = "/dev/ttyS0"\n'
            "baud = -1\nwatchdg_s = 2.0\n"
        )
        assert main(["acquire", "--config", str(bad)]) == 1
        err = capsys.readouterr().err.splitlines()
        assert err[0] == "datas: error: 2 configuration errors:"
        assert err[1].strip().startswith(f"{bad}: devices.base.watchdg_s: unknown key")
        assert err[2].strip().startswith(f"{bad}: devices.base.baud: must be an integer")
