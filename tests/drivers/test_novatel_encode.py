"""The NovAtel encoder: round trips through NovatelParser, and byte equality with real frames."""

from __future__ import annotations

import math
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from datas.drivers.novatel import NovatelMessage, NovatelParser, NovatelPosition
from datas.drivers.novatel_encode import (
    ecef_sigmas,
    encode_bestpos,
    encode_bestxyz,
    encode_bestxyz_ecef,
    encode_message,
    geodetic_to_ecef,
    novatel_crc32,
)

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "novatel"
needs_data = pytest.mark.skipif(
    not DATA.is_dir(),
    reason=f"real NovAtel logs not found at {DATA} (a clone outside the workplace)",
)


def parse(data: bytes, **options) -> list:
    parser = NovatelParser(**options)
    return parser.feed(data) + parser.flush()


def header_args(raw: bytes) -> dict:
    """The header fields of a real binary frame, read with the OEM4 layout."""
    (port,) = struct.unpack_from("<B", raw, 7)
    sequence, idle, _tstat, _week, _ms, rx_status, crc, sw = struct.unpack_from(
        "<HBBHIIHH", raw, 10
    )
    return dict(
        port=port,
        sequence=sequence,
        idle_time=idle,
        receiver_status=rx_status,
        msg_def_crc=crc,
        sw_version=sw,
        message_type_bits=raw[6] & 0x1F,
    )


class TestCrc:
    def test_crc_is_zlib_reflected_without_xors(self):
        for data in (b"", b"123456789", bytes(range(256)) * 3):
            assert novatel_crc32(data) == zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF
        crc = 0  # bit by bit: reflected polynomial 0xEDB88320, register starting at 0
        for byte in b"123456789":
            crc ^= byte
            for _ in range(8):
                crc = (crc >> 1) ^ 0xEDB88320 if crc & 1 else crc >> 1
        assert novatel_crc32(b"123456789") == crc

    def test_frames_carry_their_crc(self):
        frame = encode_bestpos(2000, 1.0, 45.0, -73.0, 10.0, 1.0, 1.0, 1.0)
        assert struct.unpack("<I", frame[-4:])[0] == novatel_crc32(frame[:-4])
        text = encode_bestpos(2000, 1.0, 45.0, -73.0, 10.0, 1.0, 1.0, 1.0, fmt="ascii")
        body, crc = text[1:].rstrip(b"\r\n").split(b"*")
        assert int(crc, 16) == novatel_crc32(body)


@needs_data
class TestRealFrames:
    def test_bestposb_byte_for_byte(self):
        readings = parse((DATA / "oem7drv/bestpos.gps").read_bytes())
        positions = [r for r in readings if isinstance(r, NovatelPosition)]
        assert len(positions) == 5
        for p in positions:
            extra = {
                k: p.fields[k]
                for k in ("base_id", "diff_age", "solution_age", "num_soln_L1_svs",
                          "num_soln_multi_svs", "ext_sol_stat", "gal_and_bds_mask",
                          "gps_and_glo_mask")
            }  # fmt: skip
            frame = encode_bestpos(
                p.gps_week,
                p.tow_s,
                p.lat_deg,
                p.lon_deg,
                p.height_m,
                p.sigma_lat_m,
                p.sigma_lon_m,
                p.sigma_height_m,
                p.solution_status,
                p.position_type,
                p.num_sats,
                undulation_m=p.undulation_m,
                num_tracked=p.num_tracked,
                datum=p.datum,
                fields=extra,
                time_status=p.time_status,
                **header_args(p.raw),
            )
            assert frame == p.raw

    def test_bestxyzb_byte_for_byte(self):
        data = (DATA / "gavlab/test1_rcvr1.dat").read_bytes()[:150_000]
        xyz = [r for r in parse(data) if isinstance(r, NovatelPosition)]
        assert len(xyz) > 50
        for p in xyz:
            f = p.fields
            frame = encode_bestxyz_ecef(
                p.gps_week,
                p.tow_s,
                f["x"],
                f["y"],
                f["z"],
                f["x_std_dev"],
                f["y_std_dev"],
                f["z_std_dev"],
                p.solution_status,
                p.position_type,
                p.num_sats,
                num_tracked=p.num_tracked,
                fields={k: v for k, v in f.items() if k not in ("x", "y", "z")},
                time_status=p.time_status,
                **header_args(p.raw),
            )
            assert frame == p.raw

    @pytest.mark.parametrize(
        "name",
        ["gavlab/ParsingData.GPS", "oem7drv/bestpos.gps", "rtklib/rtklib_oemv_200911218.gps"],
    )
    def test_any_decoded_log_encodes_back(self, name):
        """Every binary log EDIE decodes, re-encoded from its fields, decodes the same.

        All but a handful are byte-identical; BESTPOS/PSRPOS of OEMV firmware keep bytes after
        the NUL of their base station id that decoding does not keep.
        """
        readings = parse((DATA / name).read_bytes(), decompress_rangecmp=False)
        logs = [
            r
            for r in readings
            if isinstance(r, NovatelMessage | NovatelPosition)
            and r.format == "BINARY"
            and r.fields is not None
        ]
        assert logs
        for r in logs:
            frame = encode_message(
                r.message,
                r.fields,
                gps_week=r.gps_week,
                tow_s=r.tow_s,
                time_status=r.time_status,
                **header_args(r.raw),
            )
            again = parse(frame, decompress_rangecmp=False)
            assert len(again) == 1 and again[0].fields == r.fields
            if frame != r.raw:
                assert r.message in ("BESTPOS", "PSRPOS") and len(frame) == len(r.raw)
                differ = {i for i, (a, b) in enumerate(zip(frame, r.raw, strict=True)) if a != b}
                body_id = set(range(28 + 53, 28 + 56))  # char[4] base id, after its NUL
                crc = set(range(len(frame) - 4, len(frame)))
                assert differ <= body_id | crc and r.raw[28 + 52] == 0


