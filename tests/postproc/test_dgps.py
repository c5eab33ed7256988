"""`datas dgps` on real receiver data (../shared/data/novatel, see its README).

- the GAVLab matched pair (two NovAtel receivers 1.70 m apart, static, 1 Hz): RTKLIB fixes
  543 of 545 epochs at 1.698-1.705 m;
- RTKLIB's 2005 RINEX pair (3.3 km): RTKLIB 2.4.3 fixes all 115 epochs at 3335.39 m, 4 mm;
- a flight file whose /raw/rover and /raw/base carry the GAVLab bytes as a recorder stores them;
- bad inputs: no /raw/base, a corrupt rover stream, bytes that are not NovAtel at all.
"""

from __future__ import annotations

import argparse
import math
import random
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyrtklib", reason="pyrtklib (the dgps extra) is not installed")

from datas.drivers.novatel import NovatelParser  # noqa: E402
from datas.errors import ConfigError, DatasError, FlightFormatError  # noqa: E402
from datas.flight import (  # noqa: E402
    PAPER_AEROSTAT,
    FlightInfo,
    FlightWriter,
    Site,
    TimeInfo,
    check_flight,
    read_flight,
)
from datas.postproc._rinex import ura_index  # noqa: E402
from datas.postproc.dgps import (  # noqa: E402
    BASELINE_TOPIC,
    DgpsError,
    DgpsOptions,
    average_base_position,
    dgps_flight,
    dgps_logs,
    dgps_rinex,
)
from datas.postproc.dgps_cli import add_dgps  # noqa: E402

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "novatel"
pytestmark = pytest.mark.skipif(
    not DATA.is_dir(),
    reason=f"real NovAtel logs not found at {DATA} (a clone outside the workplace)",
)

ROVER = DATA / "gavlab" / "test1_rcvr1.dat"
BASE = DATA / "gavlab" / "test1_rcvr2.dat"
RNX = DATA / "rtklib"
RNX_ROVER = RNX / "rtklib_30400920.05o"
RNX_BASE = RNX / "rtklib_07590920.05o"
RNX_NAV = RNX / "rtklib_07590920.05n"

GAVLAB_LENGTH_M = 1.70
RINEX_LENGTH_M = 3335.39


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="datas")
    sub = ap.add_subparsers(dest="command")
    add_dgps(sub)
    return ap


def run_cli(*argv: str) -> int:
    args = _parser().parse_args(["dgps", *argv])
    return args.handler(args)


# --------------------------------------------------------------------------------------------
# the GAVLab pair, from the log files
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def gavlab(tmp_path_factory):
    out = tmp_path_factory.mktemp("gavlab")
    stages = set()
    r = dgps_logs(
        ROVER,
        BASE,
        out / "pair.mcap",
        rinex_dir=out / "rinex",
        progress=lambda stage, done, total: stages.add(stage),
    )
    return r, out, stages


def test_gavlab_pair_fixes_like_rtklib_at_1_70_m(gavlab):
    r, _, stages = gavlab
    assert r.rover_epochs == 545 and r.epochs == 545
    assert r.fixed >= 0.95 * r.rover_epochs
    assert r.fixed >= 540  # the README: RTKLIB fixes 543 of 545
    lengths = r.length_m[r.quality == "fixed"]
    assert np.all(np.abs(lengths - GAVLAB_LENGTH_M) <= 0.01), (lengths.min(), lengths.max())
    assert r.length_scatter_m < 0.003
    # a static pair: the fixed east/north/up barely move, and the sigmas are RTKLIB's (mm-cm)
    fixed = r.quality == "fixed"
    for c in (r.east_m, r.north_m, r.up_m):
        assert np.std(c[fixed]) < 0.005
    for s in (r.sigma_east_m, r.sigma_north_m, r.sigma_up_m):
        assert np.all((s[fixed] > 0) & (s[fixed] < 0.05))
    assert {"decoding rover", "decoding base", "RINEX", "baseline"} <= stages


