"""NovatelParser on real receiver logs (../shared/data/novatel, see its README)."""

from __future__ import annotations

import functools
import random
import struct
import zlib
from collections import Counter, defaultdict
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import datas.drivers._novatel_fields as nf
from datas.drivers.novatel import (
    NovatelMessage,
    NovatelParser,
    NovatelPosition,
    NovatelResponse,
    NovatelStats,
)

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "novatel"
pytestmark = pytest.mark.skipif(
    not DATA.is_dir(),
    reason=f"real NovAtel logs not found at {DATA} (a clone outside the workplace)",
)

LOGS = [
    "edie/edie_BESTPOS.GPS",
    "edie/edie_BESTPOS_crlf.GPS",
    "edie/edie_BESTUTMBIN.GPS",
    "edie/edie_abbreviated_ascii_sync_error.ASC",
    "edie/edie_ascii_sync_error.ASC",
    "edie/edie_binary_sync_error.BIN",
    "edie/edie_short_binary_sync_error.BIN",
    "gavlab/OneEach.ASC",
    "gavlab/OneEach.GPS",
    "gavlab/ParsingData.ASC",
    "gavlab/ParsingData.GPS",
    "gavlab/PropakWithGlonass.GPS",
    "gavlab/ascii_version_test_data_oem4_span.log",
    "gavlab/ascii_version_test_data_oem5_dlv3.log",
    "gavlab/test1_rcvr1.dat",
    "gavlab/test1_rcvr1.ASC",
    "gavlab/test1_rcvr2.dat",
    "gavlab/test2_rcvr1.dat",
    "gavlab/test2_rcvr2.dat",
    "oem7drv/bestpos.gps",
    "oem7drv/rxstatus.gps",
    "oem7drv/time.gps",
    "rtklib/rtklib_oemv_200911218.gps",
    "rtklib/rtklib_oem3_20090410.gps",
]


def read(name: str) -> bytes:
    return (DATA / name).read_bytes()


def parse(data: bytes, chunks: list[int] | None = None, **options) -> tuple[list, NovatelStats]:
    """All readings of `data` (fed whole, or in pieces of the given sizes) and the stats."""
    parser = NovatelParser(**options)
    out = []
    if chunks is None:
        out += parser.feed(data)
    else:
        i = 0
        for size in chunks:
            out += parser.feed(data[i : i + size])
            i += size
        out += parser.feed(data[i:])
    out += parser.flush()
    return out, parser.stats


@functools.cache
def parsed(name: str) -> tuple[list, NovatelStats]:
    """`parse` of a whole log, once per test session (readings are not mutated by tests)."""
    return parse(read(name))


def random_chunks(n: int, seed: int, largest: int) -> list[int]:
    rng = random.Random(seed)
    sizes, total = [], 0
    while total < n:
        sizes.append(rng.randint(1, largest))
        total += sizes[-1]
    return sizes


def novatel_crc(data: bytes) -> int:
    """NovAtel CRC-32 from zlib: reflected 0xEDB88320, init 0, no final xor.

    zlib.crc32(data, value) starts its register at ~value and xors the result with ~0; starting
    from ~0xFFFFFFFF = 0 and undoing the final xor gives NovAtel's.
    """
    return zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF


