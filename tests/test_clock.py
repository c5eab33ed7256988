"""Tests of datas.clock on synthetic arrivals with a known truth.

The host clock runs 25 ppm fast; 10 Hz GNSS logs of 100 bytes at 115200 baud arrive with a
minimum latency (20 ms unless said) plus exponential jitter, a stall (no frames) and bursts
(frames held by the bridge and released together in one chunk); a 5 Hz load cell's true GPST
is known, and its bytes arrive without jitter of their own (that jitter is not observable, so
it would only blur what is tested here: the clock).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field, replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from datas.clock import (
    ClockConfig,
    ClockNotLockedError,
    GpstClock,
    HostStamper,
    HostWallClock,
    Outcome,
    _Envelope,
    _lower_hull,
    first_byte_ns,
)
from datas.errors import ConfigError, DatasError
from datas.gpstime import NS_PER_S, NS_PER_WEEK

S = NS_PER_S
MS = 1_000_000
G0 = 2_300 * NS_PER_WEEK + 123_456 * S  # GPST at the start (2024)
H0 = 5_000 * S  # host monotonic ns at G0


# --------------------------------------------------------------------------- simulator


@dataclass(frozen=True)
class Host:
    """The host's monotonic clock as a function of GPST: offset, drift, an optional jump."""

    drift_ppm: float = 25.0
    jump_at_s: float | None = None
    jump_s: float = 0.0

    def __call__(self, g: np.ndarray) -> np.ndarray:
        t = np.asarray(g, dtype=np.int64) - G0
        h = H0 + t + np.round(t * (self.drift_ppm * 1e-6)).astype(np.int64)
        if self.jump_at_s is not None:
            h = h + np.where(t >= self.jump_at_s * S, round(self.jump_s * S), 0)
        return h


@dataclass(frozen=True)
class Gnss:
    """A 10 Hz GNSS log stream on one path."""

    path: str | None = None
    latency_ms: float = 20.0  # minimum: epoch to first byte at the host
    jitter_ms: float = 10.0  # mean of the exponential jitter
    rate_hz: float = 10.0
    nbytes: int = 100
    baud: int = 115_200
    stalls: tuple[tuple[float, float], ...] = ()  # (start s, duration s): no frames
    bursts: tuple[tuple[float, float], ...] = ()  # (start s, duration s): held, then released
    gpst_jump: tuple[float, float, float] | None = None  # (start s, duration s, back s)


@dataclass(frozen=True)
class LoadCell:
    """A 5 Hz host-stamped device; its bytes cross a path with a fixed latency, no jitter."""

    rate_hz: float = 5.0
    nbytes: int = 20
    baud: int = 9_600
    latency_ms: float = 0.0


@dataclass
class Events:
    """Everything the host sees, in arrival order."""

    kind: np.ndarray  # 0: GNSS, 1: load cell
    stream: np.ndarray  # index of the GNSS stream
    host: np.ndarray  # host ns of the chunk's arrival
    nbytes: np.ndarray
    baud: np.ndarray
    gpst: np.ndarray  # GNSS: reported epoch; load cell: true GPST of its first byte
    paths: list[str | None] = field(default_factory=list)