def test_gavlab_base_is_the_mean_of_rcvr2s_own_bestxyz(gavlab):
    r, _, _ = gavlab
    assert r.base.source == "own solution" and "602 BESTXYZ" in r.base.detail
    assert r.base.lat_deg == pytest.approx(32.6055, abs=1e-3)
    assert r.base.lon_deg == pytest.approx(-85.4856, abs=1e-3)
    # rcvr1's 2 corrupt frames (and a cut last frame) are skipped, and said so
    assert any("corrupt" in n and "test1_rcvr1" in n for n in r.notes)


def test_gavlab_rinex_and_pos_files_are_written(gavlab):
    r, out, _ = gavlab
    names = {p.name for p in r.rinex_files}
    assert names == {
        "test1_rcvr1-rover.obs",
        "test1_rcvr1-base.obs",
        "test1_rcvr1.nav",
        "test1_rcvr1.pos",
    }
    for p in r.rinex_files:
        assert p.parent == out / "rinex" and p.stat().st_size > 0
    rover_obs = (out / "rinex" / "test1_rcvr1-rover.obs").read_text()
    assert "3.03" in rover_obs.splitlines()[0] and rover_obs.count("\n> ") == 545
    nav = (out / "rinex" / "test1_rcvr1.nav").read_text()
    assert "N: GNSS NAV DATA" in nav and nav.count("\nG") >= 14
    pos = [ln for ln in r.pos_file.read_text().splitlines() if not ln.startswith("%")]
    assert len(pos) == 545
    assert sum(ln.split()[5] == "1" for ln in pos) == r.fixed  # Q=1: fixed


def test_gavlab_output_flight_holds_the_baseline(gavlab):
    r, out, _ = gavlab
    f = read_flight(out / "pair.mcap")
    df = f[BASELINE_TOPIC]
    assert len(df) == r.epochs
    assert (df["quality"] == "fixed").sum() == r.fixed
    assert f.metadata["datas.dgps"]["fixed"] == str(r.fixed)
    rep = check_flight(out / "pair.mcap")
    assert not [v for v in rep.violations if BASELINE_TOPIC in v]


# --------------------------------------------------------------------------------------------
# the 2005 RINEX pair
# --------------------------------------------------------------------------------------------


def test_rinex_pair_fixes_all_115_epochs_at_3335_39_m(tmp_path):
    r = dgps_rinex(RNX_ROVER, RNX_BASE, RNX_NAV, rinex_dir=tmp_path)
    assert r.base.source == "RINEX header"
    assert r.epochs == 115 and r.fixed == 115
    assert r.length_mean_m == pytest.approx(RINEX_LENGTH_M, abs=0.005)
    assert r.length_scatter_m < 0.006  # RTKLIB 2.4.3: 4 mm
    assert r.pos_file is not None and r.pos_file.is_file()


def test_our_epoch_loop_gives_the_solutions_of_rtklib_postpos(tmp_path):
    """The loop written out in _rtklib.kinematic against RTKLIB's own postpos, epoch by epoch."""
    import pyrtklib as prl

    from datas.postproc import _rtklib

    r = dgps_rinex(RNX_ROVER, RNX_BASE, RNX_NAV, rinex_dir=tmp_path)
    holder, opt = _rtklib.processing_options(
        base_ecef=r.base.ecef,
        elevation_mask_deg=15.0,
        ar_mode="fix-and-hold",
        ar_ratio=3.0,
        frequencies=2,
        systems=("GPS",),
        troposphere="saastamoinen",
        interpolate_base=False,
    )
    sholder, sopt = _rtklib.copy_struct(prl.solopt_default, prl.Arr1Dsolopt_t)
    sopt.posf = prl.SOLF_XYZ
    out = tmp_path / "postpos.pos"
    files = [str(RNX_ROVER), str(RNX_BASE), str(RNX_NAV)]
    t0 = prl.gtime_t()
    ret = prl.postpos(
        t0, t0, 0.0, 0.0, opt, sopt, prl.filopt_t(), files, 3, prl.Arr1Dchar(str(out)), "", ""
    )
    assert ret == 0
    assert prl.prcopt_default.mode == 0  # the shared default options were not touched
    rows = [ln.split() for ln in out.read_text().splitlines() if not ln.startswith("%")]
    xyz = np.array([[float(v) for v in row[2:5]] for row in rows])
    q = np.array([int(row[5]) for row in rows])
    assert len(rows) == r.epochs
    ours = np.column_stack([r.east_m, r.north_m, r.up_m])
    theirs = _rtklib.enu_baseline(
        _rtklib.Solutions(
            gpst_ns=r.gpst_ns,
            rr=xyz,
            qr=np.zeros((len(q), 6)),
            stat=q,
            ns=q,
            ratio=np.zeros(len(q)),
            age_s=np.zeros(len(q)),
            rover_epochs=len(q),
        ),
        r.base.ecef,
    )[0]
    assert np.abs(ours - theirs).max() < 1e-4  # postpos prints 0.1 mm
    assert [_rtklib.QUALITY[int(s)] for s in q] == r.quality.tolist()
    del holder, sholder


