"""``datas acquire --view`` / ``datas replay --view``: the live view runs off the writer, never
slows the recording, and a viewer that blocks drops view updates, never data."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest

from datas.fixtures_format import excerpt, save_fixture
from datas.recorder.replay import replay
from tests.recorder.conftest import ROOT, paced

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="ptys")
rr = pytest.importorskip("rerun")

SPEED = paced(10.0)  # a 0.1 s stall of the host is 1 s of fixture time (at 10x)


class BlockingRecording:
    """A viewer that hangs: every call waits until ``release`` is set."""

    def __init__(self) -> None:
        self.release = threading.Event()
        self.calls = 0

    def _wait(self) -> None:
        self.calls += 1
        self.release.wait(60.0)

    def log(self, entity_path, entity, *extra, static=False):
        self._wait()

    def send_columns(self, entity_path, indexes, columns):
        self._wait()

    def flush(self, *, timeout_sec=1e38):
        self._wait()


class Timed:
    """The sink, timing each of the writer's calls of ``submit``."""

    def __init__(self, sink) -> None:
        self.sink = sink
        self.longest_s = 0.0
        self.calls = 0

    def submit(self, topic, gpst_ns, payload):
        t = time.perf_counter()
        try:
            return self.sink.submit(topic, gpst_ns, payload)
        finally:
            self.calls += 1
            self.longest_s = max(self.longest_s, time.perf_counter() - t)

    def close(self, timeout_s=2.0):
        return self.sink.close(timeout_s)

    @property
    def stats(self):
        return self.sink.stats


def test_a_viewer_that_blocks_drops_view_updates_never_data(tmp_path, gnss_demo):
    from datas.view import LiveViewOptions, LiveViewSink

    viewer = BlockingRecording()
    sink = Timed(LiveViewSink(recording=viewer, options=LiveViewOptions(queue_size=200)))
    try:
        res = replay(excerpt(gnss_demo, 50.0), tmp_path / "blocked.mcap", speed=SPEED, view=sink)
    finally:
        viewer.release.set()
        sink.close(10.0)  # the drain thread ends once the viewer lets go
    assert res.ok, (res.devices, res.tension, res.wind, res.recorder.errors)
    # every reading is recorded: the fixture's own counts
    for d in res.devices:
        assert d.recorded == d.expected > 0 and d.dropped == 0, d
    (cell,) = res.tension
    assert cell.recorded == cell.expected > 0
    assert all(w.speed_gap_s == 0 and w.direction_gap_s == 0 for w in res.wind)
    # and the view: it got every message written, showed none, dropped and counted the rest
    st = res.recorder.view
    assert sink.calls == res.recorder.messages
    assert st.submitted == res.recorder.messages and st.shown == 0
    assert st.dropped_full > 0 and viewer.calls >= 1
    print(
        f"blocked viewer: {res.recorder.messages} messages recorded, {st.dropped} view updates "
        f"dropped; the longest submit took {1e3 * sink.longest_s:.2f} ms"
    )
    assert sink.longest_s < 0.5  # never waits on the viewer (generous: a loaded machine)


@pytest.fixture(scope="module")
def short_fixture(tmp_path_factory, gnss_demo):
    return save_fixture(excerpt(gnss_demo, 40.0), tmp_path_factory.mktemp("fx") / "short")


def run_replay(tmp_path, fixture, *extra, code=None):
    out = tmp_path / "live.mcap"
    args = ["replay", str(fixture), "--speed", str(SPEED), "-o", str(out), "--no-status", *extra]
    if code is None:
        cmd = [sys.executable, "-m", "datas.recorder", *args]
    else:
        cmd = [sys.executable, "-c", code + f"\nsys.exit(main({args!r}))"]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600), out


def test_replay_view_save_receives_the_readings(tmp_path, short_fixture):
    from datas.flight import read_flight
    from datas.view import paths
    from tests.view.conftest import rrd_rows

    rrd = tmp_path / "live.rrd"
    r, out = run_replay(tmp_path, short_fixture, "--save", str(rrd))
    assert r.returncode == 0, r.stderr
    assert "live view:" in r.stdout and " 0 view updates dropped" in r.stdout, r.stdout
    rows, static, timelines = rrd_rows(rrd)
    assert timelines == {paths.TIMELINE}
    f = read_flight(out)
    assert rows[paths.TENSION] == len(f.topics["/loadcell/tension"]) > 100
    assert rows[paths.wind_speed(10.0)] == len(f.topics["/wind/10m/speed"]) > 100
    assert rows[paths.AEROSTAT] == len(f.topics["/gnss/rover/position"])  # from the rover
    assert rows[paths.EVENTS] == len(f.topics["/events"])
    assert any(e.startswith(paths.DIAGNOSTICS) for e in rows)
    print(f"--view --save: {sum(rows.values())} rows in {len(rows)} entities")


def test_without_the_rerun_sdk_the_recording_goes_on(tmp_path, short_fixture):
    code = (
        "import sys\nsys.modules['rerun'] = None  # as if rerun-sdk were not installed\n"
        "from datas.recorder.cli import main"
    )
    rrd = tmp_path / "none.rrd"
    r, out = run_replay(tmp_path, short_fixture, "--view", "--save", str(rrd), code=code)
    assert r.returncode == 0, r.stderr
    said = [ln for ln in r.stderr.splitlines() if "--view needs the Rerun SDK" in ln]
    assert said == [
        "datas: --view needs the Rerun SDK (pip install 'datas[view]'); recording without the "
        "live view"
    ]
    assert not rrd.exists() and "[ok]" in r.stdout and "live view:" not in r.stdout
