"""The command-line handlers: acquire, replay, event; and the status screen."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import pytest
from rich.console import Console

from datas.drivers.fake import ScriptedTransport
from datas.drivers.novatel_encode import encode_bestpos
from datas.errors import ConfigError, DatasError
from datas.flight import iter_raw_messages, read_flight
from datas.recorder.cli import add_acquire, add_event, add_replay, main
from datas.recorder.config import dump_config, parse_config
from datas.recorder.daemon import Recorder
from datas.recorder.events import make_event, send_event
from datas.recorder.replay import DEFAULT_FAULTS
from datas.recorder.status import render_status
from tests.recorder.conftest import ROOT


def config(tmp_path, url="loop://"):
    return parse_config(
        {
            "flight": {"name": "cli", "date": "2004-11-04"},
            "site": {"base_lat_deg": 45.4, "base_lon_deg": -73.9, "base_height_m": 30.0},
            "output": {"path": str(tmp_path / "flights" / "{name}.mcap")},
            "recorder": {"diagnostics_period_s": 0.2},
            "devices": {"base": {"type": "novatel", "url": url, "watchdog_s": 60.0}},
        }
    )


def frames(n):
    return [encode_bestpos(1295, 399613.0 + k, 45.4, -73.9, 40.0, 1.1, 0.9, 2.2, num_sats=8)
            for k in range(n)]  # fmt: skip


def test_handlers_register_like_datas_cli():
    parser = argparse.ArgumentParser(prog="datas")
    sub = parser.add_subparsers(dest="command")
    for add in (add_acquire, add_replay, add_event):
        add(sub)
    a = parser.parse_args(["acquire", "--config", "FIELD.toml", "--no-status"])
    assert a.no_status and callable(a.handler)
    r = parser.parse_args(["replay", "fixtures/gnss-demo", "--speed", "10", "--faults"])
    assert r.speed == 10.0 and r.faults == DEFAULT_FAULTS and callable(r.handler)
    e = parser.parse_args(["event", "tether_length", "30"])
    assert (e.kind, e.arg) == ("tether_length", "30") and callable(e.handler)


def test_acquire_for_a_while(tmp_path, capsys):
    path = tmp_path / "FIELD.toml"
    path.write_text(dump_config(config(tmp_path)))
    assert main(["acquire", "--config", str(path), "--no-status", "--duration", "0.8"]) == 0
    out = capsys.readouterr()
    flight = tmp_path / "flights" / "cli.mcap"
    assert f"{flight}: " in out.out and "base: 0 readings" in out.out
    f = read_flight(flight)
    assert not f.truncated and len(f.topics["/diagnostics/base"]) >= 2
    assert (tmp_path / "flights" / "cli.log").read_text().count("recording cli") == 1
    # a flight is never overwritten
    assert main(["acquire", "--config", str(path), "--no-status", "--duration", "0.5"]) == 1
    assert "exists; a flight is never overwritten" in capsys.readouterr().err


def test_operator_events_from_another_shell(tmp_path, capsys):
    cfg = config(tmp_path)
    (tmp_path / "FIELD.toml").write_text(dump_config(cfg))
    t = ScriptedTransport(frames(3))
    rec = Recorder(cfg, opener=lambda url, baud: t)
    rec.start()
    try:
        folder = rec.path.parent
        r = subprocess.run(
            [sys.executable, "-m", "datas.recorder", "event", "tether_length", "30",
             "--dir", str(folder)],
            capture_output=True, text=True, cwd=ROOT, timeout=60,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        assert r.stdout.startswith("event tether_length 30 sent to the recorder of")
        assert main(["event", "winch", "out", "--config", str(tmp_path / "FIELD.toml")]) == 0
        assert main(["event", "tether_length", "thirty", "--dir", str(folder)]) == 1
        assert "tether_length needs a length in metres" in capsys.readouterr().err
        time.sleep(0.5)
    finally:
        rec.stop()
    events = [json.loads(m.data) for m in iter_raw_messages(rec.path, {"/events"})]
    assert [(e["kind"], e["value"], e["text"]) for e in events] == [
        ("tether_length", 30.0, ""),
        ("winch", None, "out"),
    ]
    with pytest.raises(DatasError, match="no recorder is running"):
        send_event(folder, make_event("note", "late"))


def test_event_arguments_are_checked():
    assert make_event("note", "balloon", "drifting").text == "balloon drifting"
    assert make_event("note", "12.5").value == 12.5
    for kind, arg in (("tether_length", "-3"), ("winch", "sideways"), ("Tether", "3")):
        with pytest.raises(ConfigError):
            make_event(kind, arg)


def test_status_screen(tmp_path):
    t = ScriptedTransport(frames(5), interval=0.01)
    rec = Recorder(config(tmp_path), opener=lambda url, baud: t)
    rec.start()
    try:
        deadline = time.monotonic() + 5
        while rec.status().devices[0].messages < 5 and time.monotonic() < deadline:
            time.sleep(0.02)
        st = rec.status()
    finally:
        rec.stop()
    console = Console(record=True, width=200)
    console.print(render_status(st, ["12:00:00 INFO a log line"]))
    text = console.export_text()
    for words in ("base", "up", "45.400000 -73.900000", "clock:", "disk free", "a log line"):
        assert words in text, text
