"""``datas replay``: the bundled fixture through the real recorder, with and without faults."""

from __future__ import annotations

import base64
import json
import subprocess
import sys

import numpy as np
import pytest

from datas.drivers.fake import parse_faults
from datas.fixtures_format import load_fixture
from datas.flight import check_flight, iter_raw_messages, read_flight
from datas.gpstime import GPS_EPOCH_POSIX_NS, week_tow_to_gpst_ns
from datas.recorder.replay import DEFAULT_FAULTS, expected_positions, replay
from tests.recorder.conftest import GNSS_DEMO, ROOT

SPEED = 25.0


@pytest.fixture(scope="module")
def replayed(tmp_path_factory):
    """`datas replay fixtures/gnss-demo --speed 25` (as a separate process) and its output."""
    out = tmp_path_factory.mktemp("replay") / "gnss-demo.mcap"
    r = subprocess.run(
        [sys.executable, "-m", "datas.recorder", "replay", str(GNSS_DEMO), "--speed", str(SPEED),
         "-o", str(out), "--no-status"],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    return r, out


def positions(path, topic):
    out = []
    for m in iter_raw_messages(path, {topic}):
        p = json.loads(m.data)
        out.append(
            (week_tow_to_gpst_ns(p["gps_week"], p["tow_s"]), m.log_time - GPS_EPOCH_POSIX_NS)
        )
    return out


class TestReplay:
    def test_the_command_succeeds_and_datas_check_passes(self, replayed):
        r, out = replayed
        assert r.returncode == 0, r.stderr
        assert "base: 140/140 positions recorded on /gnss/base/position [ok]" in r.stdout
        assert "rover: 1400/1400 positions recorded on /gnss/rover/position [ok]" in r.stdout
        assert "datas check: ok" in r.stdout
        report = check_flight(out)
        assert report.ok, report.violations

    def test_every_gnss_message_is_there_stamped_with_its_receiver_gpst(self, replayed, gnss_demo):
        _, out = replayed
        for dev in gnss_demo.devices:
            want = [week_tow_to_gpst_ns(p.gps_week, p.tow_s) for p in expected_positions(dev)]
            got = positions(out, f"/gnss/{dev.name}/position")
            assert len(got) == len(want) == {"base": 140, "rover": 1400}[dev.name]
            assert sorted(g for g, _ in got) == sorted(want)  # the fixture's own frames
            assert all(g == log for g, log in got)  # log time = GPST of the reading

    def test_every_byte_is_on_raw_and_stamped_near_its_true_arrival(self, replayed, gnss_demo):
        _, out = replayed
        fx = gnss_demo
        for dev in fx.devices:
            raw = [(m.gpst_ns, base64.b64decode(json.loads(m.data)["data_b64"]))
                   for m in iter_raw_messages(out, {f"/raw/{dev.name}"})]  # fmt: skip
            data = b"".join(b for _, b in raw)
            head = data[: len(data) - len(dev.data)]
            assert data.endswith(dev.data) and head == b"<OK\r\n[COM1]" * 3  # + command replies
            ends = np.cumsum(dev.lengths)
            pos, err = 0, []
            for g, b in raw:
                pos += len(b)
                if pos > len(head):
                    k = int(np.searchsorted(ends, pos - len(head)))
                    err.append((g - fx.arrival_origin_gpst_ns - int(dev.arrival_ns[k])) / 1e6)
            # host arrival -> GPST by the disciplined clock, against the generator's truth (ms;
            # at 25x a millisecond of scheduling delay is 25 ms of fixture time)
            assert abs(np.median(err)) < 20 and np.percentile(np.abs(err), 90) < 150

    def test_events_diagnostics_and_time_record(self, replayed, gnss_demo):
        _, out = replayed
        f = read_flight(out)
        origin = gnss_demo.arrival_origin_gpst_ns
        ev = f.topics["/events"]
        assert list(ev["kind"]) == [e.kind for e in gnss_demo.events]
        t_ev = (ev.index.asi8 - GPS_EPOCH_POSIX_NS - origin) / 1e9
        assert t_ev == pytest.approx([e.at_s for e in gnss_demo.events], abs=0.1)
        for name in ("base", "rover"):
            d = f.topics[f"/diagnostics/{name}"]
            span = (d.index.asi8[-1] - d.index.asi8[0]) / 1e9
            assert len(d) >= 0.9 * span and span > 130  # 1 Hz over the stream
            last = d.iloc[-1]
            assert last["bad_frames"] == 0 and last["reconnects"] == 0 and last["dropped"] == 0
        assert f.topics["/diagnostics/rover"].iloc[-1]["messages"] == 1400 + 140  # + RANGE
        assert f.metadata["datas.time"]["leap_seconds"] == "13"
        assert "uncertainty" in f.metadata["datas.time"]["clock"]
        assert f.metadata["datas.recorder"]["rover.kind"] == "tcp"

    def test_a_flight_files_raw_topics_are_a_fixture(self, replayed, gnss_demo):
        _, out = replayed
        fx = load_fixture(out)
        for dev in gnss_demo.devices:
            again = fx.device(dev.name)
            assert again.kind == dev.kind and again.data.endswith(dev.data)
            assert again.commands == dev.commands
            assert len(expected_positions(again)) == len(expected_positions(dev))


def test_faults_lose_only_what_is_inside_the_outages(tmp_path, gnss_demo):
    """An unplugged serial port, a dropped TCP link, a silent TCP link and corrupt bytes: only
    the readings whose bytes the faults touched are missing, and they are counted."""
    res = replay(
        GNSS_DEMO, tmp_path / "faults.mcap", speed=20.0, faults=parse_faults(DEFAULT_FAULTS)
    )
    assert res.check_ok, res.violations
    base, rover = res.devices
    for d in res.devices:
        assert d.ok, d
        assert d.missing_outside_outages == 0 and d.stamp_errors == 0 and d.extra == 0
        assert d.missing == d.affected - d.recorded_affected and d.missing > 0
    kinds = {(o.device, o.kind): o for o in res.outages}
    assert set(kinds) == {("base", "unplug"), ("rover", "drop"), ("rover", "silence"),
                          ("rover", "corrupt")}  # fmt: skip
    assert all(o.end_s is not None for o in res.outages)
    assert kinds[("base", "unplug")].resume_s >= 3.0  # unplugged for 3 s
    assert len(kinds[("rover", "corrupt")].corrupted) == 5
    assert base.reconnects == 1 and rover.reconnects == 2
    assert rover.bad_frames >= 5 and rover.dropped == 0
    f = read_flight(tmp_path / "faults.mcap")
    last = f.topics["/diagnostics/rover"].iloc[-1]
    assert last["reconnects"] == 2 and last["bad_frames"] == rover.bad_frames
    gaps = f.topics["/diagnostics/rover"]["last_gap_s"].dropna()
    assert gaps.max() > 0.5  # the gap is recorded
    for o in res.outages:
        print(f"{o.device} {o.kind} at {o.start_s:.1f} s: resumed after {o.resume_s:.2f} s")