def bitwise_crc(data: bytes) -> int:
    """The same CRC, bit by bit, as the OEM4 manual prints it (CalculateBlockCRC32)."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xEDB88320 if crc & 1 else crc >> 1
    return crc


def binary_frames(data: bytes) -> tuple[list[int], list[int], list[int]]:
    """Independent scan for OEM4 binary frames: offsets of good, bad-CRC and truncated ones."""
    good, bad, cut = [], [], []
    i = 0
    while (j := data.find(b"\xaa\x44\x12", i)) >= 0 and j + 28 <= len(data):
        end = j + data[j + 3] + struct.unpack_from("<H", data, j + 8)[0] + 4
        if end > len(data):
            cut.append(j)
            i = j + 1
        elif novatel_crc(data[j : end - 4]) == struct.unpack_from("<I", data, end - 4)[0]:
            good.append(j)
            i = end
        else:
            bad.append(j)
            i = j + 1
    return good, bad, cut


def no_offset(r):
    """A reading without its stream position, to compare readings of different streams."""
    return replace(r, offset=0)


# --------------------------------------------------------------------------------------------


class TestChunking:
    @pytest.mark.parametrize("name", LOGS)
    def test_random_chunks_same_as_whole(self, name):
        data = read(name)
        whole, stats = parsed(name)
        for seed, largest in ((1, 7), (2, 700), (3, 5000)):
            if largest < 100 and len(data) > 100_000:
                continue  # keeps the suite fast; the small chunks run on the smaller files
            pieces, pieces_stats = parse(data, random_chunks(len(data), seed, largest))
            assert pieces == whole, f"{name}: seed {seed}"
            assert pieces_stats == stats
        assert stats.bytes == len(data)
        # every reading says where its bytes are in the stream, in order
        offsets = [r.offset for r in whole]
        assert offsets == sorted(offsets)
        for r in whole:
            assert data[r.offset : r.offset + len(r.raw)] == r.raw

    @pytest.mark.parametrize(
        "name",
        [
            "gavlab/OneEach.GPS",
            "edie/edie_BESTUTMBIN.GPS",
            "gavlab/ascii_version_test_data_oem5_dlv3.log",
            "oem7drv/bestpos.gps",
        ],
    )
    def test_one_byte_chunks(self, name):
        data = read(name)
        assert parse(data, [1] * len(data)) == parse(data)


class TestRealLogs:
    def test_counts_test1_rcvr1(self):
        _, s = parsed("gavlab/test1_rcvr1.dat")
        assert s.by_name == {"GPSEPHEM": 14, "BESTXYZ": 556, "RANGE": 545}
        assert (s.bad_frames, s.truncated_frames, s.positions) == (2, 1, 556)

    def test_every_position_log_gives_a_position(self):
        readings, s = parsed("gavlab/OneEach.GPS")
        kinds = Counter((type(r).__name__, getattr(r, "message", None)) for r in readings)
        assert kinds[("NovatelPosition", "BESTPOS")] == 2  # one binary, one abbreviated
        assert kinds[("NovatelPosition", "BESTXYZ")] == 1
        assert kinds[("NovatelPosition", "PSRXYZ")] == 1
        assert s.undecoded == 1  # RXHWLEVELS (id 195): no definition in EDIE
        undecoded = [r for r in readings if isinstance(r, NovatelMessage) and r.fields is None]
        assert [(r.message, r.message_id) for r in undecoded] == [("ID195", 195)]

    def test_height_is_ellipsoidal(self):
        readings, _ = parsed("oem7drv/bestpos.gps")
        p = next(r for r in readings if isinstance(r, NovatelPosition))
        hgt = nf.pick(p.fields, "hgt")
        assert p.height_m == pytest.approx(hgt + p.undulation_m)
        assert p.undulation_m == -17.0 and p.datum == "WGS84"
        assert (p.solution_status, p.position_type, p.num_sats) == ("SOL_COMPUTED", "SINGLE", 16)
        assert set(p.to_gnss_position()) == {
            "gps_week", "tow_s", "lat_deg", "lon_deg", "height_m", "sigma_lat_m",
            "sigma_lon_m", "sigma_height_m", "solution_status", "position_type", "num_sats",
        }  # fmt: skip

    def test_xyz_converted_near_bestpos(self):
        # PropakWithGlonass holds BESTPOS and BESTXYZ of one static antenna
        readings, _ = parsed("gavlab/PropakWithGlonass.GPS")
        llh = [r for r in readings if isinstance(r, NovatelPosition) and r.message == "BESTPOS"]
        xyz = [r for r in readings if isinstance(r, NovatelPosition) and r.message == "BESTXYZ"]
        assert llh and xyz
        a, b = llh[0], xyz[0]
        assert abs(a.lat_deg - b.lat_deg) * 111_000 < 20
        assert abs(a.height_m - b.height_m) < 20
        assert b.sigma_lat_m > 0 and b.undulation_m is None

    def test_week_resolver_hook(self):
        data = read("oem7drv/time.gps")
        plain, _ = parse(data)
        shifted, _ = parse(data, week_resolver=lambda w: w + 1024)
        assert [r.gps_week + 1024 for r in plain] == [r.gps_week for r in shifted]
        with pytest.raises(TypeError):
            NovatelParser(week_resolver=3)

    def test_responses_and_prompts(self):
        readings, s = parsed("gavlab/OneEach.GPS")
        replies = [r for r in readings if isinstance(r, NovatelResponse)]
        assert s.responses == len(replies)
        prompts = [r for r in replies if r.kind == "prompt"]
        assert prompts and {r.text for r in prompts} == {"COM1"}
        errors = [r for r in replies if not r.ok]
        assert [r.text for r in errors] == [
            "ERROR:Message is invalid for this model",
            "ERROR:Invalid Message. Field = BESTGPSB",
        ]
        sends = [r for r in replies if r.command == "SEND"]
        assert sends and all(r.ok and r.format == "ASCII" for r in sends)

    def test_rangecmp_expanded(self):
        readings, _ = parse(read("gavlab/test2_rcvr1.dat")[:30_000])
        cmp_ = [r for r in readings if getattr(r, "message", "") == "RANGECMP"]
        assert cmp_ and all(r.obs and len(r.obs) == len(r.fields["range_c_entry"]) for r in cmp_)
        off, _ = parse(read("gavlab/test2_rcvr1.dat")[:30_000], decompress_rangecmp=False)
        assert all(r.obs is None for r in off if getattr(r, "message", "") == "RANGECMP")

    def test_feed_rejects_text(self):
        with pytest.raises(TypeError, match="bytes"):
            NovatelParser().feed("#BESTPOSA")


class TestAsciiTwins:
    """The binary logs against the receiver's own ASCII of the same epochs."""

    @pytest.mark.parametrize(
        "binary, ascii_",
        [
            ("gavlab/ParsingData.GPS", "gavlab/ParsingData.ASC"),
            ("gavlab/OneEach.GPS", "gavlab/OneEach.ASC"),
            ("gavlab/test1_rcvr1.dat", "gavlab/test1_rcvr1.ASC"),
        ],
    )
    def test_positions_agree(self, binary, ascii_):
        def by_epoch(name):
            out = defaultdict(list)
            for r in parsed(name)[0]:
                if isinstance(r, NovatelPosition):
                    out[(r.message, r.gps_week, r.tow_s)].append(r)
            return out

        b, a = by_epoch(binary), by_epoch(ascii_)
        assert a.keys() <= b.keys()  # OneEach.GPS has one abbreviated BESTPOS more
        assert len(a) >= {"gavlab/OneEach.GPS": 3}.get(binary, 80)
        for key, ascii_positions in a.items():
            assert len(ascii_positions) == len(b[key])
            for x, y in zip(b[key], ascii_positions, strict=True):
                assert x.format == "BINARY" and y.format == "ASCII"
                assert (x.solution_status, x.position_type, x.num_sats) == (
                    y.solution_status, y.position_type, y.num_sats,
                )  # fmt: skip
                # ASCII keeps 11 decimals of a degree, 4 of a metre (X, Y, Z too)
                assert abs(x.lat_deg - y.lat_deg) * 111_320 < 2e-4
                assert abs(x.lon_deg - y.lon_deg) * 111_320 < 2e-4
                assert abs(x.height_m - y.height_m) < 2e-4
                for s in ("sigma_lat_m", "sigma_lon_m", "sigma_height_m"):
                    assert abs(getattr(x, s) - getattr(y, s)) < 1e-4


