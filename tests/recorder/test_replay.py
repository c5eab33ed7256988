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
from tests.recorder.conftest import GNSS_DEMO, ROOT, paced

SPEED = paced(5.0)  # every ms of scheduling delay is 5 ms of fixture time: host stamps stay sharp,
# on a slow machine too (at 10x a 2-3 ms read latency there broke the 20 ms median)


@pytest.fixture(scope="module")
def replayed(tmp_path_factory):
    """`datas replay fixtures/gnss-demo --speed SPEED` (5x, paced to the machine; as a separate
    process) and its output."""
    out = tmp_path_factory.mktemp("replay") / "gnss-demo.mcap"
    r = subprocess.run(
        [sys.executable, "-m", "datas.recorder", "replay", str(GNSS_DEMO), "--speed", str(SPEED),
         "-o", str(out), "--no-status"],
        capture_output=True, text=True, cwd=ROOT, timeout=600,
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
        assert "loadcell: 705/705 tension readings on /loadcell/tension [ok]" in r.stdout
        for h in (3, 5, 10):
            assert f"tower {h} m: 703 speeds, 70 directions [ok]" in r.stdout
        assert "datas check: ok" in r.stdout
        report = check_flight(out)
        assert report.ok, report.violations

    def test_every_gnss_message_is_there_stamped_with_its_receiver_gpst(self, replayed, gnss_demo):
        _, out = replayed
        for dev in (gnss_demo.device("base"), gnss_demo.device("rover")):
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
            # + the replies to its start-up commands (the load cell has none)
            assert data.endswith(dev.data) and head == b"<OK\r\n[COM1]" * len(dev.commands)
            ends = np.cumsum(dev.lengths)
            pos, err = 0, []
            for g, b in raw:
                pos += len(b)
                if pos > len(head):
                    k = int(np.searchsorted(ends, pos - len(head)))
                    err.append((g - fx.arrival_origin_gpst_ns - int(dev.arrival_ns[k])) / 1e6)
            # host arrival -> GPST by the disciplined clock, against the generator's truth (ms;
            # at 5x a millisecond of scheduling delay is 5 ms of fixture time, and the test
            # machine may be busy)
            assert abs(np.median(err)) < 20 and np.percentile(np.abs(err), 75) < 150, dev.name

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

    def test_tension_in_newtons_with_the_raw_text_stamped_in_gpst(self, replayed, gnss_demo):
        _, out = replayed
        truth = np.loadtxt(gnss_demo.truth_path("tension"), delimiter=",", skiprows=1)
        msgs = [(m.log_time - GPS_EPOCH_POSIX_NS, json.loads(m.data), m.publish_time)
                for m in iter_raw_messages(out, {"/loadcell/tension"})]  # fmt: skip
        assert len(msgs) == len(truth) == 705  # every line but the banner and the garbled one
        msgs.sort(key=lambda x: (x[2], x[0]))  # in stream order: by arrival
        origin = gnss_demo.arrival_origin_gpst_ns
        t = np.array([(g - origin) / 1e9 for g, _, _ in msgs])
        value = np.array([p["tension_n"] for _, p, _ in msgs])
        raw = [p["raw"] for _, p, _ in msgs]
        assert all(r.endswith(" lbf") and r.startswith("+00") for r in raw)
        np.testing.assert_allclose(value, [float(r[:-4]) * 4.4482216152605 for r in raw])
        # in newtons, within the SY016's 0.01 lbf steps of the simulated tension
        assert np.abs(value - truth[:, 1]).max() <= 0.005 * 4.4482216152605 + 1e-9
        assert not any(p["overload"] for _, p, _ in msgs)
        # stamped in GPST: arrival less the bridge latency learned from the rover's logs, less
        # the serial time; lines held in a WLAN stall (or by a busy test machine: at 10x a ms
        # of delay is 10 ms) are late
        err_ms = (t - truth[:, 0]) * 1e3
        assert abs(np.median(err_ms)) < 40 and np.percentile(np.abs(err_ms), 75) < 150
        assert err_ms.min() > -100  # never much early
        f = read_flight(out)
        assert f.topics["/diagnostics/loadcell"].iloc[-1]["bad_frames"] == 2  # kept on /raw

    def test_three_anemometers_speed_and_direction_against_the_truth(self, replayed, gnss_demo):
        _, out = replayed
        from datas.recorder.replay import compare_wind

        res = {w.height_m: w for w in compare_wind(out, gnss_demo)}
        assert sorted(res) == [3.0, 5.0, 10.0]
        for h, w in res.items():
            assert w.ok and w.speeds == 703 and w.directions == 70, w
            assert w.speed_gap_s == 0 and w.direction_gap_s == 0
            assert w.speed_error_mps < 0.1 and w.direction_error_deg < 2.0, (h, w)
            assert w.stamp_error_ms[0] < 10, w  # median, ms
        for h in (3, 5, 10):
            speeds = [json.loads(m.data) for m in iter_raw_messages(out, {f"/wind/{h}m/speed"})]
            assert all(p["height_m"] == h and p["interval_s"] == pytest.approx(0.2)
                       for p in speeds)  # fmt: skip
            dirs = [json.loads(m.data) for m in iter_raw_messages(out, {f"/wind/{h}m/direction"})]
            assert all(0 <= p["direction_deg"] < 360 for p in dirs)
            mean = np.degrees(np.angle(np.mean(np.exp(1j * np.radians(
                [p["direction_deg"] for p in dirs])))))  # fmt: skip
            assert abs(mean - 76.95) < 10  # from true north, offsets and declination removed

    def test_voltage_blocks_are_stamped_with_their_first_sample(self, replayed, gnss_demo):
        _, out = replayed
        from datas.recorder.replay import daq_stamp_errors_ms

        e = daq_stamp_errors_ms(out, gnss_demo, "tower")
        assert len(e) == 1411  # 42301 scans in 0.1 s blocks
        # the DAQ's crystal runs 40 ppm fast (5.6 ms over the flight): its drift is learned
        assert abs(np.median(e)) < 5 and np.percentile(np.abs(e), 90) < 30
        first = next(iter_raw_messages(out, {"/daq/tower/voltages"}))
        p = json.loads(first.data)
        assert p["channels"] == ["ws_3m", "wd_3m", "ws_5m", "wd_5m", "ws_10m", "wd_10m"]
        assert p["rate_hz"] == 300.0 and np.shape(p["volts"]) == (6, 30)
        np.testing.assert_allclose(p["volts"], gnss_demo.daq("tower").capture.volts[:, :30])

    def test_a_flight_files_raw_topics_are_a_fixture(self, replayed, gnss_demo):
        _, out = replayed
        fx = load_fixture(out)
        for dev in gnss_demo.devices:
            again = fx.device(dev.name)
            assert again.kind == dev.kind and again.data.endswith(dev.data)
            assert again.commands == dev.commands
            assert len(expected_positions(again)) == len(expected_positions(dev))


def test_faults_lose_only_what_is_inside_the_outages(tmp_path, gnss_demo):
    """An unplugged serial port, dropped and silent TCP links (the rover and the load cell
    through the SeriaLan), corrupt bytes and an unplugged DAQ: only the readings whose bytes
    or samples the faults touched are missing, and they are counted."""
    res = replay(
        GNSS_DEMO, tmp_path / "faults.mcap", speed=paced(10.0), faults=parse_faults(DEFAULT_FAULTS)
    )
    assert res.check_ok, res.violations
    assert res.ok, [x for x in (*res.devices, *res.tension, *res.wind) if not x.ok] or res.recorder
    base, rover = res.devices
    for d in res.devices:
        assert d.ok, d
        assert d.missing_outside_outages == 0 and d.stamp_errors == 0 and d.extra == 0
        assert d.missing == d.affected - d.recorded_affected and d.missing > 0
    kinds = {(o.device, o.kind): o for o in res.outages}
    assert set(kinds) == {("base", "unplug"), ("rover", "drop"), ("rover", "silence"),
                          ("rover", "corrupt"), ("loadcell", "silence"), ("loadcell", "drop"),
                          ("tower", "unplug")}  # fmt: skip
    assert all(o.end_s is not None for o in res.outages)
    assert kinds[("base", "unplug")].resume_s >= 3.0  # unplugged for 3 s
    assert 2.0 <= kinds[("tower", "unplug")].resume_s < 5.0  # unplugged for 2 s
    assert len(kinds[("rover", "corrupt")].corrupted) == 5
    assert base.reconnects == 1 and rover.reconnects == 2
    assert rover.bad_frames >= 5 and rover.dropped == 0
    (cell,) = res.tension
    assert cell.ok and cell.missing == cell.affected > 0 and cell.reconnects == 2, cell
    assert cell.value_error_n < 0.023
    unplug = kinds[("tower", "unplug")]
    # the samples the DAQ never handed over: from the last block taken before the unplug (at
    # 20x on a busy machine the reader may be a few blocks behind, and those die with the
    # scan, as in a real device's FIFO) to the first block of the scan after it
    rate = gnss_demo.daq("tower").rate_hz
    tower_lost_s = sum(b - a for a, b in unplug.lost) / rate
    print(f"tower unplug: {tower_lost_s:.2f} s of samples lost, resumed {unplug.resume_s:.2f} s "
          "after the unplug")  # fmt: skip
    assert unplug.lost and unplug.resume_s <= tower_lost_s + 1.0
    for w in res.wind:
        assert w.ok, w  # nothing lost outside the unplug
        # 5 Hz speeds, 0.5 Hz directions: lost only where the samples were (and the interval
        # that straddles each end), none the recorder received
        assert 0 < w.speeds_lost <= 5 * tower_lost_s + 2, (w, tower_lost_s)
        assert w.directions_lost <= 0.5 * tower_lost_s + 2, (w, tower_lost_s)
        assert w.speed_error_mps < 0.1 and w.direction_error_deg < 2.0
    f = read_flight(tmp_path / "faults.mcap")
    last = f.topics["/diagnostics/rover"].iloc[-1]
    assert last["reconnects"] == 2 and last["bad_frames"] == rover.bad_frames
    gaps = f.topics["/diagnostics/rover"]["last_gap_s"].dropna()
    assert gaps.max() > 0.5  # the gap is recorded
    for o in res.outages:
        print(f"{o.device} {o.kind} at {o.start_s:.1f} s: resumed after {o.resume_s:.2f} s")


def test_a_reading_stamped_late_by_a_stalled_host_is_matched_at_replay_speed(tmp_path):
    """A host stall of 0.8 s at 25x stamps a load-cell line 20 s of fixture time late: at
    that speed it is still the same line (not one lost and one extra), at 1x it is not."""
    from mcap.writer import Writer

    from datas.recorder.replay import _match_in_time, _match_window_s

    def flight(scale: float):
        path = tmp_path / f"x{scale:g}.mcap"
        with open(path, "wb") as f:
            w = Writer(f)
            w.start()
            w.add_metadata("datas.recorder", {"time_scale": repr(scale)})
            w.finish()
        return path

    exp_keys = ["+0101.2", "+0101.3", "+0101.2", "+0101.4"]
    exp_t = np.array([0.0, 0.2, 30.0, 30.2])
    rec_keys = ["+0101.2", "+0101.3", "+0101.4"]
    rec_t = [0.01, 20.2, 30.21]  # the second line came 20 s late
    fast = _match_in_time(exp_keys, exp_t, rec_keys, rec_t, _match_window_s(flight(25.0)))
    assert fast == [(0, 0), (1, 1), (3, 2)]
    slow = _match_in_time(exp_keys, exp_t, rec_keys, rec_t, _match_window_s(flight(1.0)))
    assert slow == [(0, 0), (3, 2)]


def test_a_burst_of_late_stamps_is_matched_in_stream_order():
    """After a host stall the queued lines are stamped late together: the first is nearer in
    time to a later line of its text (here one lost in an outage) than to its own, but it
    came before the next line in the stream, so it is its own (nothing lost outside the
    outage, nothing extra)."""
    from datas.recorder.replay import _match_in_time

    exp_keys = ["+0101.2", "+0101.3", "+0101.2", "+0101.4", "+0101.5"]
    exp_t = np.array([0.0, 0.2, 8.0, 20.0, 20.2])  # the line at 8 s is lost
    rec_keys = ["+0101.2", "+0101.3", "+0101.4", "+0101.5"]
    rec_t = [7.9, 7.95, 20.0, 20.2]  # the first two stamped 7.9 s late
    pairs = _match_in_time(exp_keys, exp_t, rec_keys, rec_t, 30.0)
    assert pairs == [(0, 0), (1, 1), (3, 2), (4, 3)]
