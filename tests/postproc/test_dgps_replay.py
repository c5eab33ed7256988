"""`datas dgps` on a REPLAYED flight: the real GAVLab pair, through the fake ports and the recorder.

The GAVLab matched pair (../shared/data/novatel/gavlab, see its README: two static NovAtel
receivers 1.70 m apart, 1 Hz RANGEB + BESTXYZB + GPSEPHEMB) is turned into a fixture
(:mod:`datas.fixtures_format`) as a serial port would have delivered it: each receiver sends a
log 20 ms after its epoch (its own GPST), byte after byte at 115200 baud, and the host UART hands
the bytes over in reads of 16-64 bytes shortly after their last byte. ``datas replay`` plays it
to the real recorder on two ptys (at 30x); ``datas dgps`` turns the flight's ``/raw/rover`` and
``/raw/base`` into ``/dgps/rover_enu``; ``datas analyze`` then takes its positions from it.

The logs are read from ../shared (outside the repository; never copied into it): the module is
skipped when they are absent.
"""

from __future__ import annotations

import base64
import json
import math
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyrtklib", reason="pyrtklib (the dgps extra) is not installed")

from datas.drivers.novatel import NovatelParser, NovatelPosition  # noqa: E402
from datas.fixtures_format import (  # noqa: E402
    DEFAULT_RESPONSE,
    Fixture,
    FixtureDevice,
    load_fixture,
    save_fixture,
)
from datas.flight import Site, iter_raw_messages, read_flight  # noqa: E402
from datas.gpstime import NS_PER_S, week_tow_to_gpst_ns  # noqa: E402
from datas.postproc import analyze  # noqa: E402
from datas.postproc.dgps import BASELINE_TOPIC, average_base_position, dgps_flight  # noqa: E402
from datas.postproc.positions import aerostat_track  # noqa: E402
from datas.recorder.replay import replay  # noqa: E402

SHARED = Path(__file__).resolve().parents[2].parent / "shared"
GAVLAB = SHARED / "data" / "novatel" / "gavlab"
ROVER = GAVLAB / "test1_rcvr1.dat"
BASE = GAVLAB / "test1_rcvr2.dat"
pytestmark = pytest.mark.skipif(
    not (ROVER.is_file() and BASE.is_file()),
    reason=f"the GAVLab NovAtel logs are not at {GAVLAB} (a clone outside the workplace)",
)

GAVLAB_LENGTH_M = 1.70
SPEED = 30.0
BAUD = 115200
BYTE_NS = 10 * NS_PER_S / BAUD  # 8N1: 10 bits a byte
OUTPUT_LATENCY_NS = 20_000_000  # a receiver starts sending a log 20 ms after its epoch
COMMANDS = (
    "UNLOGALL COM1",
    "LOG COM1 RANGEB ONTIME 1",
    "LOG COM1 BESTXYZB ONTIME 1",
    "LOG COM1 GPSEPHEMB ONCHANGED",
)
# the winch: east, north, up of the base antenna (m); the rover's antenna 1.23 m below its CG
WINCH_E, WINCH_N, WINCH_U = 0.40, -0.30, -0.50


def frames(data: bytes) -> Counter[str]:
    """What NovatelParser finds in a stream: frames per kind and log name."""
    p = NovatelParser()
    out: Counter[str] = Counter()
    for r in p.feed(data) + p.flush():
        name = getattr(r, "message", None) or getattr(r, "kind", "")
        out[f"{type(r).__name__}:{name}"] += 1
    return out


def _segments(data: bytes) -> list[tuple[int, int, int]]:
    """The stream cut at each frame the parser finds: (start, end, header GPST ns or 0).

    Replies to commands have no header time (0). The bytes before the first frame go with it.
    """
    p = NovatelParser()
    recs = sorted(p.feed(data) + p.flush(), key=lambda r: r.offset)
    starts = [0] + [r.offset for r in recs[1:]]
    out = []
    for k, r in enumerate(recs):
        end = starts[k + 1] if k + 1 < len(recs) else len(data)
        week = getattr(r, "gps_week", 0)
        epoch = week_tow_to_gpst_ns(week, r.tow_s) if week else 0
        out.append((starts[k], end, epoch))
    return out