def simulate(
    rng: np.random.Generator,
    duration_s: float,
    host: Host,
    streams: list[Gnss],
    loadcell: LoadCell | None = LoadCell(),
) -> Events:
    """Arrivals of the GNSS streams and the load cell over ``duration_s``."""
    parts = []
    for si, sc in enumerate(streams):
        n = int(duration_s * sc.rate_hz)
        g = G0 + np.arange(n, dtype=np.int64) * round(S / sc.rate_hz)
        rel = (g - G0) / S
        keep = np.ones(n, dtype=bool)
        for start, dur in sc.stalls:
            keep &= ~((rel >= start) & (rel < start + dur))
        g = g[keep]
        serial = round(sc.nbytes * 10 * S / sc.baud)
        jitter = np.round(rng.exponential(sc.jitter_ms * MS, g.size)).astype(np.int64)
        last = g + round(sc.latency_ms * MS) + serial + jitter  # GPST of the last byte
        last = np.maximum.accumulate(last)  # one serial line keeps the order
        nb = np.full(g.size, sc.nbytes, dtype=np.int64)
        for start, dur in sc.bursts:
            lo, hi = G0 + round(start * S), G0 + round((start + dur) * S)
            sel = np.flatnonzero((last >= lo) & (last < hi))
            if sel.size:
                last[sel] = hi  # released together, in one chunk
                nb[sel] = sc.nbytes * (sel.size - np.arange(sel.size))
        last = np.maximum.accumulate(last)
        reported = g.copy()
        if sc.gpst_jump is not None:
            start, dur, back = sc.gpst_jump
            rel = (g - G0) / S
            reported[(rel >= start) & (rel < start + dur)] -= round(back * S)
        parts.append((last, 0, si, nb, sc.baud, reported))
    if loadcell is not None:
        n = int(duration_s * loadcell.rate_hz)
        g = G0 + 37 * MS + np.arange(n, dtype=np.int64) * round(S / loadcell.rate_hz)
        serial = round(loadcell.nbytes * 10 * S / loadcell.baud)
        last = g + round(loadcell.latency_ms * MS) + serial
        nb = np.full(n, loadcell.nbytes, dtype=np.int64)
        parts.append((last, 1, -1, nb, loadcell.baud, g))
    t = np.concatenate([p[0] for p in parts])
    order = np.argsort(t, kind="stable")
    cat = lambda i: np.concatenate([np.broadcast_to(p[i], p[0].shape) for p in parts])[order]  # noqa: E731
    return Events(
        kind=cat(1),
        stream=cat(2),
        host=host(t[order]),
        nbytes=cat(3),
        baud=cat(4),
        gpst=cat(5),
        paths=[s.path for s in streams],
    )


@dataclass
class Run:
    """What a run released: per load-cell reading its stamp, uncertainty, and whether held."""

    truth: np.ndarray
    stamp: np.ndarray
    unc: np.ndarray
    held: np.ndarray
    released_at: np.ndarray  # index of the event at which it was released
    clock: GpstClock
    outcomes: list[Outcome]

    @property
    def err(self) -> np.ndarray:
        """stamp - truth, ns."""
        return self.stamp - self.truth


def run(
    ev: Events, cfg: ClockConfig, *, stamper_path: str | None = None, flush: bool = True
) -> Run:
    """Feed the events to a clock and a HostStamper for the load cell."""
    clock = GpstClock(cfg)
    stamper: HostStamper[int] = HostStamper(clock, path=stamper_path)
    lc = np.flatnonzero(ev.kind == 1)
    truth = ev.gpst[lc]
    index = {int(i): j for j, i in enumerate(lc)}
    stamp = np.zeros(lc.size, dtype=np.int64)
    unc = np.full(lc.size, np.nan)
    held = np.zeros(lc.size, dtype=bool)
    released_at = np.full(lc.size, -1)
    outcomes = []
    host, nbytes, baud, gpst, kind, stream = (
        ev.host.tolist(),
        ev.nbytes.tolist(),
        ev.baud.tolist(),
        ev.gpst.tolist(),
        ev.kind.tolist(),
        ev.stream.tolist(),
    )
    for i in range(len(host)):
        if kind[i] == 0:
            path = ev.paths[stream[i]]
            outcomes.append(clock.observe(gpst[i], host[i], nbytes[i], baud[i], path=path))
            continue
        out = stamper.stamp_frame(host[i], nbytes[i], baud[i], index[i])
        if not out or out[-1].payload != index[i]:
            held[index[i]] = True
        for g, j, u in out:
            stamp[j], unc[j], released_at[j] = g, u, i
    if flush:
        for g, j, u in stamper.flush(force=True):
            stamp[j], unc[j], released_at[j] = g, u, len(host)
    return Run(truth, stamp, unc, held, released_at, clock, outcomes)


def scenario(seed: int = 7, duration_s: float = 300.0, **gnss: object) -> Events:
    rng = np.random.default_rng(seed)
    base = Gnss(stalls=((100.0, 5.0),), bursts=((150.0, 1.0), (230.5, 0.6)))
    return simulate(rng, duration_s, Host(), [replace(base, **gnss)])  # type: ignore[arg-type]


KNOWN = ClockConfig(reference_min_latency_ms=20.0)


