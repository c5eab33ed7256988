"""The live sink of `datas acquire --view`: never blocks the caller, counts what it drops."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
import rerun as rr
import rerun_cli

from datas.flight import iter_raw_messages, read_flight
from datas.view import (
    LiveViewOptions,
    LiveViewSink,
    ViewTarget,
    new_recording,
    paths,
    view_flight,
)
from datas.view.live import shown_topic
from tests.view.conftest import FIXTURE, listening, rrd_rows
from tests.view.synthetic import write_synthetic

T0 = 783_615_613 * 10**9  # GPST ns of the fixture's start


def closed_port_url() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"rerun+http://127.0.0.1:{port}/proxy"  # nobody listens there any more


def tension(k: int) -> tuple[str, int, dict]:
    return "/loadcell/tension", T0 + k * 200_000_000, {"tension_n": 150.0 + k % 7, "raw": ""}


class BlockingRecording:
    """A viewer that hangs: every call waits until ``release`` is set."""

    def __init__(self) -> None:
        self.release = threading.Event()
        self.calls = 0

    def _wait(self) -> None:
        self.calls += 1
        self.release.wait(30.0)

    def log(self, entity_path, entity, *extra, static=False):
        self._wait()

    def send_columns(self, entity_path, indexes, columns):
        self._wait()

    def flush(self, *, timeout_sec=1e38):
        self._wait()


class SleepyRecording(BlockingRecording):
    """A slow viewer: every call takes ``delay_s``; remembers the rows it was sent."""

    def __init__(self, delay_s: float) -> None:
        super().__init__()
        self.delay_s = delay_s
        self.rows: dict[str, int] = {}

    def _wait(self) -> None:
        self.calls += 1
        time.sleep(self.delay_s)

    def send_columns(self, entity_path, indexes, columns):
        self._wait()
        (index,) = indexes
        n = len(index.as_arrow_array())
        self.rows[entity_path] = self.rows.get(entity_path, 0) + n


def submit_all(sink: LiveViewSink, readings) -> np.ndarray:
    """Submit every reading; the time each submit took (s)."""
    took = np.empty(len(readings))
    for i, (topic, t, payload) in enumerate(readings):
        a = time.perf_counter()
        sink.submit(topic, t, payload)
        took[i] = time.perf_counter() - a
    return took


def test_replaying_the_fixture_gives_the_same_rows_as_the_file(tmp_path):
    flight = read_flight(FIXTURE)
    readings = sorted(
        ((m.topic, m.gpst_ns, json.loads(m.data)) for m in iter_raw_messages(FIXTURE)),
        key=lambda r: r[1],
    )
    out = tmp_path / "live.rrd"
    sink = LiveViewSink(
        target=ViewTarget(save=out),
        site=flight.site,
        aerostat=flight.aerostat,
        name="flight9 live",
        options=LiveViewOptions(queue_size=len(readings) + 1),
    )
    submit_all(sink, readings)
    assert sink.close(timeout_s=30.0)
    st = sink.stats
    assert st.balanced and st.dropped == 0 and st.errors == 0
    assert st.shown == st.accepted == len(readings)
    rows, _, timelines = rrd_rows(out)
    assert timelines == {paths.TIMELINE}
    assert rows[paths.TENSION] == len(flight.topics["/loadcell/tension"]) > 1000
    assert rows[paths.AEROSTAT] == rows[paths.TETHER] == len(flight.topics["/dgps/rover_enu"])
    assert rows[paths.wind_speed(10.0)] == len(flight.topics["/wind/10m/speed"])
    assert rows[paths.EVENTS] == len(flight.topics["/events"])
    # x, y, z once the live mean wind has a direction (from the first batch with vanes)
    assert 0.8 * rows[paths.AEROSTAT] < rows[paths.position_axis("x")] <= rows[paths.AEROSTAT]
    assert rows[paths.MEAN_WIND] >= 1
    assert len(rr.chunk.RrdReader(out).blueprints()) == 1


def test_live_and_file_views_of_a_flight_agree(tmp_path):
    """Diagnostics, simulator truth, states and events drawn live as from the file."""
    mcap = tmp_path / "syn.mcap"
    write_synthetic(mcap)
    flight = read_flight(mcap)
    view_flight(mcap, ViewTarget(save=tmp_path / "file.rrd"))
    readings = sorted(
        ((m.topic, m.gpst_ns, json.loads(m.data)) for m in iter_raw_messages(mcap)),
        key=lambda r: r[1],
    )
    sink = LiveViewSink(
        target=ViewTarget(save=tmp_path / "live.rrd"),
        site=flight.site,
        aerostat=flight.aerostat,
        heights=(10.0,),
        options=LiveViewOptions(queue_size=len(readings) + 1),
    )
    submit_all(sink, readings)
    assert sink.close(timeout_s=30.0)
    assert sink.stats.balanced and sink.stats.errors == 0
    assert sink.stats.ignored == len(flight.topics["/raw/rover"])
    file_rows, _, _ = rrd_rows(tmp_path / "file.rrd")
    live_rows, _, _ = rrd_rows(tmp_path / "live.rrd")
    # what needs the whole flight (segments, their mean wind and wind frame) differs
    whole = {paths.MEAN_WIND, paths.SEGMENTS, *map(paths.position_axis, paths.POSITION_AXES)}
    assert {e: n for e, n in live_rows.items() if e not in whole} == {
        e: n for e, n in file_rows.items() if e not in whole
    }
    assert live_rows[paths.SIM_TETHER] == len(flight.topics["/sim/truth/tether"])


def test_a_hung_viewer_never_blocks_the_caller_and_drops_are_counted():
    rec = BlockingRecording()
    opts = LiveViewOptions(queue_size=1000, batch_size=100, batch_interval_s=0.01)
    before = listening()
    sink = LiveViewSink(rec, options=opts)
    readings = [tension(k) for k in range(20_000)]
    took = submit_all(sink, readings)
    assert listening() == before  # a stub stream: nothing listens
    # microseconds each, although the viewer never answers
    assert np.percentile(took, 99) < 200e-6, np.percentile(took, 99)
    assert took.max() < 20e-3, took.max()
    st = sink.stats
    assert st.submitted == 20_000 and st.accepted <= opts.queue_size
    assert st.dropped_full == 20_000 - st.accepted > 0
    assert st.shown == 0
    a = time.perf_counter()
    assert not sink.close(timeout_s=0.3)  # the drain thread is stuck in the viewer...
    assert time.perf_counter() - a < 1.0  # ...but close() returns on time
    assert not sink.submit(*tension(0)) and sink.stats.refused_closed == 1
    rec.release.set()  # the viewer wakes up: the thread ends, counting what it dropped
    assert sink.close(timeout_s=10.0)
    st = sink.stats
    assert st.balanced, st
    assert st.dropped_closed + st.dropped_viewer + st.shown == st.accepted


def test_a_slow_viewer_gets_some_updates_and_the_rest_are_counted():
    rec = SleepyRecording(delay_s=0.1)  # about 500 readings/s at most
    sink = LiveViewSink(rec, options=LiveViewOptions(queue_size=300, batch_size=100))
    took = []
    for k in range(40):  # 2 s at 1000 readings/s
        took.append(submit_all(sink, [tension(100 * k + j) for j in range(50)]))
        time.sleep(0.05)
    took = np.concatenate(took)
    assert sink.close(timeout_s=5.0)
    st = sink.stats
    assert st.balanced, st
    assert st.shown > 0 and st.dropped_full > 0
    assert rec.rows[paths.TENSION] == st.shown  # every reading shown is one row
    assert np.percentile(took, 99) < 500e-6, np.percentile(took, 99)


def test_a_stream_pointed_at_nowhere_drops_view_updates():
    rec = new_recording("nowhere")
    rec.connect_grpc(closed_port_url())
    opts = LiveViewOptions(viewer_timeout_s=0.2, retry_s=0.5, batch_interval_s=0.05)
    before = listening()
    sink = LiveViewSink(rec, options=opts)
    took = []
    for k in range(20):  # 2 s
        took.append(submit_all(sink, [tension(100 * k + j) for j in range(100)]))
        time.sleep(0.1)
    took = np.concatenate(took)
    assert sink.close(timeout_s=5.0)
    st = sink.stats
    assert st.balanced, st
    assert not st.viewer_ok and st.last_error.startswith("viewer")
    assert st.dropped_viewer > 0
    assert np.percentile(took, 99) < 500e-6, np.percentile(took, 99)
    assert listening() == before
    rec.disconnect()  # the SDK waits up to 5 s for a viewer that never came


def serve_on(port: int) -> subprocess.Popen:
    """A stand-in viewer: Rerun's own gRPC server (what a viewer hosts) in a process of its
    own, on localhost; returns once it listens."""
    exe = Path(rerun_cli.__file__).parent / "rerun"
    proc = subprocess.Popen(
        [str(exe), "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "RERUN_APP_ONLY": "true"},
    )
    deadline = time.monotonic() + 10.0
    while ("127.0.0.1", port) not in {
        (c.laddr.ip, c.laddr.port)
        for c in psutil.Process(proc.pid).net_connections("inet")
        if c.status == psutil.CONN_LISTEN
    }:
        assert proc.poll() is None and time.monotonic() < deadline, "stand-in viewer did not start"
        time.sleep(0.05)
    return proc


def test_a_viewer_that_closes_and_comes_back():
    url = closed_port_url()
    port = int(url.rsplit(":", 1)[1].split("/")[0])
    viewers = [serve_on(port)]
    opts = LiveViewOptions(viewer_timeout_s=0.3, retry_s=0.3, batch_interval_s=0.05)
    sink = LiveViewSink(target=ViewTarget(connect=url), options=opts)

    def feed(k0: int, seconds: float) -> np.ndarray:
        took = []
        for k in range(int(seconds / 0.05)):
            took.append(submit_all(sink, [tension(k0 + 10 * k + j) for j in range(10)]))
            time.sleep(0.05)
        return np.concatenate(took)

    try:
        took = [feed(0, 1.0)]
        first = sink.stats
        assert first.viewer_ok and first.shown > 150 and first.dropped == 0
        viewers[0].kill()  # the viewer closes...
        viewers[0].wait()
        took.append(feed(10_000, 1.5))
        gone = sink.stats
        assert not gone.viewer_ok and gone.dropped_viewer > 0
        assert url in gone.last_error  # went away, then: no viewer answers
        viewers.append(serve_on(port))  # ...and comes back: the sink reconnects
        took.append(feed(20_000, 1.0))
        deadline = time.monotonic() + 10.0
        while not sink.stats.viewer_ok and time.monotonic() < deadline:
            took.append(feed(30_000, 0.5))
        back = sink.stats
        assert back.viewer_ok and back.shown > gone.shown
    finally:
        closed = sink.close(timeout_s=5.0)
        for v in viewers:
            v.kill()
            v.wait()
    assert closed and sink.stats.balanced, sink.stats
    assert np.percentile(np.concatenate(took), 99) < 500e-6


def test_an_unreachable_viewer_target_costs_the_caller_nothing():
    url = closed_port_url()
    sink = LiveViewSink(target=ViewTarget(connect=url), options=LiveViewOptions(retry_s=0.2))
    took = []
    for k in range(10):
        took.append(submit_all(sink, [tension(100 * k + j) for j in range(100)]))
        time.sleep(0.05)
    assert sink.close(timeout_s=5.0)
    st = sink.stats
    assert st.balanced, st
    assert st.shown == 0 and st.dropped_viewer == st.accepted == 1000
    assert st.last_error == f"no viewer answers at {url}"
    assert np.percentile(np.concatenate(took), 99) < 500e-6


def test_unshown_topics_and_bad_payloads_are_counted():
    rec = SleepyRecording(delay_s=0.0)
    sink = LiveViewSink(rec)
    assert not shown_topic("/raw/rover") and not shown_topic("/daq/pmd/voltages")
    assert not sink.submit("/raw/rover", T0, {"data_b64": ""})
    assert sink.submit("/loadcell/tension", T0, ["not", "a", "mapping"])  # type: ignore[arg-type]
    assert sink.submit(*tension(1))
    assert sink.close(timeout_s=5.0)
    st = sink.stats
    assert st.balanced, st
    assert st.ignored == 1 and st.errors == 1 and st.shown == 1
    assert "/loadcell/tension" in st.last_error


def test_one_of_recording_and_target():
    with pytest.raises(Exception, match="exactly one"):
        LiveViewSink()
