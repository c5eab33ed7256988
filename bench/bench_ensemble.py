"""Ensemble throughput: where the members run (datas.ensemble.make_executor).

Runs the same small ensemble (simulate, write the flight file, read back its summaries) on
one local process, two local processes and a two-worker Dask LocalCluster, and prints the
throughput in simulated seconds per wall second, the startup cost of each executor, and
the overhead per task (the round trip of a task that takes the same arguments and returns
a summary of the same size but does no work). From the measured task time and overhead it
prints how an ensemble would scale to N workers: total = n_tasks * (t_task + overhead) / N
(no better than one task's time: a diagnosis waits for each batch of ``seeds`` members).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import Executor, ProcessPoolExecutor

import pandas as pd

from datas.diagnose.simsource import Nuisance, simulate_summaries
from datas.diagnose.summaries import SummaryConfig
from datas.ensemble import make_executor
from datas.sim.config import SimConfig
from datas.sim.output import FlightSpec

SPEC = FlightSpec(lengths_m=(15.0, 30.0), segment_s=60.0, spinup_s=30.0, truth_rate_hz=0.0)
N_TASKS = 12
N_TRIVIAL = 100
SIM_S = sum(SPEC.durations()) + SPEC.spinup_s * len(SPEC.lengths_m)  # simulated s a member


def _args(seed: int) -> tuple:
    return (SimConfig(), SPEC, {}, seed, Nuisance.for_duration(120.0), SummaryConfig())


def _echo(cfg, spec, settings, seed, nuisance, summary_cfg) -> pd.Series:
    """A member's arguments in, a member-sized result out, no work."""
    return pd.Series([float(seed)] * 104, index=[f"k{i}" for i in range(104)])


def _warm(ex: Executor, width: int) -> None:
    # imports and numba's compilation on every worker, outside the timings
    for f in [ex.submit(simulate_summaries, *_args(900 + i)) for i in range(2 * width)]:
        f.result()


def _measure(ex: Executor, width: int) -> dict[str, float]:
    _warm(ex, width)
    t = time.perf_counter()
    futs = [ex.submit(simulate_summaries, *_args(1000 + i)) for i in range(N_TASKS)]
    results = [f.result() for f in futs]
    ens_s = time.perf_counter() - t
    t = time.perf_counter()
    for i in range(20):
        ex.submit(_echo, *_args(i)).result()
    latency = (time.perf_counter() - t) / 20
    t = time.perf_counter()
    for f in [ex.submit(_echo, *_args(i)) for i in range(N_TRIVIAL)]:
        f.result()
    amortized = (time.perf_counter() - t) / N_TRIVIAL
    return {
        "ensemble_s": ens_s,
        "throughput": N_TASKS * SIM_S / ens_s,
        "latency_s": latency,
        "overhead_s": amortized,
        "checksum": float(sum(r.sum() for r in results)),
    }


def main() -> None:
    print(
        f"ensemble: {N_TASKS} members of {SIM_S:.0f} simulated s "
        f"({len(SPEC.lengths_m)} segments); trivial tasks: {N_TRIVIAL}"
    )
    runs: dict[str, dict[str, float]] = {}
    setups = [
        ("1 process", 1, lambda: _Pool(1)),
        ("2 processes", 2, lambda: _Pool(2)),
        ("LocalCluster 2 workers", 2, lambda: make_executor(cluster="local:2")),
    ]
    for name, width, factory in setups:
        t = time.perf_counter()
        with factory() as ex:
            start = time.perf_counter() - t
            r = _measure(ex, width)
        r["startup_s"] = start
        r["width"] = width
        runs[name] = r
        print(
            f"{name:24s}: {r['throughput']:6.1f} sim-s/wall-s ({r['ensemble_s']:5.2f} s), "
            f"startup {start:4.1f} s, round trip {1e3 * r['latency_s']:6.2f} ms, "
            f"overhead {1e3 * r['overhead_s']:6.2f} ms/task",
            flush=True,
        )
    sums = {round(r["checksum"], 9) for r in runs.values()}
    print(f"same numbers on every executor: {len(sums) == 1}")

    t_task = runs["1 process"]["ensemble_s"] / N_TASKS
    print(f"\nper-member time on one process: t_task = {t_task:.3f} s")
    n = 96
    print(f"predicted wall time of {n} members (total = n*(t_task+overhead)/N, >= t_task):")
    print("  N            " + "  ".join(f"{k:>8d}" for k in (1, 2, 4, 8, 16, 32, 64)))
    for name in ("2 processes", "LocalCluster 2 workers"):
        ov = runs[name]["overhead_s"]
        row = [max(n * (t_task + ov) / k, t_task + ov) for k in (1, 2, 4, 8, 16, 32, 64)]
        print(f"  {name[:12]:12s} " + "  ".join(f"{x:7.1f}s" for x in row))
    ov = runs["LocalCluster 2 workers"]["overhead_s"]
    eff = runs["LocalCluster 2 workers"]["throughput"] / (2 * runs["1 process"]["throughput"])
    print(
        f"Dask overhead is {100 * ov / t_task:.1f} % of a member here; it matters once a "
        f"member is shorter than ~{ov * 20:.2f} s (5 %). Measured 2-worker efficiency: "
        f"{100 * eff:.0f} %. A diagnosis submits one batch of `seeds` members at a time, "
        f"so N above --seeds only helps with `datas batch --parallel`; "
        f"N for 90 % efficiency at overhead {1e3 * ov:.1f} ms: any N <= n_tasks "
        f"(per-task cost dominates: {math.floor(t_task / max(ov, 1e-9))}x the overhead)."
    )


class _Pool:
    """A ProcessPoolExecutor as a context manager of the same shape as make_executor."""

    def __init__(self, n: int) -> None:
        self.n = n

    def __enter__(self) -> ProcessPoolExecutor:
        self.ex = ProcessPoolExecutor(self.n)
        return self.ex

    def __exit__(self, *exc: object) -> None:
        self.ex.shutdown()


if __name__ == "__main__":
    main()