# --------------------------------------------------------------------------- units


def test_first_byte_ns() -> None:
    assert first_byte_ns(10**9, 100, 115_200) == 10**9 - 8_680_556  # 1000 bits / 115200 bit/s
    assert first_byte_ns(10**9, 100, 115_200.0) == 10**9 - 8_680_556
    assert first_byte_ns(10**9, 20, 9_600, bits_per_byte=11) == 10**9 - 22_916_667
    assert first_byte_ns(123, 0, None) == 123
    with pytest.raises(ValueError, match="baud"):
        first_byte_ns(10**9, 10, None)
    with pytest.raises(ValueError, match="nbytes"):
        first_byte_ns(10**9, -1, 9600)


def test_numpy_integers_in_python_ints_out() -> None:
    clock = GpstClock(KNOWN)
    ev = scenario(duration_s=20.0)
    for i in np.flatnonzero(ev.kind == 0):  # numpy int64 scalars straight from the arrays
        clock.observe(ev.gpst[i], ev.host[i], ev.nbytes[i], ev.baud[i])
    g = clock.host_to_gpst(ev.host[-1])
    assert type(g) is int
    h = first_byte_ns(int(ev.host[-1]), 100, 115_200)
    assert clock.stamp_frame(ev.host[-1], 100, 115_200) == clock.host_to_gpst(h)
    with pytest.raises(TypeError):
        clock.host_to_gpst(1.5e12)  # type: ignore[arg-type]
    with pytest.raises(ClockNotLockedError, match="points over"):
        clock.host_to_gpst(int(ev.host[-1]) + 10_000 * S)  # holdover beyond the limit


def test_config_is_checked() -> None:
    with pytest.raises(ConfigError, match="window_s"):
        ClockConfig(window_s=0)
    with pytest.raises(ConfigError, match="min_points"):
        ClockConfig(min_points=2)
    with pytest.raises(ConfigError, match="min_span_s"):
        ClockConfig(window_s=10, min_span_s=20)
    with pytest.raises(ConfigError, match="reference path"):
        ClockConfig(path_latency_ms={"base": 3.0})
    with pytest.raises(ConfigError, match="path_latency_ms"):
        ClockConfig(path_latency_ms={"rover": "fast"})
    cfg = ClockConfig(path_latency_ms={"rover": 17})
    assert cfg.path_latency_ms == (("rover", 17.0),)
    assert issubclass(ClockNotLockedError, DatasError)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 1000), st.integers(-1000, 1000)), min_size=1, max_size=40))
def test_lower_hull_is_below_every_point_and_convex(pts: list[tuple[int, int]]) -> None:
    pts = sorted(set(pts))
    hx, hy = _lower_hull([float(x) for x, _ in pts], [float(y) for _, y in pts])
    assert hx == sorted(set(hx))
    # Convex (left turns only), and every point on or above it.
    for i in range(len(hx) - 2):
        cross = (hx[i + 1] - hx[i]) * (hy[i + 2] - hy[i]) - (hy[i + 1] - hy[i]) * (
            hx[i + 2] - hx[i]
        )
        assert cross > 0
    for x, y in pts:
        assert y >= np.interp(x, hx, hy) - 1e-9


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0, 50.0), min_size=30, max_size=200), st.randoms(use_true_random=False))
def test_envelope_matches_brute_force_after_sliding(jit: list[float], r: object) -> None:
    """The incremental hull (appends, out-of-order inserts, expiry) equals a fresh hull."""
    cfg = ClockConfig(window_s=3.0, min_span_s=0.0)
    env = _Envelope(cfg, 0, 0)
    xs = [k * 1e8 for k in range(len(jit))]
    order = list(range(len(jit)))
    for k in range(0, len(order) - 1, 7):  # swap some neighbours: out-of-order arrivals
        order[k], order[k + 1] = order[k + 1], order[k]
    for k in order:
        env._insert(xs[k], 2.5e-5 * xs[k] + jit[k] * 1e6)
    head, tail = env._head, env._tail
    wx = env._xs[head:tail]
    assert np.all(np.diff(wx) >= 0)
    assert wx[0] >= wx[-1] - 3e9
    fresh = _lower_hull(wx.tolist(), env._ys[head:tail].tolist())
    assert env._hx == fresh[0]
    assert env._hy == fresh[1]


