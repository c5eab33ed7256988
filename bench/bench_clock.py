"""GPST clock: accuracy and throughput of datas.clock on a 2-hour synthetic session.

The host clock runs 25 ppm fast; 10 Hz GNSS logs (100 bytes at 115200 baud) reach the host
20 ms after their epoch plus exponential jitter (mean 10 ms), with stalls (no frames, 1-20 s)
and bursts (frames held up to a second, then released in one chunk) at random times (fixed
seed). A 5 Hz load cell (20 bytes at 9600 baud) has a known true GPST. Prints the stamps'
|error| after lock, the time to lock, the stated uncertainty against the achieved error, and
the throughput of ``GpstClock.observe`` and ``GpstClock.host_to_gpst``, against the baseline:
a naive estimator whose offset is the running minimum of (first byte - GPST), with no drift
model (fed the same first-byte-corrected arrivals, so the ratio is the drift model's and the
window's doing).
"""

from __future__ import annotations

import time

import numpy as np

from datas.clock import ClockConfig, GpstClock, HostStamper, first_byte_ns
from datas.gpstime import NS_PER_S, NS_PER_WEEK

S = NS_PER_S
MS = 1_000_000
G0 = 2_300 * NS_PER_WEEK + 123_456 * S
H0 = 5_000 * S
DURATION_S = 7_200.0
DRIFT = 25e-6
LATENCY_MS = 20.0
JITTER_MS = 10.0
SEED = 20057390


def _session(rng: np.random.Generator) -> dict[str, np.ndarray]:
    n = int(DURATION_S * 10)
    g = G0 + np.arange(n, dtype=np.int64) * 100 * MS
    rel = (g - G0) / S
    keep = np.ones(n, dtype=bool)
    for start in rng.uniform(10, DURATION_S - 30, 12):
        keep &= ~((rel >= start) & (rel < start + rng.uniform(1, 20)))
    g = g[keep]
    serial = round(100 * 10 * S / 115_200)
    jitter = np.round(rng.exponential(JITTER_MS * MS, g.size)).astype(np.int64)
    last = np.maximum.accumulate(g + round(LATENCY_MS * MS) + serial + jitter)
    nb = np.full(g.size, 100, dtype=np.int64)
    for start in np.sort(rng.uniform(10, DURATION_S - 10, 60)):
        lo = G0 + round(start * S)
        hi = lo + round(rng.uniform(0.2, 1.0) * S)
        sel = np.flatnonzero((last >= lo) & (last < hi))
        if sel.size:
            last[sel] = hi
            nb[sel] = 100 * (sel.size - np.arange(sel.size))
    last = np.maximum.accumulate(last)
    m = int(DURATION_S * 5)
    glc = G0 + 37 * MS + np.arange(m, dtype=np.int64) * 200 * MS
    lc_last = glc + round(20 * 10 * S / 9_600)
    t = np.concatenate([last, lc_last])
    order = np.argsort(t, kind="stable")
    tt = t[order] - G0
    host = H0 + tt + np.round(tt * DRIFT).astype(np.int64)
    return {
        "kind": np.concatenate([np.zeros(g.size, int), np.ones(m, int)])[order],
        "host": host,
        "nbytes": np.concatenate([nb, np.full(m, 20)])[order],
        "baud": np.concatenate([np.full(g.size, 115_200), np.full(m, 9_600)])[order],
        "gpst": np.concatenate([g, glc])[order],
    }


def _run(ev: dict[str, np.ndarray], cfg: ClockConfig) -> dict[str, object]:
    clock = GpstClock(cfg)
    stamper: HostStamper[int] = HostStamper(clock)
    kind, host, nbytes, baud, gpst = (
        ev[k].tolist() for k in ("kind", "host", "nbytes", "baud", "gpst")
    )
    n_lc = kind.count(1)
    stamp = np.zeros(n_lc, dtype=np.int64)
    unc = np.zeros(n_lc)
    naive = np.zeros(n_lc, dtype=np.int64)
    truth = np.zeros(n_lc, dtype=np.int64)
    hosts = np.zeros(n_lc, dtype=np.int64)
    lmin = round(cfg.reference_min_latency_ms * MS)
    run_min: int | None = None
    lock_host: int | None = None
    j = 0
    for i in range(len(kind)):
        if kind[i] == 0:
            clock.observe(gpst[i], host[i], nbytes[i], baud[i])
            y = first_byte_ns(host[i], nbytes[i], baud[i]) - gpst[i]
            run_min = y if run_min is None or y < run_min else run_min
            continue
        h = first_byte_ns(host[i], nbytes[i], baud[i])
        truth[j] = gpst[i]
        hosts[j] = h
        naive[j] = h - (run_min - lmin) if run_min is not None else 0
        for g, k, u in stamper.stamp(h, j):
            stamp[k], unc[k] = g, u
            if lock_host is None:
                lock_host = host[i]
        j += 1
    return {
        "clock": clock,
        "err": stamp - truth,
        "unc": unc,
        "naive": naive - truth,
        "lock_s": (lock_host - H0) / S if lock_host is not None else float("nan"),
        "after": hosts >= (lock_host if lock_host is not None else hosts[-1] + 1),
    }


