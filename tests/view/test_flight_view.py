"""`datas view FLIGHT --save FILE.rrd`: the recording read back with the Rerun SDK."""

from __future__ import annotations

import argparse
import math
import socket

import numpy as np
import pytest
import rerun as rr

from datas.errors import ConfigError, DatasError, FlightFormatError
from datas.flight import read_flight
from datas.view import ViewTarget, flight_blueprint, open_recording, paths
from datas.view.cli import add_view
from datas.view.target import ViewerError, close_recording, viewer_command
from tests.view.conftest import FIXTURE, listening, rrd_column, rrd_rows
from tests.view.synthetic import DISCONNECTED, N_NODES, STALLED, write_synthetic


def run_view(*argv: str) -> int:
    """`datas view ...` through the subcommand as `datas.cli` registers it."""
    parser = argparse.ArgumentParser(prog="datas")
    sub = parser.add_subparsers(dest="command", required=True)
    add_view(sub)
    args = parser.parse_args(["view", *argv])
    return args.handler(args)


@pytest.fixture(scope="module")
def fixture_rrd(tmp_path_factory):
    """The bundled fixture flight saved by `datas view --save` (once for the module)."""
    out = tmp_path_factory.mktemp("view") / "flight9.rrd"
    before = listening()
    assert run_view(str(FIXTURE), "--save", str(out)) == 0
    return out, listening() - before


@pytest.fixture(scope="module")
def fixture_flight():
    return read_flight(FIXTURE)


class TestFixtureRecording:
    def test_the_rrd_has_a_recording_and_the_blueprint(self, fixture_rrd):
        path, _ = fixture_rrd
        reader = rr.chunk.RrdReader(path)
        assert len(reader.recordings()) == 1
        assert len(reader.blueprints()) == 1
        assert sum(1 for _ in reader.stream(store=reader.blueprints()[0])) > 10

    def test_nothing_listened_while_saving(self, fixture_rrd):
        _, opened = fixture_rrd
        assert opened == set()

    def test_rows_match_the_flight_messages(self, fixture_rrd, fixture_flight):
        path, _ = fixture_rrd
        rows, static, timelines = rrd_rows(path)
        f = fixture_flight
        n_pos = len(f.topics["/dgps/rover_enu"])
        expected = {
            paths.TENSION: len(f.topics["/loadcell/tension"]),
            paths.AEROSTAT: n_pos,
            paths.TETHER: n_pos,
            paths.TRAIL: n_pos,
            paths.EVENTS: len(f.topics["/events"]),
            paths.SEGMENTS: 3,
            paths.SEGMENT_MARKERS: 3,  # the tether_length events
            paths.WINCH_MARKERS: 3,
            paths.MEAN_WIND: 4,  # the flight's, then each segment's
        }
        for rx in ("rover", "base"):  # the simulated fixture has only the DGPS baseline
            if f"/gnss/{rx}/position" in f:
                expected[paths.gnss_sats(rx)] = len(f.topics[f"/gnss/{rx}/position"])
        for axis in paths.POSITION_AXES:
            expected[paths.position_axis(axis)] = n_pos
        for h in (3.0, 5.0, 10.0):
            expected[paths.wind_speed(h)] = len(f.topics[f"/wind/{h:g}m/speed"])
            expected[paths.wind_direction(h)] = len(f.topics[f"/wind/{h:g}m/direction"])
        for entity, n in expected.items():
            assert rows[entity] == n, entity
        assert rows[paths.TENSION] > 1000 and rows[paths.AEROSTAT] > 2000
        assert timelines == {paths.TIMELINE}  # no log_time / log_tick
        for entity in (
            paths.WORLD,
            paths.AEROSTAT,
            paths.TOWER,
            paths.ANEMOMETERS,
            paths.WINCH,
            paths.ABOUT,
        ):
            assert entity in static, entity

    def test_gpst_timeline_is_the_log_time_exactly(self, fixture_rrd, fixture_flight):
        path, _ = fixture_rrd
        t, v = rrd_column(path, paths.TENSION, "Scalars:scalars")
        df = fixture_flight.topics["/loadcell/tension"]
        assert t == df.index.asi8.tolist()  # GPST on the POSIX scale, integer ns
        assert np.allclose([x[0] for x in v], df["tension_n"])

    def test_positions_are_downwind_and_in_the_wind_frame(self, fixture_rrd):
        path, _ = fixture_rrd
        _, x = rrd_column(path, paths.position_axis("x"), "Scalars:scalars")
        _, y = rrd_column(path, paths.position_axis("y"), "Scalars:scalars")
        x, y = np.array([v[0] for v in x]), np.array([v[0] for v in y])
        assert (x < 0).all()  # blown downwind: x into the wind is negative (Table 4)
        assert abs(np.mean(y)) < 0.2 * abs(np.mean(x))

    def test_the_sphere_has_the_aerostat_diameter(self, fixture_rrd, fixture_flight):
        path, _ = fixture_rrd
        for chunk in rr.chunk.RrdReader(path).stream():
            if chunk.entity_path == paths.AEROSTAT and chunk.is_static:
                half = chunk.to_record_batch().column("Ellipsoids3D:half_sizes").to_pylist()
                assert np.allclose(half[0][0], [fixture_flight.aerostat.diameter_m / 2] * 3)
                return
        pytest.fail("no static sphere")

    def test_tether_ends_at_the_confluence_point(self, fixture_rrd, fixture_flight):
        path, _ = fixture_rrd
        _, strips = rrd_column(path, paths.TETHER, "LineStrips3D:strips")
        _, centres = rrd_column(path, paths.AEROSTAT, "Ellipsoids3D:centers")
        start, end = np.array(strips[0][0][0]), np.array(strips[0][0][1])
        cg = np.array(centres[0][0])
        assert np.allclose(start, 0.0)
        confluence = abs(fixture_flight.aerostat.extra["confluence_from_cg_m"])
        assert math.isclose(np.linalg.norm(cg - end), confluence, rel_tol=1e-5)

    def test_trail_is_recent_and_bounded(self, fixture_rrd):
        path, _ = fixture_rrd
        _, strips = rrd_column(path, paths.TRAIL, "LineStrips3D:strips")
        lengths = [len(s[0]) for s in strips]
        assert lengths[0] == 1 and max(lengths) <= 60 + 1

    def test_tower_stands_where_the_site_says(self, fixture_rrd, fixture_flight):
        path, _ = fixture_rrd
        site = fixture_flight.site
        for chunk in rr.chunk.RrdReader(path).stream():
            if chunk.entity_path == paths.ANEMOMETERS:
                pts = np.array(chunk.to_record_batch().column("Points3D:positions").to_pylist()[0])
                assert np.allclose(pts[:, 0], site.tower_east_m - site.winch_east_m, atol=1e-4)
                assert np.allclose(pts[:, 2], [3.0, 5.0, 10.0])
                return
        pytest.fail("no anemometers")

    def test_about_says_the_time_is_gpst(self, fixture_rrd):
        path, _ = fixture_rrd
        for chunk in rr.chunk.RrdReader(path).stream():
            if chunk.entity_path == paths.ABOUT:
                text = chunk.to_record_batch().column("TextDocument:text").to_pylist()[0][0]
                assert "GPST" in text and "13 s ahead of UTC" in text
                return
        pytest.fail("no about text")


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """The synthetic flight (diagnostics, sim truth) saved by `datas view --save`."""
    d = tmp_path_factory.mktemp("syn")
    counts = write_synthetic(d / "syn.mcap")
    assert run_view(str(d / "syn.mcap"), "--save", str(d / "syn.rrd")) == 0
    return d / "syn.rrd", counts