# --------------------------------------------------------------------------- accuracy


def test_accuracy_after_lock_with_known_min_latency() -> None:
    ev = scenario()
    r = run(ev, KNOWN)
    st_ = r.clock.status()
    assert st_.locked and st_.resets == 0
    assert 0 < st_.drift_uncertainty_ppm < 1.0
    assert st_.drift_ppm == pytest.approx(25.0, abs=3 * st_.drift_uncertainty_ppm)
    assert st_.points > 1000 and st_.span_s > 100
    after = r.released_at >= 0
    assert after.all()  # none dropped
    locked_from = np.flatnonzero(~r.held)[0]
    err = np.abs(r.err[locked_from:]) / MS
    assert np.median(err) <= 1.0
    assert np.quantile(err, 0.99) <= 5.0
    assert err.max() <= 5.0
    # Far better than the targets: tens of microseconds.
    assert np.median(err) < 0.1


def test_unknown_min_latency_biases_every_stamp_by_it() -> None:
    """Configured 0 ms, truly 20 ms: stamps are 20 ms early (stamp - truth = -20 ms), the
    scatter is unchanged: the minimum latency is not observable from one path."""
    ev = scenario()
    known = run(ev, KNOWN)
    unknown = run(ev, ClockConfig(reference_min_latency_ms=0.0))
    e = unknown.err[~unknown.held] / MS
    assert np.median(e) == pytest.approx(-20.0, abs=0.1)
    assert np.std(e) < 0.1
    np.testing.assert_allclose(unknown.err - known.err, -20 * MS, atol=1)


def test_held_before_lock_and_released_with_correct_stamps() -> None:
    ev = scenario()
    r = run(ev, KNOWN, flush=False)
    assert (r.released_at >= 0).all()  # every reading released without a forced flush
    # The readings of the first ~5 s (5 Hz) were held, then came out together, in order, when
    # the clock locked, with correct stamps.
    lock_event = r.released_at[0]
    batch = np.flatnonzero(r.released_at == lock_event)
    assert batch.size >= 20 and np.array_equal(batch, np.arange(batch.size))
    assert r.held[: batch.size - 1].all()  # the last one is the reading that found it locked
    assert np.all(np.diff(r.stamp) > 0)
    assert np.abs(r.err[: batch.size]).max() < 1 * MS
    # Time to lock: the 5 s minimum span, plus little.
    lock_s = (ev.host[lock_event] - H0) / S
    assert 5.0 <= lock_s < 8.0
    # After that, readings are stamped on arrival (rarely held for a frame or two).
    assert r.held[batch.size :].mean() < 0.02


def test_uncertainty_is_stated_and_honest() -> None:
    errs, uncs = [], []
    for seed in range(3):
        for jitter in (5.0, 15.0):
            r = run(scenario(seed=seed, duration_s=200.0, jitter_ms=jitter), KNOWN)
            errs.append(r.err)
            uncs.append(r.unc)
    err = np.abs(np.concatenate(errs))
    unc = np.concatenate(uncs)
    assert np.isfinite(unc).all() and (unc > 0).all()
    z = err / unc
    assert np.mean(z <= 3.0) >= 0.95  # the true error is within 3 u nearly always
    assert 0.1 < np.median(z) < 1.5  # and u is not wildly pessimistic either


def test_stall_and_burst_do_not_reset_or_hurt() -> None:
    ev = scenario(
        stalls=((60.0, 5.0), (200.0, 30.0)), bursts=((100.0, 1.0), (101.5, 0.9), (150.0, 0.3))
    )
    r = run(ev, KNOWN)
    assert r.clock.status().resets == 0
    assert Outcome.QUARANTINED in r.outcomes  # the bursts' late frames were quarantined...
    assert Outcome.RESET not in r.outcomes  # ...and never taken for a step
    assert np.abs(r.err[~r.held]).max() < 1 * MS