class TestRoundTrip:
    @settings(max_examples=60, deadline=None)
    @given(
        week=st.integers(1000, 3000),
        ms=st.integers(0, 604_799_999),
        lat=st.floats(-89.9, 89.9),
        lon=st.floats(-180.0, 180.0),
        h=st.floats(-100.0, 20_000.0),
        und=st.floats(-100.0, 100.0, width=32),  # the log holds a float32
        sig=st.tuples(*[st.floats(0.0625, 100.0, width=32)] * 3),
        status=st.sampled_from(["SOL_COMPUTED", "INSUFFICIENT_OBS", "COV_TRACE"]),
        ptype=st.sampled_from(["SINGLE", "PSRDIFF", "NARROW_INT", "L1_FLOAT", "NONE"]),
        nsats=st.integers(0, 40),
        fmt=st.sampled_from(["binary", "ascii", "abbrev"]),
    )
    def test_bestpos(self, week, ms, lat, lon, h, und, sig, status, ptype, nsats, fmt):
        tow = ms / 1000.0
        frame = encode_bestpos(
            week, tow, lat, lon, h, *sig, status, ptype, nsats, undulation_m=und, fmt=fmt
        )
        (p,) = parse(frame + (b"\r\n" if fmt == "abbrev" else b""))
        assert isinstance(p, NovatelPosition) and p.message == "BESTPOS"
        assert (p.gps_week, p.tow_s) == (week, tow)
        assert (p.solution_status, p.position_type, p.num_sats) == (status, ptype, nsats)
        # binary is exact but for the float32 undulation; ASCII keeps 11 decimals of a degree,
        # 4 of a metre
        tol_deg, tol_m = (1e-12, 1e-6) if fmt == "binary" else (6e-12, 2e-4)
        assert p.lat_deg == pytest.approx(lat, abs=tol_deg)
        assert p.lon_deg == pytest.approx(lon, abs=tol_deg)
        assert p.height_m == pytest.approx(h, abs=tol_m)
        for got, want in zip((p.sigma_lat_m, p.sigma_lon_m, p.sigma_height_m), sig, strict=True):
            assert got == pytest.approx(want, rel=1e-6, abs=1e-4 if fmt != "binary" else 0)

    @settings(max_examples=40, deadline=None)
    @given(
        lat=st.floats(-89.0, 89.0),
        lon=st.floats(-180.0, 180.0),
        h=st.floats(-100.0, 20_000.0),
        sig=st.tuples(*[st.floats(0.01, 10.0)] * 3),
    )
    def test_bestxyz(self, lat, lon, h, sig):
        frame = encode_bestxyz(2100, 100.5, lat, lon, h, *sig, num_sats=8)
        (p,) = parse(frame)
        assert p.message == "BESTXYZ" and p.format == "BINARY"
        # pyproj's ECEF -> geodetic in the parser iterates to about 1e-11 degree
        assert abs(p.lat_deg - lat) * 111_320 < 1e-5
        assert abs(p.lon_deg - lon) * 111_320 * math.cos(math.radians(lat)) < 1e-5
        assert p.height_m == pytest.approx(h, abs=1e-5)
        # X, Y, Z sigmas hold the diagonal only: the variance is kept in total
        total = sum(s * s for s in sig)
        got = p.sigma_lat_m**2 + p.sigma_lon_m**2 + p.sigma_height_m**2
        assert got == pytest.approx(total, rel=1e-5)

    def test_geodetic_to_ecef_is_pyprojs(self):
        pyproj = pytest.importorskip("pyproj")
        to_ecef = pyproj.Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
        rng = np.random.default_rng(3)
        for lat, lon, h in zip(rng.uniform(-90, 90, 50), rng.uniform(-180, 180, 50),
                               rng.uniform(-500, 30_000, 50), strict=True):  # fmt: skip
            want = to_ecef.transform(lon, lat, h)
            assert geodetic_to_ecef(lat, lon, h) == pytest.approx(want, abs=1e-6)

    def test_bestxyz_sigmas_exact_on_the_axes(self):
        (p,) = parse(encode_bestxyz(2100, 0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0))
        assert (p.sigma_lat_m, p.sigma_lon_m, p.sigma_height_m) == pytest.approx((1, 2, 3))
        assert ecef_sigmas(0.0, 0.0, 1.0, 2.0, 3.0) == pytest.approx((3.0, 2.0, 1.0))

    def test_simulated_trajectory_as_a_receiver_stream(self):
        rng = np.random.default_rng(5)
        n = 200
        t = 345_600.0 + 0.1 * np.arange(n)  # 10 Hz
        lat = 45.5 + 1e-5 * np.cumsum(rng.normal(size=n))
        lon = -73.6 + 1e-5 * np.cumsum(rng.normal(size=n))
        h = 100.0 + np.cumsum(rng.normal(size=n))
        stream = b"".join(
            encode_bestpos(2350, t[i], lat[i], lon[i], h[i], 0.02, 0.02, 0.05, "SOL_COMPUTED",
                           "NARROW_INT", 9, undulation_m=-30.5)
            + (b"<OK\r\n[COM1]" if i % 50 == 0 else b"")
            for i in range(n)
        )  # fmt: skip
        parser = NovatelParser()
        got = []
        for i in range(0, len(stream), 37):
            got += [r for r in parser.feed(stream[i : i + 37]) if isinstance(r, NovatelPosition)]
        assert len(got) == n and parser.stats.bad_frames == 0
        assert [r.tow_s for r in got] == pytest.approx(t, abs=5e-4)
        assert [r.lat_deg for r in got] == pytest.approx(lat, abs=1e-12)
        assert [r.height_m for r in got] == pytest.approx(h, abs=1e-6)
        assert {r.position_type for r in got} == {"NARROW_INT"}