def serial_reads(data: bytes, rng: np.random.Generator) -> list[tuple[int, bytes]]:
    """A receiver's stream as a host UART reads it: (arrival GPST ns, bytes) per read.

    Each frame starts on the line 20 ms after the receiver's latest epoch (the latest header
    time so far: some GPSEPHEM headers are older than the current epoch) or once the line is
    free, its bytes one every 10 bits at 115200 baud. A read of 16-64 bytes arrives 0.05 ms
    plus an exponential 0.2 ms after its last byte and holds the bytes of one frame only
    (with what follows it up to the next one); arrivals never go back.
    """
    segs = _segments(data)
    first = next(e for _, _, e in segs if e)
    epoch, free = first, 0
    ends = np.empty(len(data), np.int64)
    for a, b, e in segs:
        epoch = max(epoch, e)
        t0 = max(epoch + OUTPUT_LATENCY_NS, free)
        ends[a:b] = t0 + (np.arange(1, b - a + 1) * BYTE_NS).astype(np.int64)
        free = int(ends[b - 1])
    reads = []
    last = 0
    for a, b, _ in segs:  # a read never waits for the next frame (the UART's idle timeout)
        i = a
        while i < b:
            j = min(b, i + int(rng.integers(16, 65)))
            last = max(last, int(ends[j - 1]) + 50_000 + int(rng.exponential(200_000)))
            reads.append((last, data[i:j]))
            i = j
    return reads


def gavlab_fixture(folder: Path) -> Fixture:
    """The GAVLab pair as a fixture folder: rcvr1 the rover, rcvr2 the base, both on serial."""
    rng = np.random.default_rng(1761)
    streams = {"rover": ROVER.read_bytes(), "base": BASE.read_bytes()}
    reads = {name: serial_reads(data, rng) for name, data in streams.items()}
    origin = min(r[0][0] for r in reads.values()) - NS_PER_S
    base = average_base_position(BASE)
    assert base is not None
    site = Site(
        base.lat_deg,
        base.lon_deg,
        base.height_m,
        winch_east_m=WINCH_E,
        winch_north_m=WINCH_N,
        winch_up_m=WINCH_U,
        antenna_to_cg_m=-1.23,
    )
    devices = tuple(
        FixtureDevice(
            name=name,
            kind="serial",
            data=b"".join(b for _, b in rd),
            arrival_ns=np.array([a - origin for a, _ in rd], dtype=np.int64),
            lengths=np.array([len(b) for _, b in rd], dtype=np.int64),
            commands=COMMANDS,
            recorder={
                "type": "novatel",
                "baud": BAUD,
                "nominal_period_s": 1.0,
                "commands": list(COMMANDS),
            },
        )
        for name, rd in reads.items()
    )
    fixture = Fixture(
        name="gavlab-test1",
        description="the GAVLab pair test1_rcvr1 (rover) / test1_rcvr2 (base) on serial ports",
        devices=devices,
        flight={"name": "gavlab-test1", "date": "2013-10-09", "notes": "static pair, 1.70 m"},
        site=site,
        clock={"reference_path": "base", "reference_min_latency_ms": OUTPUT_LATENCY_NS / 1e6},
        arrival_origin_gpst_ns=origin,
    )
    save_fixture(fixture, folder)
    return fixture


@pytest.fixture(scope="module")
def replayed(tmp_path_factory):
    """The fixture, its replay into a flight file, and ``datas dgps`` on that flight."""
    tmp = tmp_path_factory.mktemp("gavlab-replay")
    fixture = gavlab_fixture(tmp / "fixture")
    t0 = time.monotonic()
    result = replay(tmp / "fixture", tmp / "flight.mcap", speed=SPEED)
    replay_s = time.monotonic() - t0
    t0 = time.monotonic()
    dgps = dgps_flight(result.flight, output=tmp / "flight.dgps.mcap")
    dgps_s = time.monotonic() - t0
    return fixture, result, dgps, replay_s, dgps_s


def raw_bytes(path: Path, topic: str) -> bytes:
    return b"".join(
        base64.b64decode(json.loads(m.data)["data_b64"]) for m in iter_raw_messages(path, {topic})
    )


def test_the_fixture_is_the_logs_on_their_own_gpst(tmp_path):
    gavlab_fixture(tmp_path)
    fx = load_fixture(tmp_path)
    for name, log in (("rover", ROVER), ("base", BASE)):
        d = fx.device(name)
        assert d.data == log.read_bytes()
        # a read holds at most 64 bytes and arrives after its last byte left the receiver
        assert d.lengths.max() <= 64 and np.all(np.diff(d.arrival_ns) >= 0)
        p = NovatelParser()
        for r in p.feed(d.data) + p.flush():
            if isinstance(r, NovatelPosition):
                gpst = week_tow_to_gpst_ns(r.gps_week, r.tow_s)
                arrival = fx.arrival_origin_gpst_ns + d.arrival_of(r.offset + len(r.raw) - 1)
                assert gpst + OUTPUT_LATENCY_NS < arrival < gpst + NS_PER_S
    assert fx.site.winch_east_m == WINCH_E and fx.clock["reference_path"] == "base"