class TestSyntheticFlight:
    def test_diagnostics_of_each_device(self, saved):
        path, counts = saved
        rows, _, _ = rrd_rows(path)
        n = counts["/diagnostics/rover"]
        assert rows[paths.diagnostic("rate_hz", "rover")] == n - 1  # between two messages
        for device in ("rover", "loadcell"):
            assert rows[paths.diagnostic("reconnects", device)] == n
        # the recorder's own fields, when it writes them
        for q in ("rate_hz", "gap_s", "last_gap_s", "clock_uncertainty_ms", "backlog"):
            assert rows[paths.diagnostic(q, "loadcell")] == n, q
        _, clock = rrd_column(path, paths.CLOCK_STATE, "StateChange:state")
        assert [s[0] for s in clock] == ["not locked", "locked"]
        assert rows[paths.diagnostic("clock_offset_ms", "rover")] == n - len(DISCONNECTED)
        assert rows[paths.diagnostic("gaps", "loadcell")] == n  # the payload's own field
        _, gaps = rrd_column(path, paths.diagnostic("gaps", "rover"), "Scalars:scalars")
        assert gaps[-1][0] == len(STALLED)  # derived: intervals with no new message
        _, rate = rrd_column(path, paths.diagnostic("rate_hz", "rover"), "Scalars:scalars")
        assert sorted({r[0] for r in rate}) == [0.0, 10.0]
        _, states = rrd_column(path, paths.device_state("rover"), "StateChange:state")
        assert [s[0] for s in states] == ["connected", "disconnected", "connected"]
        _, text = rrd_column(path, paths.diagnostic_text("rover"), "TextLog:text")
        assert [s[0] for s in text] == ["rover: ok", "rover: no data", "rover: ok"]
        _, level = rrd_column(path, paths.diagnostic_text("rover"), "TextLog:level")
        assert [s[0] for s in level] == ["INFO", "WARN", "INFO"]

    def test_simulated_tether_nodes_as_one_strip(self, saved):
        path, counts = saved
        rows, _, _ = rrd_rows(path)
        n = counts["/sim/truth/tether"]
        assert rows[paths.SIM_TETHER] == rows[paths.SIM_CG] == rows[paths.SIM_TENSION] == n
        _, strips = rrd_column(path, paths.SIM_TETHER, "LineStrips3D:strips")
        strip = np.array(strips[0][0])
        assert strip.shape == (N_NODES + 1, 3)  # the winch, then every node
        assert np.allclose(strip[0], 0.0)

    def test_states_and_segments(self, saved):
        path, counts = saved
        rows, _, _ = rrd_rows(path)
        assert rows[paths.DGPS_QUALITY] == 2  # fixed, then float
        assert rows[paths.EVENTS] == counts["/events"] == 2
        assert rows[paths.SEGMENTS] == 1 and rows[paths.WINCH_MARKERS] == 1
        assert not any(e.startswith("/raw") for e in rows)