def test_outage_longer_than_the_window_holds_over_then_releases() -> None:
    """No GNSS for 25 min (> window, and long enough for the holdover uncertainty to pass
    1 ms): readings are stamped by the last fit while it is good enough, held after that,
    and released with their stated (large) uncertainty when the logs come back."""
    ev = scenario(duration_s=1_800.0, stalls=((150.0, 1_500.0),), bursts=())
    r = run(ev, KNOWN, flush=False)
    st_ = r.clock.status()
    assert st_.gaps == 1 and st_.resets == 0 and st_.locked
    assert (r.released_at >= 0).all()  # none dropped, none stuck
    t = (r.truth - G0) / S
    outage = (t > 150.0) & (t < 1_650.0)
    assert r.held[outage].any() and not r.held[outage][:100].any()
    assert (r.unc[outage][-100:] > 1 * MS).all()  # stated: beyond the lock limit
    assert np.mean(np.abs(r.err[outage]) <= 3 * r.unc[outage]) > 0.95
    after = t > 1_660.0
    assert np.abs(r.err[after]).max() < 1 * MS


def test_status_before_any_data() -> None:
    clock = GpstClock()
    s = clock.status()
    assert not s.locked and s.offset_ms is None and s.points == 0 and s.host_ns is None
    assert clock.estimate(10**9) is None
    with pytest.raises(ClockNotLockedError, match="no GNSS log"):
        clock.host_to_gpst(10**9)
    stamper: HostStamper[str] = HostStamper(clock)
    assert stamper.stamp(10**9, "a") == []
    assert stamper.pending == 1
    with pytest.raises(ClockNotLockedError):
        stamper.flush(force=True)
    assert stamper.take_pending() == [(10**9, "a")]


def test_force_flush_releases_unlocked_with_its_uncertainty() -> None:
    ev = scenario(duration_s=3.0)  # too short to lock
    r = run(ev, KNOWN, flush=False)
    assert (r.released_at < 0).all()
    clock = r.clock
    assert not clock.status().locked
    r2 = run(ev, KNOWN, flush=True)
    assert (r2.released_at >= 0).all()
    assert (r2.unc > 0).all()
    assert np.abs(r2.err).max() < 20 * MS


# --------------------------------------------------------------------------- paths


def two_paths(seed: int = 3, duration_s: float = 240.0) -> Events:
    """Base on a direct port (3 ms), rover through the bridge (20 ms, bursts); the load cell
    on the bridge too (its bytes take the bridge's 17 ms)."""
    rng = np.random.default_rng(seed)
    base = Gnss(path=None, latency_ms=3.0, jitter_ms=5.0, stalls=((90.0, 5.0),))
    rover = Gnss(
        path="rover",
        latency_ms=20.0,
        jitter_ms=12.0,
        bursts=((40.0, 1.0), (41.2, 0.8), (120.0, 1.0), (200.0, 0.5)),
    )
    return simulate(rng, duration_s, Host(), [base, rover], LoadCell(latency_ms=17.0))


def test_bridge_latency_between_two_paths() -> None:
    ev = two_paths()
    cfg = ClockConfig(reference_min_latency_ms=3.0)
    r = run(ev, cfg, stamper_path="rover")
    lat = r.clock.path_latency("rover")
    assert lat is not None and lat.source == "learned"
    assert lat.relative_ms == pytest.approx(17.0, abs=1.0)
    assert 0 < lat.uncertainty_ns < 1 * MS
    st_ = r.clock.status()
    assert [p.path for p in st_.paths] == ["rover"]
    assert st_.paths[0].resets == 0 and st_.resets == 0
    # The load cell on the bridge, stamped with the bridge's latency removed.
    e = np.abs(r.err[~r.held]) / MS
    assert np.median(e) < 1.0 and e.max() < 2.0
    assert r.clock.path_latency("base").relative_ns == 0  # type: ignore[union-attr]