def test_the_replayed_flight_holds_the_receivers_bytes(replayed):
    fixture, result, _, replay_s, _ = replayed
    assert result.recorder.errors == ()
    assert result.check_ok, result.violations
    assert result.ok and result.outages == ()
    for name, log in (("rover", ROVER), ("base", BASE)):
        original = log.read_bytes()
        got = raw_bytes(result.flight, f"/raw/{name}")
        # every byte the receiver sent, in order, after the fake port's replies to the
        # recorder's start-up commands (the bytes read from the port, all of them)
        assert got.endswith(original), (name, len(got), len(original))
        assert got[: len(got) - len(original)] == DEFAULT_RESPONSE.encode() * len(COMMANDS)
        want = frames(original)
        have = frames(got)
        for key, n in want.items():
            if not key.startswith("NovatelResponse"):
                assert have[key] == n, (name, key, have[key], n)
    # every position recorded, stamped with its receiver GPST
    counts = {c.device: c for c in result.devices}
    assert (counts["rover"].expected, counts["base"].expected) == (556, 602)
    for c in result.devices:
        assert c.recorded == c.expected and c.missing == 0 and c.stamp_errors == 0, c
        assert c.reconnects == 0 and c.dropped == 0, c
    # rcvr1's own 2 corrupt frames and its cut last frame; rcvr2's stream is clean
    assert (counts["rover"].bad_frames, counts["base"].bad_frames) == (3, 0)
    assert replay_s < fixture.duration_s / SPEED + 20


def test_dgps_on_the_replayed_flight_fixes_the_1_70_m_baseline(replayed):
    _, result, dgps, _, _ = replayed
    assert dgps.output is not None and dgps.output.is_file()
    df = read_flight(dgps.output)[BASELINE_TOPIC]
    assert len(df) >= 540
    fixed = df[df["quality"] == "fixed"]
    assert len(fixed) >= 0.95 * len(df)
    length = np.sqrt(fixed["east_m"] ** 2 + fixed["north_m"] ** 2 + fixed["up_m"] ** 2)
    assert np.all(np.abs(length - GAVLAB_LENGTH_M) <= 0.01), (length.min(), length.max())
    assert dgps.length_mean_m == pytest.approx(GAVLAB_LENGTH_M, abs=0.01)
    # the base is the flight's datas.site (the mean of rcvr2's own BESTXYZ solutions)
    f = read_flight(dgps.output)
    assert f.metadata["datas.dgps"]["base_source"] == "datas.site"
    # the replay's own topics are all still there
    src = read_flight(result.flight)
    for topic, frame in src.topics.items():
        assert len(f[topic]) == len(frame), topic


def test_analyze_takes_its_positions_from_the_dgps_baseline(replayed):
    _, result, dgps, _, _ = replayed
    out = dgps.output
    track = aerostat_track(read_flight(out))
    assert track.source == BASELINE_TOPIC
    assert len(track) >= 540
    # the CG from the winch: the baseline minus the winch offset (and the antenna below the CG)
    horiz_base = np.hypot(track.east_m + WINCH_E, track.north_m + WINCH_N)
    assert np.median(horiz_base) == pytest.approx(GAVLAB_LENGTH_M, abs=0.02)
    expect = math.hypot(-GAVLAB_LENGTH_M - WINCH_E, 0.0 - WINCH_N)
    assert np.median(np.hypot(track.east_m, track.north_m)) == pytest.approx(expect, abs=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no square root of a negative length
        a = analyze(out)
    assert a.position_source == BASELINE_TOPIC
    assert a.flight == "gavlab-test1" and a.wind is None
    assert any("no anemometer" in s for s in a.skipped)
    # no tether events, and a CG 2.7 m from the winch (nearer than the confluence point,
    # 3.66 m below the CG): no segment of constant tether length, and it says so
    assert a.segments == []
    assert any("no segment of constant tether length" in s for s in a.skipped)
    # the replay's flight itself has no baseline: its analysis falls back to the receivers'
    assert aerostat_track(read_flight(result.flight)).source == "/gnss/rover/position"