class TestCorruptFrames:
    def test_crc_is_reflected_crc32_without_xors(self):
        data = read("oem7drv/time.gps")
        good, _, _ = binary_frames(data)
        import novatel_edie as ne

        for j in good:
            end = j + 28 + struct.unpack_from("<H", data, j + 8)[0]
            body = data[j:end]
            crc = struct.unpack_from("<I", data, end)[0]
            assert novatel_crc(body) == bitwise_crc(body) == ne.calculate_crc(body) == crc

    @pytest.mark.parametrize(
        "name, bad, cut",
        [("gavlab/test1_rcvr1.dat", 2, 1), ("gavlab/test2_rcvr1.dat", 1, 0)],
    )
    def test_bad_frames_counted_and_the_rest_decoded(self, name, bad, cut):
        data = read(name)
        good_at, bad_at, cut_at = binary_frames(data)
        assert (len(bad_at), len(cut_at)) == (bad, cut)  # checked independently of EDIE
        readings, s = parsed(name)
        assert (s.bad_frames, s.truncated_frames) == (bad, cut)
        binary = {r.offset for r in readings if r.format == "BINARY"}
        assert binary == set(good_at)  # every good frame, before and after the bad ones
        assert max(good_at) > max(bad_at)

    def test_corrupted_crc_in_an_ascii_line(self):
        lines = read("edie/edie_BESTPOS_crlf.GPS").splitlines(keepends=True)[:5]
        broken = bytearray(lines[2])
        broken[40] ^= 0x01  # one bit of the header's seconds
        readings, s = parse(b"".join([lines[0], lines[1], bytes(broken), lines[3], lines[4]]))
        assert len(readings) == 4 and s.bad_frames == 1 and s.resyncs == 1

    @settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(
        junk=st.lists(st.binary(min_size=0, max_size=300), min_size=3, max_size=3),
        flips=st.lists(st.integers(min_value=0, max_value=10**6), max_size=5),
    )
    def test_garbage_never_raises(self, junk, flips):
        frames = read("oem7drv/bestpos.gps")
        ascii_ = read("edie/edie_BESTPOS_crlf.GPS")[:434]
        stream = bytearray(junk[0] + frames + junk[1] + ascii_ + junk[2])
        for f in flips:
            stream[f % len(stream)] ^= 0xFF
        readings, s = parse(bytes(stream))
        assert s.bytes == len(stream)
        untouched, _ = parse(frames)
        if not flips:  # the frames after the junk are all there
            got = [no_offset(r) for r in readings if not isinstance(r, NovatelResponse)]
            want = [no_offset(r) for r in untouched if not isinstance(r, NovatelResponse)]
            assert all(w in got for w in want)