def _throughput(ev: dict[str, np.ndarray], cfg: ClockConfig) -> tuple[float, float, float]:
    sel = ev["kind"] == 0
    gpst, host, nbytes, baud = (ev[k][sel].tolist() for k in ("gpst", "host", "nbytes", "baud"))
    clock = GpstClock(cfg)
    obs = clock.observe
    t = time.perf_counter()
    for a, b, c, d in zip(gpst, host, nbytes, baud, strict=True):
        obs(a, b, c, d)
    observe_s = time.perf_counter() - t
    hs = (ev["host"][-1] - np.arange(100_000) * 1_000).tolist()
    conv = clock.host_to_gpst
    conv(hs[0])  # fit computed once, then cached until the next observe
    t = time.perf_counter()
    for h in hs:
        conv(h)
    convert_s = time.perf_counter() - t
    # Interleaved, as in the recorder: a query after every log (refits each time).
    clock = GpstClock(cfg)
    obs, est = clock.observe, clock.estimate
    t = time.perf_counter()
    for a, b, c, d in zip(gpst, host, nbytes, baud, strict=True):
        obs(a, b, c, d)
        est(b)
    both_s = time.perf_counter() - t
    n = len(gpst)
    return n / observe_s, len(hs) / convert_s, n / both_s


def main() -> None:
    rng = np.random.default_rng(SEED)
    ev = _session(rng)
    cfg = ClockConfig(reference_min_latency_ms=LATENCY_MS)
    r = _run(ev, cfg)
    after = r["after"]
    held = np.abs(r["err"][~after]) / MS  # type: ignore[index]
    err = np.abs(r["err"][after]) / MS  # type: ignore[index]
    unc = r["unc"][after] / MS  # type: ignore[index]
    naive = np.abs(r["naive"][after]) / MS  # type: ignore[index]
    n_gnss = int((ev["kind"] == 0).sum())
    st = r["clock"].status()  # type: ignore[attr-defined]
    print(
        f"session: {DURATION_S / 3600:.0f} h, {n_gnss} GNSS logs, {err.size} load-cell readings, "
        f"drift {DRIFT * 1e6:.0f} ppm, latency {LATENCY_MS:.0f} ms + exp({JITTER_MS:.0f} ms), "
        "12 stalls, 60 bursts"
    )
    print(
        f"time to lock: {r['lock_s']:.2f} s; {held.size} readings held until then, released "
        f"with max |error| {held.max():.3f} ms; resets {st.resets}; final drift "
        f"{st.drift_ppm:.2f} +- {st.drift_uncertainty_ppm:.2f} ppm"
    )
    for name, e in (("datas.clock", err), ("naive running-min", naive)):
        print(
            f"|error| after lock, {name:17s}: median {np.median(e):8.4f} ms, "
            f"p99 {np.quantile(e, 0.99):8.4f} ms, max {e.max():8.4f} ms"
        )
    print(
        "ratio naive / datas.clock: median "
        f"{np.median(naive) / np.median(err):,.0f}x, p99 "
        f"{np.quantile(naive, 0.99) / np.quantile(err, 0.99):,.0f}x, "
        f"max {naive.max() / err.max():,.0f}x"
    )
    z = err / unc
    print(
        f"uncertainty: stated median {np.median(unc):.4f} ms (RMS {np.sqrt(np.mean(unc**2)):.4f}), "
        f"achieved median |error| {np.median(err):.4f} ms (RMS {np.sqrt(np.mean(err**2)):.4f}); "
        f"|error| <= u {np.mean(z <= 1):.1%}, <= 3u {np.mean(z <= 3):.1%}"
    )
    obs, conv, both = _throughput(ev, cfg)
    print(
        f"throughput: observe {obs:,.0f} calls/s, host_to_gpst {conv:,.0f} calls/s, "
        f"observe + estimate interleaved {both:,.0f} pairs/s"
    )


if __name__ == "__main__":
    main()
