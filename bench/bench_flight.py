"""Flight-file throughput: datas' writer and reader against the bare `mcap` library.

Prints messages per second for writing and reading 100,000 Tension messages, and the
ratio to the same work done with `mcap`'s Writer and a plain JSON decode (the baseline).
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from datas.flight import FlightWriter, read_flight
from datas.gpstime import GPS_EPOCH_POSIX_NS, gpst_ns_to_week_tow

N = 100_000
T0 = 783_615_613 * 10**9


def _ours(path: Path) -> tuple[float, float]:
    t = time.perf_counter()
    with FlightWriter(path) as w:
        for i in range(N):
            w.write(
                "/loadcell/tension",
                "datas.Tension",
                {"tension_n": 150.0 + i % 7, "raw": "x"},
                gpst_ns=T0 + i * 200_000_000,
            )
    write_s = time.perf_counter() - t
    t = time.perf_counter()
    df = read_flight(path)["/loadcell/tension"]
    assert len(df) == N
    return write_s, time.perf_counter() - t


def _bare(path: Path) -> tuple[float, float]:
    t = time.perf_counter()
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        w.start()
        sid = w.register_schema("datas.Tension", "jsonschema", b"{}")
        ch = w.register_channel("/loadcell/tension", "json", sid)
        for i in range(N):
            g = T0 + i * 200_000_000
            week, tow = gpst_ns_to_week_tow(g)
            data = json.dumps(
                {"gps_week": week, "tow_s": tow, "tension_n": 150.0 + i % 7, "raw": "x"}
            ).encode()
            w.add_message(ch, g + GPS_EPOCH_POSIX_NS, data, g + GPS_EPOCH_POSIX_NS)
        w.finish()
    write_s = time.perf_counter() - t
    t = time.perf_counter()
    with open(path, "rb") as fh:
        rows = [json.loads(m.data) for _, _, m in make_reader(fh).iter_messages()]
    assert len(rows) == N
    return write_s, time.perf_counter() - t


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        ow, orr = _ours(Path(d) / "ours.mcap")
        bw, br = _bare(Path(d) / "bare.mcap")
    print(f"write: datas {N / ow:,.0f} msg/s, bare mcap {N / bw:,.0f} msg/s, ratio {bw / ow:.2f}")
    print(
        f"read : datas {N / orr:,.0f} msg/s (to DataFrame), bare mcap {N / br:,.0f} msg/s "
        f"(to dicts), ratio {br / orr:.2f}"
    )


if __name__ == "__main__":
    main()