class TestResync:
    def test_lf_and_crlf_bestpos_agree(self):
        lf, s_lf = parsed("edie/edie_BESTPOS.GPS")
        crlf, s_crlf = parsed("edie/edie_BESTPOS_crlf.GPS")
        assert len(lf) == len(crlf) == s_lf.positions == s_crlf.positions == 1000
        assert s_lf.bad_frames == s_crlf.bad_frames == 0
        for a, b in zip(lf, crlf, strict=True):
            assert isinstance(a, NovatelPosition)
            assert replace(a, offset=0, raw=b"") == replace(b, offset=0, raw=b"")
            assert a.raw == b.raw.replace(b"\r\n", b"\n")  # raw is what came in

    @pytest.mark.parametrize(
        "error",
        [
            "edie/edie_ascii_sync_error.ASC",
            "edie/edie_abbreviated_ascii_sync_error.ASC",
            "edie/edie_binary_sync_error.BIN",
            "edie/edie_short_binary_sync_error.BIN",
        ],
    )
    def test_sync_errors_lose_no_position(self, error):
        lf = read("edie/edie_BESTPOS.GPS")[: 216 * 5]
        crlf = read("edie/edie_BESTPOS_crlf.GPS")[: 217 * 5]
        binary = read("oem7drv/bestpos.gps")
        garbage = read(error)
        clean = crlf + binary + lf
        noisy = garbage + crlf + garbage + binary + garbage + lf + garbage[:100]
        want = [no_offset(r) for r in parse(clean)[0] if isinstance(r, NovatelPosition)]
        got, s = parse(noisy)
        got = [no_offset(r) for r in got if isinstance(r, NovatelPosition)]
        assert len(want) == 15 and got == want
        assert s.bad_frames + s.truncated_frames >= 4