def test_a_flight_without_positions_still_shows_the_rest(tmp_path):
    from datas.flight import FlightInfo, FlightWriter

    path = tmp_path / "tension-only.mcap"
    with FlightWriter(path, flight=FlightInfo("t", "2004-11-04", "acquired")) as w:
        for k in range(10):
            w.write(
                "/loadcell/tension",
                "datas.Tension",
                {"tension_n": 1.0 * k, "raw": ""},
                gpst_ns=10**18 + k * 200_000_000,
            )
    assert run_view(str(path), "--save", str(tmp_path / "t.rrd")) == 0
    rows, _, _ = rrd_rows(tmp_path / "t.rrd")
    assert rows[paths.TENSION] == 10 and paths.AEROSTAT not in rows


class TestTargets:
    def test_bad_inputs_are_one_line_errors(self, tmp_path):
        with pytest.raises(FlightFormatError, match="no such file"):
            run_view(str(tmp_path / "nope.mcap"), "--save", str(tmp_path / "x.rrd"))
        with pytest.raises(ConfigError, match="does not exist"):
            run_view(str(FIXTURE), "--save", str(tmp_path / "no" / "x.rrd"))
        with pytest.raises(ConfigError, match="expected rerun"):
            run_view(str(FIXTURE), "--connect", "http://localhost:9876")

    def test_connect_to_no_viewer_fails_in_one_line(self):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]  # closed again below: nobody listens there
        with pytest.raises(ViewerError, match="no viewer answers"):
            run_view(str(FIXTURE), "--connect", f"rerun+http://127.0.0.1:{port}/proxy")

    def test_spawn_without_a_display_says_what_to_do(self, monkeypatch):
        monkeypatch.delenv("DISPLAY", raising=False)
        monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
        monkeypatch.setattr("sys.platform", "linux")
        with pytest.raises(DatasError, match="--save FILE.rrd"):
            run_view(str(FIXTURE), "--port", "1")  # port 1: no viewer already there

    def test_a_spawned_viewer_listens_on_localhost_by_default(self):
        cmd = viewer_command(ViewTarget(), executable="rerun")
        assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"
        assert cmd[cmd.index("--port") + 1] == "9876"

    def test_a_served_recording_listens_on_localhost_only(self):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        target = ViewTarget(serve=True, port=port)
        before = listening()
        rec, url = open_recording(target, "served", flight_blueprint())
        try:
            assert url == f"rerun+http://127.0.0.1:{port}/proxy"
            assert listening() - before == {("127.0.0.1", port)}
        finally:
            close_recording(rec, target, timeout_s=1.0, check=False)
        assert ("127.0.0.1", port) not in listening()

    def test_one_target_at_a_time(self, tmp_path):
        with pytest.raises(ConfigError, match="choose one"):
            ViewTarget(save=tmp_path / "x.rrd", serve=True)


def test_datas_main_runs_view_once_wired(tmp_path):
    from datas import cli

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    if "view" not in sub.choices:
        pytest.skip("datas.cli does not register `view` yet (datas.view.cli.add_view)")
    assert cli.main(["view", str(FIXTURE), "--save", str(tmp_path / "f.rrd")]) == 0
    n = len(read_flight(FIXTURE).topics["/loadcell/tension"])
    assert rrd_rows(tmp_path / "f.rrd")[0][paths.TENSION] == n
