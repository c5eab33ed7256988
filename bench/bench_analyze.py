"""`datas analyze` on a 30-minute flight: wall time, against reading the file alone.

Simulates Flight 9 (3 x 10 min at 15 / 30 / 45 m, baseline page) once, writes it to a flight
file, then times :func:`datas.postproc.analyze` (positions, segments, wind, drag, spectra;
no plots) and the full report folder (`datas analyze`: HTML, Markdown, JSON, PNG), each
against the named baseline: :func:`datas.flight.read_flight` of the same file.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from datas.flight import read_flight
from datas.postproc import analyze
from datas.postproc.report import write_report
from datas.sim.config import flight9
from datas.sim.output import FlightSpec, simulate_flight, write_flight


def _best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "flight9-30min.mcap"
        write_flight(path, simulate_flight(flight9(), FlightSpec(segment_s=600.0), seed=1))
        size_mb = path.stat().st_size / 1e6
        t_read = _best(lambda: read_flight(path))
        t_analyze = _best(lambda: analyze(path))
        a = analyze(path)
        t_report = _best(lambda: write_report(a, Path(tmp) / "report"), repeat=1)
        print(f"flight: 3 x 10 min, {size_mb:.1f} MB")
        print(f"baseline read_flight:        {t_read:6.2f} s")
        print(f"analyze (tables, no plots):  {t_analyze:6.2f} s  ({t_analyze / t_read:.1f}x read)")
        print(
            f"report folder (HTML/PNG):    {t_report:6.2f} s  "
            f"({(t_analyze + t_report) / t_read:.1f}x read, with analyze)"
        )
        total = t_analyze + t_report
        print(f"30 min of flight in {total:.1f} s: {1800 / total:.0f}x real time")


if __name__ == "__main__":
    main()