class TestEncodeOptions:
    def test_msg_def_crc_without_a_class_is_written(self):
        for fmt in ("binary", "ascii"):
            frame = encode_bestpos(2000, 1.0, 45, -73, 10, 1, 1, 1, fmt=fmt, msg_def_crc=0x1234)
            (p,) = parse(frame)
            assert isinstance(p, NovatelPosition)
        binary = encode_bestpos(2000, 1.0, 45, -73, 10, 1, 1, 1, msg_def_crc=0x1234)
        assert struct.unpack_from("<H", binary, 24)[0] == 0x1234

    def test_abbreviated_form(self):
        frame = encode_bestpos(2000, 1.0, 45, -73, 10, 1, 1, 1, fmt="abbrev")
        assert frame.startswith(b"<BESTPOS ") and frame.endswith(b"\r\n")

    @pytest.mark.parametrize(
        "kwargs, match",
        [
            (dict(solution_status="SOLVED"), "SolStatus"),
            (dict(fmt="json"), "fmt"),
            (dict(time_status="GOOD"), "time status"),
            (dict(fields={"no_such_field": 1}), "no field"),
        ],
    )
    def test_bad_input_names_the_value(self, kwargs, match):
        with pytest.raises(ValueError, match=match):
            encode_bestpos(2000, 1.0, 45, -73, 10, 1, 1, 1, **kwargs)

    def test_unknown_log(self):
        with pytest.raises(ValueError, match="NOSUCHLOG"):
            encode_message("NOSUCHLOG", {}, gps_week=1, tow_s=0.0)