@pytest.mark.parametrize("back_s", [604_800.0, 0.5])
def test_rover_receiver_reboot_does_not_move_the_bridge_latency(back_s: float) -> None:
    """The rover reports a cold-start time for 20 s: its path resets twice, and the load cell
    on its bridge keeps the bridge latency learned before (a week is beyond any latency;
    half a second is, right after a step, too far from the value before it)."""
    rng = np.random.default_rng(3)
    base = Gnss(path=None, latency_ms=3.0, jitter_ms=5.0)
    rover = Gnss(path="rover", latency_ms=20.0, jitter_ms=12.0, gpst_jump=(100.0, 20.0, back_s))
    ev = simulate(rng, 240.0, Host(), [base, rover], LoadCell(latency_ms=17.0))
    r = run(ev, ClockConfig(reference_min_latency_ms=3.0), stamper_path="rover")
    st_ = r.clock.status()
    assert st_.resets == 0
    (rover_st,) = st_.paths
    assert rover_st.resets == 2 and rover_st.distrusted > 0
    assert st_.last_reset is not None and st_.last_reset.path == "rover"
    assert rover_st.latency is not None
    assert rover_st.latency.relative_ms == pytest.approx(17.0, abs=0.5)
    assert np.abs(r.err).max() < 2 * MS


def test_configured_path_latency_until_learned() -> None:
    clock = GpstClock(ClockConfig(path_latency_ms={"rover": 16.5}))
    assert clock.path_latency("rover").source == "configured"  # type: ignore[union-attr]
    assert clock.path_latency("other") is None
    # The rover's logs start 20 s late: until its envelope locks, the load cell on its bridge
    # is stamped with the configured 16.5 ms (0.5 ms short of the truth), then the learned.
    rng = np.random.default_rng(4)
    base = Gnss(path=None, latency_ms=3.0, jitter_ms=5.0)
    rover = Gnss(path="rover", latency_ms=20.0, jitter_ms=12.0, stalls=((0.0, 20.0),))
    ev = simulate(rng, 60.0, Host(), [base, rover], LoadCell(latency_ms=17.0))
    cfg = ClockConfig(reference_min_latency_ms=3.0, path_latency_ms={"rover": 16.5})
    r = run(ev, cfg, stamper_path="rover")
    t = (r.truth - G0) / S
    early = (t > 8.0) & (t < 19.0)
    np.testing.assert_allclose(r.err[early], 0.5 * MS, atol=0.3 * MS)
    assert not r.held[early].any()
    late = t > 30.0
    assert np.abs(r.err[late]).max() < 0.3 * MS
    assert r.clock.path_latency("rover").source == "learned"  # type: ignore[union-attr]


# --------------------------------------------------------------------------- steps


def test_monotonic_jump_resets_and_recovers_without_wild_stamps() -> None:
    rng = np.random.default_rng(11)
    jump = Host(jump_at_s=120.0, jump_s=30.0)  # a monotonic-clock anomaly: +30 s
    ev = simulate(rng, 240.0, jump, [Gnss(bursts=((60.0, 1.0),))])
    r = run(ev, KNOWN)
    st_ = r.clock.status()
    assert st_.resets == 1 and st_.locked
    assert st_.last_reset is not None and st_.last_reset.step_ns == pytest.approx(30 * S, rel=1e-3)
    assert Outcome.RESET in r.outcomes
    assert (r.released_at >= 0).all()  # none dropped
    # Readings around the jump were held, then stamped on their own side of it: none wild.
    assert np.abs(r.err).max() < 1 * MS
    around = (r.truth >= G0 + 119 * S) & (r.truth < G0 + 128 * S)
    assert r.held[around].any()


@pytest.mark.parametrize("back_s", [604_800.0, 3.0])
def test_receiver_gpst_jump_back_resets_twice_and_recovers(back_s: float) -> None:
    """A receiver reboot reports a cold-start time (``back_s`` behind) for 20 s, then the
    right time again: two resets; outside that spell, the stamps are right again."""
    rng = np.random.default_rng(5)
    ev = simulate(rng, 200.0, Host(), [Gnss(gpst_jump=(80.0, 20.0, back_s))])
    r = run(ev, KNOWN)
    st_ = r.clock.status()
    assert st_.resets == 2 and st_.locked
    good = (r.truth < G0 + 79 * S) | (r.truth > G0 + 110 * S)
    assert np.abs(r.err[good]).max() < 1 * MS
    # Inside the spell the clock follows the receiver (which says it is back_s earlier).
    spell = (r.truth > G0 + 88 * S) & (r.truth < G0 + 99 * S)
    np.testing.assert_allclose(r.err[spell], -back_s * S, atol=1 * MS)