class TestMixedStream:
    def test_concatenated_real_pieces_lose_no_frame(self):
        pieces = [
            read("gavlab/OneEach.GPS"),  # binary, abbreviated, #SENDR, <OK, <ERROR, [COM1], PING
            read("edie/edie_BESTPOS.GPS")[:648],  # ASCII ending in bare LF
            read("gavlab/ascii_version_test_data_oem5_dlv3.log"),  # abbreviated VERSION
            read("oem7drv/bestpos.gps"),  # OEM7 binary, short binary INSPVAS, <OK, [COM1]
            read("gavlab/ParsingData.ASC")[:5000].rsplit(b"\r\n", 1)[0] + b"\r\n",
            b"<OK\r\n[COM2]",
            read("gavlab/test1_rcvr1.dat")[:60_000],
            read("edie/edie_BESTUTMBIN.GPS"),  # LF-only <OK and ASCII around a binary BESTUTM
            read("gavlab/ascii_version_test_data_oem4_span.log"),
        ]
        rng = random.Random(7)
        for trial in range(3):
            order = pieces[:] if trial == 0 else rng.sample(pieces, len(pieces))
            want, offset = [], 0
            for piece in order:
                readings, _ = parse(piece)
                want += [replace(r, offset=r.offset + offset) for r in readings]
                offset += len(piece)
            stream = b"".join(order)
            got, s = parse(stream, random_chunks(len(stream), trial, 300))
            assert got == want
            assert s.frames + Counter(r.kind for r in got if isinstance(r, NovatelResponse))[
                "prompt"
            ] == len(want)
            kinds = Counter((type(r).__name__, r.format) for r in got)
            assert kinds[("NovatelPosition", "BINARY")] > 0
            assert kinds[("NovatelPosition", "ASCII")] > 0
            assert kinds[("NovatelPosition", "ABB_ASCII")] > 0
            assert kinds[("NovatelMessage", "ABB_ASCII")] > 0  # VERSION
            assert kinds[("NovatelMessage", "SHORT_BINARY")] > 0  # INSPVAS
            assert kinds[("NovatelResponse", "ABB_ASCII")] > 0
            assert kinds[("NovatelResponse", "PROMPT")] > 0


class TestRtklib:
    """RANGE / RANGECMP observations against RTKLIB 2.4.3's own OEM4 decoder (pyrtklib)."""

    @staticmethod
    def rtklib_obs(data: bytes) -> dict:
        prl = pytest.importorskip("pyrtklib")
        raw = prl.raw_t()
        assert prl.init_raw(raw, prl.STRFMT_OEM4) == 1
        week = prl.Arr1Dint(1)
        out = {}
        for byte in data:
            if prl.input_oem4(raw, byte) == 1:  # 1: observation data
                obs = raw.obs
                for i in range(obs.n):
                    d = obs.data[i]
                    tow = prl.time2gpst(d.time, week)
                    key = (week[0], round(tow, 3), d.sat)
                    out[key] = ([d.P[k] for k in range(2)], [d.L[k] for k in range(2)])
        return out

    @staticmethod
    def our_obs(data: bytes) -> dict:
        prl = pytest.importorskip("pyrtklib")
        out = defaultdict(list)
        for r in parse(data)[0]:
            if isinstance(r, NovatelMessage) and r.obs:
                for o in r.obs:
                    prn = o["sv_prn"]
                    if prn <= 32:
                        sat = prl.satno(prl.SYS_GPS, prn)
                    elif 38 <= prn <= 61:  # OEM4: GLONASS slot + 37
                        sat = prl.satno(prl.SYS_GLO, prn - 37)
                    elif 120 <= prn <= 138:
                        sat = prl.satno(prl.SYS_SBS, prn)
                    else:
                        continue
                    out[(r.gps_week, round(r.tow_s, 3), sat)].append((o["psr"], -o["adr"]))
        return out

    @pytest.mark.parametrize(
        "name, size, epochs",
        [
            ("gavlab/test1_rcvr1.dat", 200_000, 100),  # RANGEB, GPS + GLONASS
            ("gavlab/test2_rcvr1.dat", 100_000, 90),  # RANGECMPB
            ("rtklib/rtklib_oemv_200911218.gps", 100_000, 15),  # RANGECMPB, GPS+GLO+SBAS
        ],
    )
    def test_pseudorange_and_phase_agree(self, name, size, epochs):
        data = read(name)[:size]
        theirs = self.rtklib_obs(data)
        ours = self.our_obs(data)
        assert len({k[:2] for k in theirs}) >= epochs
        assert theirs.keys() <= ours.keys()
        n_p = n_l = 0
        for key, (P, L) in theirs.items():
            for p in P:
                if p:
                    assert min(abs(p - q[0]) for q in ours[key]) < 1e-6, key
                    n_p += 1
            for phase in L:
                # RTKLIB 2.4.3 leaves 1e-9 for a RANGECMP GLONASS phase it cannot unroll
                if abs(phase) > 1.0:
                    assert min(abs(phase - q[1]) for q in ours[key]) < 1e-6, key
                    n_l += 1
        assert n_p > 10 * epochs and n_l > 5 * epochs