def test_rinex_cli_form(tmp_path, capsys):
    out = tmp_path / "rinex.mcap"
    rc = run_cli(
        "--rover-rinex",
        str(RNX_ROVER),
        "--base-rinex",
        str(RNX_BASE),
        "--nav",
        str(RNX_NAV),
        "-o",
        str(out),
        "-q",
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "115/115 epochs fixed" in text and "3335.3" in text
    assert len(read_flight(out)[BASELINE_TOPIC]) == 115


# --------------------------------------------------------------------------------------------
# a flight file round trip
# --------------------------------------------------------------------------------------------


def _chunks(data: bytes, seed: int) -> list[tuple[int, bytes]]:
    """Split a log as a serial port read would, each chunk stamped with the GPST of the last
    log that starts in it (the arrival time, give or take the recorder's latency)."""
    starts = []
    p = NovatelParser()
    for rd in p.feed(data) + p.flush():
        week = getattr(rd, "gps_week", 0)
        if week:
            starts.append((rd.offset, int(round((week * 604800 + rd.tow_s) * 1e9))))
    rng = random.Random(seed)
    out, i, k, t = [], 0, 0, starts[0][1]
    while i < len(data):
        n = rng.randint(200, 4000)
        while k < len(starts) and starts[k][0] < i + n:
            t = max(t, starts[k][1])
            k += 1
        out.append((t + 20_000_000, data[i : i + n]))
        i += n
    return out


def write_raw_flight(
    path: Path, devices: dict[str, bytes], site: Site | None, bad_messages: int = 0
) -> None:
    """A flight with every metadata record and /raw/<device> topics holding ``devices``;
    ``bad_messages`` /raw/rover messages whose data_b64 is not base64 are mixed in."""
    import base64

    streams = []
    for dev, data in devices.items():
        for t, chunk in _chunks(data, seed=len(dev)):
            streams.append((t, dev, chunk))
    streams.sort(key=lambda x: x[0])
    with FlightWriter(
        path,
        flight=FlightInfo("gavlab", "2013-10-09", "acquired", "test pair"),
        site=site,
        aerostat=PAPER_AEROSTAT,
        time_info=TimeInfo(16, "receiver GPST"),
        validate=True,
    ) as w:
        for t, dev, chunk in streams:
            w.write(
                f"/raw/{dev}",
                "datas.RawBytes",
                {"data_b64": base64.b64encode(chunk).decode()},
                gpst_ns=t,
            )
        w.write(
            "/events",
            "datas.Event",
            {"kind": "tether_length", "value": 15.0, "text": ""},
            gpst_ns=streams[0][0],
        )
        for i in range(bad_messages):
            t = streams[(i + 1) * len(streams) // (bad_messages + 1)][0]
            w.write("/raw/rover", "datas.RawBytes", {"data_b64": "not base64 !"}, gpst_ns=t)


@pytest.fixture(scope="module")
def gavlab_site():
    base = average_base_position(BASE)
    return Site(base.lat_deg, base.lon_deg, base.height_m)


def test_flight_round_trip_through_the_cli(tmp_path, gavlab_site, capsys):
    flight = tmp_path / "gavlab.mcap"
    write_raw_flight(flight, {"rover": ROVER.read_bytes(), "base": BASE.read_bytes()}, gavlab_site)
    assert run_cli(str(flight), "-q") == 0
    out = tmp_path / "gavlab.dgps.mcap"
    assert f"{out}: " in capsys.readouterr().out
    f = read_flight(out)
    df = f[BASELINE_TOPIC]
    assert len(df) >= 540
    assert (df["quality"] == "fixed").mean() >= 0.95
    fixed = df[df["quality"] == "fixed"]
    length = np.sqrt(fixed["east_m"] ** 2 + fixed["north_m"] ** 2 + fixed["up_m"] ** 2)
    assert np.all(np.abs(length - GAVLAB_LENGTH_M) <= 0.01)
    # rcvr1 is about 1.70 m west of rcvr2, nearly level (the README's pair)
    assert fixed["east_m"].median() == pytest.approx(-1.70, abs=0.02)
    assert abs(fixed["north_m"].median()) < 0.1 and abs(fixed["up_m"].median()) < 0.1
    # stamped at each epoch's GPST (1 Hz, whole seconds; one epoch lost to a corrupt frame)
    t = (df.index.asi8 - 315_964_800 * 10**9) / 1e9
    assert np.median(np.diff(t)) == 1.0 and np.all(np.diff(t) >= 1.0)
    assert np.allclose(t, np.round(t))
    assert np.allclose(df["gps_week"] * 604800 + df["tow_s"], t)
    assert f.metadata["datas.dgps"]["base_source"] == "datas.site"
    # a copy of everything else
    src = read_flight(flight)
    for topic, frame in src.topics.items():
        assert len(f[topic]) == len(frame)
        assert f.schemas[topic] == src.schemas[topic]
    assert f[("/raw/rover")]["data_b64"].tolist() == src["/raw/rover"]["data_b64"].tolist()
    for name, rec in src.metadata.items():
        assert f.metadata[name] == rec
    rep = check_flight(out)
    assert rep.violations == []


def test_flight_without_site_and_with_other_device_names(tmp_path):
    flight = tmp_path / "noname.mcap"
    write_raw_flight(flight, {"flexpak": ROVER.read_bytes(), "dl4": BASE.read_bytes()}, None)
    r = dgps_flight(
        flight,
        tmp_path / "out.mcap",
        rover_device="flexpak",
        base_device="dl4",
        options=DgpsOptions(ar_mode="continuous"),
    )
    assert r.base.source == "own solution"
    assert r.fixed >= 0.95 * r.rover_epochs


# --------------------------------------------------------------------------------------------
# bad inputs
# --------------------------------------------------------------------------------------------


def test_flight_without_raw_base_is_one_clear_line(tmp_path, gavlab_site):
    flight = tmp_path / "FLIGHT.mcap"
    write_raw_flight(flight, {"rover": ROVER.read_bytes()[:50_000]}, gavlab_site)
    with pytest.raises(FlightFormatError) as e:
        run_cli(str(flight), "-q")
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith(
        f"{flight}: no /raw/base topic (the base receiver's bytes are needed for a baseline"
    )
    assert "/raw/rover" in msg  # says what the flight has
    assert not (tmp_path / "FLIGHT.dgps.mcap").exists()


def test_corrupt_rover_stream_still_processes_the_good_epochs(tmp_path, gavlab_site):
    data = bytearray(ROVER.read_bytes())
    rng = random.Random(7)
    for _ in range(40):  # 40 bursts of garbage through the middle of the log
        i = rng.randrange(50_000, len(data) - 50_000)
        data[i : i + 64] = bytes(rng.randrange(256) for _ in range(64))
    del data[500_000:520_000]  # and a hole, as a dropped connection leaves
    flight = tmp_path / "corrupt.mcap"
    write_raw_flight(flight, {"rover": bytes(data), "base": BASE.read_bytes()}, gavlab_site, 3)
    r = dgps_flight(flight)
    assert 400 < r.rover_epochs < 545
    assert r.fixed >= 0.95 * r.epochs
    lengths = r.length_m[r.quality == "fixed"]
    assert np.all(np.abs(lengths - GAVLAB_LENGTH_M) <= 0.01)
    assert any(n.startswith("/raw/rover: ") and "corrupt" in n for n in r.notes)
    assert "/raw/rover: 3 message(s) without decodable data_b64 skipped" in r.notes
    out = read_flight(tmp_path / "corrupt.dgps.mcap")
    assert len(out[BASELINE_TOPIC]) == r.epochs
    assert not [v for v in check_flight(r.output).violations if BASELINE_TOPIC in v]


def test_bytes_that_are_not_novatel_logs_are_one_line(tmp_path):
    junk = tmp_path / "junk.dat"
    junk.write_bytes(random.Random(1).randbytes(100_000))
    with pytest.raises(DgpsError, match=r"junk\.dat: no observations RTKLIB can read") as e:
        dgps_logs(junk, BASE)
    assert "\n" not in str(e.value)


def test_missing_files_and_bad_options_are_one_line(tmp_path):
    with pytest.raises(DatasError, match="no such file"):
        dgps_logs(tmp_path / "nope.dat", BASE)
    with pytest.raises(ConfigError, match="elevation mask"):
        DgpsOptions(elevation_mask_deg=95)
    with pytest.raises(ConfigError, match="ar mode"):
        DgpsOptions(ar_mode="hold")
    with pytest.raises(ConfigError, match="one input"):
        run_cli("-q")
    with pytest.raises(SystemExit):
        run_cli("--rover", str(ROVER), "--base", str(BASE), "--base-position", "1,2")


def test_given_base_position_and_rinex_2_11(tmp_path):
    site = average_base_position(BASE)
    off = (site.lat_deg + 0.0002, site.lon_deg, site.height_m)  # 22 m north
    r = dgps_logs(
        ROVER,
        BASE,
        options=DgpsOptions(base_position=off, rinex_version="2.11"),
        rinex_dir=tmp_path,
    )
    assert r.base.source == "given"
    assert any("22 m from the base receiver's own mean solution" in n for n in r.notes)
    assert r.fixed >= 0.95 * r.rover_epochs  # 22 m off changes a 1.7 m baseline by < 1 mm
    assert abs(r.length_mean_m - GAVLAB_LENGTH_M) < 0.01
    head = (tmp_path / "test1_rcvr1-rover.obs").read_text().splitlines()[0]
    assert head.split()[0] == "2.11"


def test_ura_index_follows_the_icd_table():
    assert [ura_index(x) for x in (0.0, 2.4, 2.5, 6144.0, 7000.0)] == [0, 0, 1, 14, 15]
    assert ura_index(math.sqrt(4.0)) == 0


def test_receivers_with_no_time_in_common_are_one_line(tmp_path):
    data = ROVER.read_bytes()
    first, second = tmp_path / "first.dat", tmp_path / "second.dat"
    first.write_bytes(data[: len(data) // 3])
    second.write_bytes(data[2 * len(data) // 3 :])
    with pytest.raises(DgpsError, match="have no time in common") as e:
        dgps_logs(second, first)
    assert "\n" not in str(e.value)


def _without(data: bytes, names: set[str]) -> bytes:
    """The log with every frame of the named logs cut out."""
    p = NovatelParser()
    cuts = [
        (r.offset, len(r.raw))
        for r in p.feed(data) + p.flush()
        if getattr(r, "message", None) in names
    ]
    out, i = bytearray(), 0
    for off, n in cuts:
        out += data[i:off]
        i = off + n
    return bytes(out + data[i:])


def test_base_without_its_own_solution_is_placed_by_rtklib_single_point(tmp_path):
    base = tmp_path / "base_noxyz.dat"
    base.write_bytes(_without(BASE.read_bytes(), {"BESTXYZ"}))
    r = dgps_logs(ROVER, base, options=DgpsOptions(base_average=True))
    assert r.base.source == "single-point"
    assert any("holds no position solution of its own" in n for n in r.notes)
    assert math.dist(r.base.ecef, average_base_position(BASE).ecef) < 20.0
    assert r.fixed >= 0.95 * r.rover_epochs
    assert abs(r.length_mean_m - GAVLAB_LENGTH_M) < 0.01


def test_rinex_base_averaged_by_rtklib_single_point():
    r = dgps_rinex(RNX_ROVER, RNX_BASE, RNX_NAV, options=DgpsOptions(base_average=True))
    assert r.base.source == "single-point"
    assert r.fixed >= 110
    assert r.length_mean_m == pytest.approx(RINEX_LENGTH_M, abs=0.02)