def test_single_glitch_is_rejected_not_a_reset() -> None:
    ev = scenario(duration_s=60.0)
    clock = GpstClock(KNOWN)
    for n, i in enumerate(np.flatnonzero(ev.kind == 0)):
        clock.observe(int(ev.gpst[i]), int(ev.host[i]), int(ev.nbytes[i]), int(ev.baud[i]))
        if n == 400:  # one log with a GPST 2 s late (early arrival): impossible latency
            g = int(ev.gpst[i]) + 2 * S
            assert clock.observe(g, int(ev.host[i]) + 1) is Outcome.QUARANTINED
    st_ = clock.status()
    assert st_.resets == 0 and st_.rejected == 1 and st_.locked


def test_stale_points_are_ignored() -> None:
    clock = GpstClock(ClockConfig(window_s=10.0))
    for k in range(200):
        g = G0 + k * S // 10
        clock.observe(g, H0 + k * S // 10 + 20 * MS)
    assert clock.observe(G0, H0 + 20 * MS) is Outcome.STALE


# --------------------------------------------------------------------------- wall clock


def test_wall_clock_step_moves_publish_time_not_gpst() -> None:
    now = [0]  # true time, advanced by every clock reading
    step = [0]

    def mono_ns() -> int:
        now[0] += 1_000
        return 1_000 * S + now[0]

    def wall_ns() -> int:
        now[0] += 1_000
        return 1_700_000_000 * S + now[0] + step[0]

    hw = HostWallClock(resample_s=1.0, wall_ns=wall_ns, monotonic_ns=mono_ns)
    off = hw.offset_ns
    assert off == pytest.approx(1_700_000_000 * S - 1_000 * S, abs=1_000)
    assert hw.to_wall(2_000 * S) == 2_000 * S + off
    step[0] = 3_600 * S  # an NTP step of the wall clock
    assert hw.to_wall(2_000 * S) == 2_000 * S + off  # not resampled yet
    now[0] += 2 * S
    assert hw.to_wall(2_000 * S) == pytest.approx(2_000 * S + off + 3_600 * S, abs=1_000)
    assert hw.steps == 1
    # HostWallClock with the real clocks.
    real = HostWallClock()
    s = real.sample()
    assert s.width_ns >= 0 and abs(real.to_wall(s.monotonic_ns) - s.monotonic_ns - s.offset_ns) < S


def test_gpst_clock_reads_no_clock_at_all(monkeypatch: pytest.MonkeyPatch) -> None:
    """The GPST clock only uses the host times it is given, so a wall-clock (NTP) step cannot
    reach it: with every clock of the time module broken, it still stamps."""
    import time

    def broken() -> int:
        raise AssertionError("datas.clock read a clock")

    for name in ("time", "time_ns", "monotonic", "monotonic_ns", "perf_counter_ns"):
        monkeypatch.setattr(time, name, broken)
    r = run(scenario(duration_s=30.0), KNOWN)
    assert np.abs(r.err).max() < 1 * MS


# --------------------------------------------------------------------------- threads


def test_threads_feed_and_query_concurrently() -> None:
    ev = scenario(duration_s=60.0)
    clock = GpstClock(KNOWN)
    gi = np.flatnonzero(ev.kind == 0)
    errors: list[BaseException] = []
    done = threading.Event()

    def feeder(idx: np.ndarray) -> None:
        try:
            for i in idx:
                clock.observe(int(ev.gpst[i]), int(ev.host[i]), int(ev.nbytes[i]), 115_200)
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    def querier() -> None:
        try:
            while not done.is_set():
                clock.status()
                try:
                    clock.host_to_gpst(int(ev.host[-1]))
                except ClockNotLockedError:
                    pass
        except BaseException as exc:  # pragma: no cover
            errors.append(exc)

    # Two feeders on two halves (a reader thread per path would be more usual).
    half = gi.size // 2
    threads = [threading.Thread(target=feeder, args=(gi[:half],))]
    threads += [threading.Thread(target=querier) for _ in range(2)]
    for t in threads:
        t.start()
    threads[0].join()
    feeder(gi[half:])
    done.set()
    for t in threads:
        t.join()
    assert not errors
    assert clock.status().locked
    assert clock.status().points == pytest.approx(gi.size, abs=5)
