"""Anemometer decoding: throughput against real time, and accuracy on known winds.

Prints the decode rate of the paper's tower (three 05103, six channels at 300 Hz) fed in
0.1 s DAQ blocks, as samples per second and as a ratio to real time; then the decoder's errors
against the encoder's truth: steady clean winds (speed over each 0.2 s interval, direction over
each 2 s), steady winds just under the Nyquist speed (14-14.6 m/s, clean and realistic),
gusty winds with noise, 60 Hz hum, a DC offset and 12-bit steps, 40 m/s at
:data:`~datas.drivers.young05103.FAST_RATE_HZ`, and the lowest speed flagged as aliased at
300 Hz. Last, the SY016 line parser's rate.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from datas.drivers.sy016 import Sy016Parser, encode_sy016
from datas.drivers.young05103 import (
    FAST_RATE_HZ,
    Impairments,
    WindDirectionReading,
    WindSpeedReading,
    Young05103Config,
    Young05103Decoder,
    Young05103Signals,
    assemble_block,
    datas_tower,
    encode_05103,
    gust_series,
    nyquist_speed_mps,
)

RATE = 300.0
DURATION_S = 600.0
REAL = Impairments(noise_v=0.003, hum_v=0.02, hum_hz=60.0, speed_offset_v=0.004, lsb_v=20 / 4096)
CFG = Young05103Config(height_m=10.0, speed_channel=0, direction_channel=1)


def _decode(
    sig: Young05103Signals, rate: float = RATE, block: int = 30
) -> tuple[list[WindSpeedReading], list[WindDirectionReading], Young05103Decoder]:
    blk = assemble_block([sig], [CFG])
    dec = Young05103Decoder(CFG, rate)
    out = []
    for i in range(0, blk.shape[1], block):
        out += dec.feed(i, blk[:, i : i + block])
    sp = [r for r in out if isinstance(r, WindSpeedReading)]
    di = [r for r in out if isinstance(r, WindDirectionReading)]
    return sp, di, dec


def _errors(sig: Young05103Signals, sp, di) -> tuple[np.ndarray, np.ndarray]:
    es = np.array([r.speed_mps - sig.interval_speed(r.start_index, r.end_index) for r in sp])
    ed = np.array(
        [r.direction_deg - sig.interval_direction(r.start_index, r.end_index) for r in di]
    )
    return es, (ed + 180.0) % 360.0 - 180.0


def _throughput() -> None:
    rng = np.random.default_rng(0)
    cfgs = datas_tower()
    sigs = []
    for mean, c in zip((4.0, 6.0, 8.0), cfgs, strict=True):
        s, d = gust_series(DURATION_S, RATE, mean, 250.0, rng, gust_mps=0.15 * mean)
        sigs.append(encode_05103(s, d, RATE, c, impairments=REAL, rng=rng))
    blk = assemble_block(sigs, cfgs)
    for block_s in (0.1, 1.0):
        b = round(block_s * RATE)
        decs = [Young05103Decoder(c, RATE) for c in cfgs]
        t = time.perf_counter()
        for i in range(0, blk.shape[1], b):
            for d in decs:
                d.feed(i, blk[:, i : i + b])
        dt = time.perf_counter() - t
        print(
            f"decode: 3 anemometers x 2 channels at {RATE:g} Hz, {block_s:g} s blocks: "
            f"{blk.size / dt:,.0f} samples/s, {DURATION_S / dt:,.0f} x real time"
        )


def _accuracy() -> None:
    n = round(20 * RATE)
    es_all, ed_all = [], []
    for v in (0.5, 1, 2, 5, 8, 10, 12, 13.5):
        for direction in (0.5, 90.0, 200.0, 354.5):
            sig = encode_05103(np.full(n, v), np.full(n, direction), RATE, CFG, phase0_cycles=0.3)
            es, ed = _errors(sig, *_decode(sig)[:2])
            es_all.append(es)
            ed_all.append(ed)
    es, ed = np.abs(np.concatenate(es_all)), np.abs(np.concatenate(ed_all))
    print(
        f"clean steady 0.5-13.5 m/s, 300 Hz: speed max {es.max():.4f} m/s, "
        f"direction max {ed.max():.4f} deg"
    )
    # just under the Nyquist speed (14.7 m/s at 300 Hz: 2.0-2.1 samples per cycle)
    rng = np.random.default_rng(2)
    for imp, label in ((None, "clean"), (REAL, "realistic")):
        parts = []
        for v in (14.0, 14.2, 14.4, 14.5, 14.6):
            worst = 0.0
            for ph in (0.0, 0.37, 0.71):
                sig = encode_05103(np.full(n, v), np.full(n, 10.0), RATE, CFG, impairments=imp,
                                   rng=rng, phase0_cycles=ph)  # fmt: skip
                worst = max(worst, float(np.abs(_errors(sig, *_decode(sig)[:2])[0]).max()))
            parts.append(f"{v:g}: {worst:.4f}")
        print(f"near Nyquist, {label}, speed max error (m/s): " + ", ".join(parts))
    rng = np.random.default_rng(1)
    es_all, ed_all = [], []
    for mean in (2.0, 5.0, 8.0, 10.5):
        spd, d = gust_series(
            120, RATE, mean, 350.0, rng, gust_mps=0.12 * mean, direction_swing_deg=15.0
        )
        sig = encode_05103(spd, d, RATE, CFG)
        es, ed = _errors(sig, *_decode(sig)[:2])
        es_all.append(es)
        ed_all.append(ed)
    es, ed = np.abs(np.concatenate(es_all)), np.abs(np.concatenate(ed_all))
    print(
        f"clean gusty 2-10.5 m/s (350 +/- 15 deg): speed max {es.max():.4f} rms "
        f"{np.sqrt((es**2).mean()):.4f} m/s, direction max {ed.max():.3f} deg"
    )
    es_all, ed_all = [], []
    for mean in (2.0, 5.0, 8.0, 10.5):
        spd, d = gust_series(
            120, RATE, mean, 350.0, rng, gust_mps=0.12 * mean, direction_swing_deg=15.0
        )
        sig = encode_05103(spd, d, RATE, CFG, impairments=REAL, rng=rng)
        es, ed = _errors(sig, *_decode(sig)[:2])
        es_all.append(es)
        ed_all.append(ed)
    es, ed = np.abs(np.concatenate(es_all)), np.abs(np.concatenate(ed_all))
    print(
        "realistic (3 mV noise, 20 mV 60 Hz hum, 4 mV offset, 12-bit): speed max "
        f"{es.max():.4f} rms {np.sqrt((es**2).mean()):.4f} m/s, direction max {ed.max():.3f} deg"
    )
    nf = round(10 * FAST_RATE_HZ)
    sig = encode_05103(np.full(nf, 40.0), np.full(nf, 10.0), FAST_RATE_HZ, CFG)
    sp, _, _ = _decode(sig, FAST_RATE_HZ, block=100)
    e40 = np.abs([r.speed_mps - 40.0 for r in sp]).max()
    print(f"40 m/s at {FAST_RATE_HZ:g} Hz: speed max error {e40:.4f} m/s")
    first = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for v in np.arange(14.0, 25.01, 0.25):
            sp, _, _ = _decode(encode_05103(np.full(n, v), np.zeros(n), RATE, CFG))
            if first is None and np.mean([r.aliased for r in sp]) > 0.5:
                first = v
    print(
        f"aliasing at {RATE:g} Hz (Nyquist speed {nyquist_speed_mps(RATE):.1f} m/s): flagged "
        f"from {first:.2f} m/s"
    )


def _sy016() -> None:
    data = encode_sy016(np.linspace(0.0, 400.0, 100_000))
    p = Sy016Parser()
    t = time.perf_counter()
    for i in range(0, len(data), 4096):
        p.feed(data[i : i + 4096])
    dt = time.perf_counter() - t
    n = p.stats.readings
    print(f"sy016: {n / dt:,.0f} lines/s ({n / dt / 5:,.0f} x the 5 Hz real time)")


def main() -> None:
    _throughput()
    _accuracy()
    _sy016()


if __name__ == "__main__":
    main()
