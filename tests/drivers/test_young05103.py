"""The 05103 decoder against the encoder: known speeds and directions, clean and realistic."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from datas.drivers.daq import FakeDaq
from datas.drivers.young05103 import (
    FAST_RATE_HZ,
    Impairments,
    WindDirectionReading,
    WindSpeedReading,
    Young05103Config,
    Young05103Decoder,
    Young05103Signals,
    assemble_block,
    datas_daq_config,
    datas_tower,
    encode_05103,
    gust_series,
    nyquist_speed_mps,
)
from datas.errors import ConfigError

RATE = 300.0
CFG = Young05103Config(height_m=10.0, speed_channel=0, direction_channel=1)
# what a real 1208FS input adds: 3 mV noise, 20 mV of 60 Hz hum, a DC offset, 12-bit steps
REAL = Impairments(noise_v=0.003, hum_v=0.02, hum_hz=60.0, speed_offset_v=0.004, lsb_v=20 / 4096)


def _decode(
    sig: Young05103Signals,
    cfg: Young05103Config = CFG,
    rate: float = RATE,
    *,
    block: int | None = 30,
    seed: int = 0,
) -> tuple[list[WindSpeedReading], list[WindDirectionReading], Young05103Decoder]:
    """Feed the signals in random-size blocks (a crossing straddles blocks), return readings."""
    blk = assemble_block([sig], [cfg])
    dec = Young05103Decoder(cfg, rate)
    rng = np.random.default_rng(seed)
    out = []
    i = 0
    while i < blk.shape[1]:
        b = blk.shape[1] if block is None else int(rng.integers(1, 2 * block))
        out += dec.feed(i, blk[:, i : i + b])
        i += b
    sp = [r for r in out if isinstance(r, WindSpeedReading)]
    di = [r for r in out if isinstance(r, WindDirectionReading)]
    return sp, di, dec


def _speed_errors(sig: Young05103Signals, sp: list[WindSpeedReading]) -> np.ndarray:
    return np.array([r.speed_mps - sig.interval_speed(r.start_index, r.end_index) for r in sp])


def _dir_errors(sig: Young05103Signals, di: list[WindDirectionReading]) -> np.ndarray:
    e = [r.direction_deg - sig.interval_direction(r.start_index, r.end_index) for r in di]
    return (np.array(e) + 180.0) % 360.0 - 180.0


def _steady(speed: float, direction: float, seconds: float = 10.0, rate: float = RATE, **kw):
    n = round(seconds * rate)
    return encode_05103(np.full(n, speed), np.full(n, direction), rate, CFG, **kw)


class TestCleanSpeed:
    @pytest.mark.parametrize("speed", [0.5, 1.0, 2.0, 5.0, 8.0, 10.0, 12.0, 13.5, 14.2, 14.5])
    def test_steady_within_0p05(self, speed: float) -> None:
        sig = _steady(speed, 45.0, phase0_cycles=0.37)
        sp, _, dec = _decode(sig)
        assert len(sp) >= 45  # 10 s at 5 Hz, less the first interval and the lookahead
        err = np.abs([r.speed_mps - speed for r in sp])
        assert err.max() < 0.05
        assert not any(r.aliased or r.stalled for r in sp)
        assert dec.stats.aliased == 0

    def test_ramp_and_gusts_within_0p05(self) -> None:
        rng = np.random.default_rng(1)
        spd, d = gust_series(60, RATE, 7.0, 120.0, rng, gust_mps=1.5, gust_period_s=3.0)
        sig = encode_05103(spd, d, RATE, CFG)
        sp, _, _ = _decode(sig)
        assert len(sp) >= 290
        assert np.abs(_speed_errors(sig, sp)).max() < 0.05

    @pytest.mark.parametrize("speed", [14.2, 14.4, 14.5, 14.6])
    def test_near_nyquist_within_0p01(self, speed: float) -> None:
        # 2.0-2.07 samples per cycle: the phase step per sample comes from the samples
        # (linear prediction), not from the crossings it is used to place
        for phase in (0.0, 0.37, 0.71):
            sig = _steady(speed, 10.0, phase0_cycles=phase)
            sp, _, dec = _decode(sig)
            assert len(sp) >= 45 and dec.stats.aliased == 0
            assert np.abs(_speed_errors(sig, sp)).max() < 0.01, (speed, phase)

    def test_gusts_just_under_nyquist_within_0p05(self) -> None:
        rng = np.random.default_rng(1)
        spd, d = gust_series(30, RATE, 13.9, 120.0, rng, gust_mps=0.2, gust_period_s=3.0)
        assert 14.2 < spd.max() < nyquist_speed_mps(RATE)
        sig = encode_05103(spd, d, RATE, CFG)
        sp, _, _ = _decode(sig)
        assert np.abs(_speed_errors(sig, sp)).max() < 0.05

    def test_linear_interpolation_is_worse_near_nyquist(self) -> None:
        sig = _steady(13.5, 0.0, phase0_cycles=0.2)
        lin = Young05103Config(
            height_m=10.0, speed_channel=0, direction_channel=1, interpolation="linear"
        )
        e_sine = np.abs(_speed_errors(sig, _decode(sig)[0])).max()
        e_lin = np.abs(_speed_errors(sig, _decode(sig, lin)[0])).max()
        assert e_sine < 0.01 < e_lin

    def test_blocks_do_not_matter(self) -> None:
        rng = np.random.default_rng(2)
        spd, d = gust_series(20, RATE, 6.0, 300.0, rng)
        sig = encode_05103(spd, d, RATE, CFG)
        one = _decode(sig, block=None)
        for size in (1, 7, 31):
            many = _decode(sig, block=size, seed=size)
            assert [r.start_index for r in many[0]] == [r.start_index for r in one[0]]
            np.testing.assert_allclose(
                [r.speed_mps for r in many[0]], [r.speed_mps for r in one[0]], atol=1e-9
            )
            np.testing.assert_allclose(
                [r.direction_deg for r in many[1]], [r.direction_deg for r in one[1]], atol=1e-9
            )

    def test_intervals_tile_the_record(self) -> None:
        sig = _steady(4.0, 10.0)
        sp, di, _ = _decode(sig)
        starts = np.array([r.start_index for r in sp])
        np.testing.assert_allclose(np.diff(starts), 0.2 * RATE)
        assert sp[0].mid_index == pytest.approx(sp[0].start_index + 30)
        np.testing.assert_allclose(np.diff([r.start_index for r in di]), 2.0 * RATE)

    def test_calm_reads_zero_and_stalled(self) -> None:
        sig = _steady(0.0, 10.0, seconds=5.0)
        sp, _, _ = _decode(sig)
        assert sp, "a stopped propeller still gives readings, max_period_s late"
        assert all(r.speed_mps == 0.0 and r.stalled for r in sp)

    def test_start_stop(self) -> None:
        # calm, 5 s at 6 m/s, calm: exact in between; the cycle fractions turned while
        # starting and stopping are not seen (at most one cycle each)
        n = round(12 * RATE)
        spd = np.zeros(n)
        spd[round(3 * RATE) : round(8 * RATE)] = 6.0
        sig = encode_05103(spd, np.full(n, 10.0), RATE, CFG)
        sp, _, _ = _decode(sig)
        true = np.array([sig.interval_speed(r.start_index, r.end_index) for r in sp])
        got = np.array([r.speed_mps for r in sp])
        start = np.array([r.start_index for r in sp])
        steady = (np.abs(start - 900) > 60) & (np.abs(start - 2400) > 60)
        assert np.abs(got - true)[steady].max() < 0.05
        lost_cycles = (true - got).sum() * 0.2 / 0.098
        assert 0 <= lost_cycles < 2.0
        assert got[-1] == 0.0 and sp[-1].stalled

    def test_rate_set_by_the_pmd_timer(self) -> None:
        # 6 channels at 300 Hz: the 1208FS's timer gives 10 MHz / 5555 / 6 = 300.03 Hz
        rate = 10e6 / 5555 / 6
        n = round(20 * rate)
        sig = encode_05103(np.full(n, 9.0), np.full(n, 33.0), rate, CFG)
        sp, di, _ = _decode(sig, rate=rate)
        assert len(sp) >= 95 and len(di) == 10
        assert np.abs(_speed_errors(sig, sp)).max() < 0.05
        assert np.abs(_dir_errors(sig, di)).max() < 1e-6
        np.testing.assert_allclose(np.diff([r.start_index for r in sp]), 0.2 * rate)

    def test_origin_aligns_intervals(self) -> None:
        sig = _steady(5.0, 10.0)
        dec = Young05103Decoder(CFG, RATE, origin_index=17.0)
        out = dec.feed(0, assemble_block([sig], [CFG]))
        sp = [r for r in out if isinstance(r, WindSpeedReading)]
        assert sp[0].start_index == pytest.approx(17.0)
        assert all((r.start_index - 17.0) % 60 == pytest.approx(0.0) for r in sp)


class TestCleanDirection:
    @pytest.mark.parametrize("direction", [0.5, 37.0, 90.0, 179.9, 270.0, 354.5])
    def test_steady_within_1deg(self, direction: float) -> None:
        sp, di, _ = _decode(_steady(5.0, direction))
        assert len(di) == 5
        for r in di:
            assert abs((r.direction_deg - direction + 180) % 360 - 180) < 1.0
            assert r.sigma_deg < 0.01 and not r.dead_band

    def test_wraparound_350_10(self) -> None:
        # the vane swings between 350 and 10 deg: the mean is north, not south
        n = round(20 * RATE)
        t = np.arange(n) / RATE
        direction = (10.0 * np.sign(np.sin(2 * np.pi * 0.7 * t)) + 360.0) % 360.0
        sig = encode_05103(np.full(n, 5.0), direction, RATE, CFG)
        _, di, _ = _decode(sig)
        assert len(di) == 10
        err = _dir_errors(sig, di)
        assert np.abs(err).max() < 1.0
        for r in di:
            assert min(r.direction_deg, 360 - r.direction_deg) < 3.0
            assert 8.0 < r.sigma_deg < 12.0  # two directions 20 deg apart

    def test_offsets_give_true_north(self) -> None:
        cfg = Young05103Config(
            height_m=3.0,
            speed_channel=0,
            direction_channel=1,
            vane_offset_deg=30.0,
            declination_deg=-15.0,
        )
        n = round(10 * RATE)
        sig = encode_05103(np.full(n, 5.0), np.full(n, 100.0), RATE, cfg)
        # the wiper reads raw = 100 - 30 + 15 = 85 deg
        assert sig.direction_v[0] == pytest.approx(2.5 * 85.0 / 355.0)
        _, di, _ = _decode(sig, cfg)
        assert all(abs(r.direction_deg - 100.0) < 1e-6 for r in di)

    def test_measured_excitation(self) -> None:
        cfg = Young05103Config(
            height_m=5.0,
            speed_channel=0,
            direction_channel=1,
            excitation_channel=2,
            excitation_v=5.0,
        )
        n = round(10 * RATE)
        sig = encode_05103(np.full(n, 3.0), np.full(n, 200.0), RATE, cfg)
        blk = assemble_block([sig], [cfg])
        blk[1] *= 0.9  # the excitation sagged 10 %: the ratio is what matters
        blk[2] *= 0.9
        out = Young05103Decoder(cfg, RATE).feed(0, blk)
        di = [r for r in out if isinstance(r, WindDirectionReading)]
        assert di and all(abs(r.direction_deg - 200.0) < 1e-6 for r in di)


class TestDeadBand:
    def test_flagged_and_midpoint(self) -> None:
        _, di, dec = _decode(_steady(5.0, 357.0))
        assert di and all(r.dead_band and r.dead_band_fraction == 1.0 for r in di)
        assert all(r.direction_deg == pytest.approx(357.5) for r in di)
        assert dec.stats.dead_band_samples == round(10 * RATE)

    def test_partial_dead_band(self) -> None:
        n = round(10 * RATE)
        direction = np.where(np.arange(n) % 600 < 150, 357.0, 352.0)  # a quarter in the band
        sig = encode_05103(np.full(n, 5.0), direction, RATE, CFG)
        _, di, _ = _decode(sig)
        assert all(r.dead_band_fraction == pytest.approx(0.25) for r in di)
        assert np.abs(_dir_errors(sig, di)).max() < 1.0

    def test_policies(self) -> None:
        sig = _steady(5.0, 357.0)
        for policy, expect in (("zero", 0.0), ("drop", None)):
            cfg = Young05103Config(
                height_m=10.0, speed_channel=0, direction_channel=1, dead_band_policy=policy
            )
            _, di, dec = _decode(sig, cfg)
            if expect is None:
                assert di == [] and dec.stats.skipped_direction == 5
            else:
                assert all(r.direction_deg == pytest.approx(expect) for r in di)

    def test_floating_wiper_is_noisy_not_fatal(self) -> None:
        rng = np.random.default_rng(3)
        n = round(10 * RATE)
        sig = encode_05103(
            np.full(n, 5.0),
            np.full(n, 30.0),
            RATE,
            CFG,
            rng=rng,
            impairments=Impairments(dead_band="float"),
        )
        _, di, _ = _decode(sig)
        assert all(abs(r.direction_deg - 30.0) < 1e-6 for r in di)


class TestAliasing:
    def test_nyquist_speed(self) -> None:
        assert nyquist_speed_mps(RATE) == pytest.approx(14.7)
        assert nyquist_speed_mps(FAST_RATE_HZ) > 40.0

    def test_flagged_above_nyquist(self) -> None:
        sig = _steady(20.0, 10.0)
        with pytest.warns(RuntimeWarning, match="aliased"):
            sp, _, dec = _decode(sig)
        assert sp and all(r.aliased for r in sp)
        assert dec.stats.aliased == len(sp)
        # counted at the alias (300 - 204 Hz), but the amplitude tells the truth roughly
        assert all(abs(r.speed_mps - (RATE - 20.0 / 0.098) * 0.098) < 0.1 for r in sp)
        assert all(abs(r.amplitude_speed_mps - 20.0) < 0.5 for r in sp)

    def test_not_flagged_below_nyquist_with_hum(self) -> None:
        rng = np.random.default_rng(4)
        for v in (0.8, 5.0, 13.0):
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                sp, _, dec = _decode(_steady(v, 10.0, impairments=REAL, rng=rng))
            assert dec.stats.aliased == 0, v

    def test_fast_rate_covers_40_mps(self) -> None:
        n = round(10 * FAST_RATE_HZ)
        sig = encode_05103(np.full(n, 40.0), np.full(n, 10.0), FAST_RATE_HZ, CFG)
        sp, _, dec = _decode(sig, rate=FAST_RATE_HZ, block=100)
        assert dec.stats.aliased == 0
        assert np.abs([r.speed_mps - 40.0 for r in sp]).max() < 0.05

    def test_fast_daq_config(self) -> None:
        cfg = datas_daq_config(FAST_RATE_HZ)
        assert cfg.rate_hz * len(cfg.channels) <= 50_000  # the 1208FS's aggregate limit
        assert cfg.names == ("ws_3m", "wd_3m", "ws_5m", "wd_5m", "ws_10m", "wd_10m")


class TestRealistic:
    @pytest.mark.parametrize("mean", [2.0, 5.0, 8.0, 10.5])
    def test_gusts_noise_hum_within_0p1_and_2deg(self, mean: float) -> None:
        rng = np.random.default_rng(int(mean * 10))
        spd, d = gust_series(
            60,
            RATE,
            mean,
            350.0,
            rng,
            gust_mps=0.12 * mean,
            gust_period_s=4.0,
            direction_swing_deg=15.0,
        )
        assert spd.max() < 14.3  # below the Nyquist speed: aliasing is tested apart
        sig = encode_05103(spd, d, RATE, CFG, impairments=REAL, rng=rng, phase0_cycles=0.1)
        sp, di, dec = _decode(sig)
        assert len(sp) >= 290 and len(di) == 30
        assert np.abs(_speed_errors(sig, sp)).max() < 0.1
        # 350 +/- 15 deg crosses north and the dead band: still within 2 deg
        assert np.abs(_dir_errors(sig, di)).max() < 2.0
        assert dec.stats.dead_band_samples > 0
        assert dec.stats.aliased == 0

    def test_three_anemometers_one_block(self) -> None:
        rng = np.random.default_rng(5)
        cfgs = datas_tower()
        sigs = [
            encode_05103(*gust_series(20, RATE, m, 200.0, rng), RATE, c, impairments=REAL, rng=rng)
            for m, c in zip((4.0, 5.0, 6.0), cfgs, strict=True)
        ]
        blk = assemble_block(sigs, cfgs)
        assert blk.shape == (6, round(20 * RATE))
        for s, c in zip(sigs, cfgs, strict=True):
            sp, di, _ = _decode(s, c)
            out = Young05103Decoder(c, RATE).feed(0, blk)
            sp1 = [r for r in out if isinstance(r, WindSpeedReading)]
            assert {r.height_m for r in out} == {c.height_m}
            assert np.abs(_speed_errors(s, sp1)).max() < 0.1


class TestGaps:
    def test_gap_from_fake_daq(self) -> None:
        sig = _steady(6.0, 80.0, seconds=20.0)
        cfg = datas_daq_config(RATE, block_samples=30)
        blk = np.zeros((6, sig.speed_v.size))
        blk[0], blk[1] = sig.speed_v, sig.direction_v
        daq = FakeDaq(blk, gaps=[(3000, 31)]).open(cfg)
        dec = Young05103Decoder(CFG, RATE)
        out = []
        daq.start_scan()
        try:
            while True:
                first, v = daq.read_block()
                out += dec.feed(first, v)
        except Exception as e:  # EndOfCaptureError
            assert "end of capture" in str(e)
        daq.close()
        assert dec.stats.gaps == 1 and daq.stats.dropped == 31
        sp = [r for r in out if isinstance(r, WindSpeedReading)]
        assert all(not (r.start_index < 3031 and r.end_index > 3000) for r in sp)
        assert np.abs([r.speed_mps - 6.0 for r in sp]).max() < 0.05
        assert dec.stats.skipped_speed >= 1
        di = [r for r in out if isinstance(r, WindDirectionReading)]
        assert len(di) == 10  # the cut 2 s interval still has most of its samples
        assert all(abs(r.direction_deg - 80.0) < 1e-6 for r in di)

    def test_overlapping_block_is_an_error(self) -> None:
        dec = Young05103Decoder(CFG, RATE)
        dec.feed(0, np.zeros((2, 10)))
        with pytest.raises(ValueError, match="before the previous block"):
            dec.feed(5, np.zeros((2, 10)))

    def test_too_few_rows(self) -> None:
        with pytest.raises(ValueError, match="rows"):
            Young05103Decoder(CFG, RATE).feed(0, np.zeros((1, 10)))


class TestConfig:
    @pytest.mark.parametrize(
        "kw",
        [
            {"speed_channel": 1},
            {"excitation_v": 0.0},
            {"mps_per_hz": -1.0},
            {"hysteresis_fraction": 1.0},
            {"dead_band_policy": "ignore"},
            {"interpolation": "cubic"},
            {"direction_span_deg": 400.0},
            {"alias_ratio": 0.5},
            {"height_m": math.nan},
        ],
    )
    def test_bad_values(self, kw: dict) -> None:
        args = {"height_m": 3.0, "speed_channel": 0, "direction_channel": 1} | kw
        with pytest.raises(ConfigError, match="Young05103Config"):
            Young05103Config(**args)

    def test_too_slow_rate(self) -> None:
        with pytest.raises(ConfigError, match="at least 4"):
            Young05103Decoder(CFG, 10.0)

    def test_amplitude_law(self) -> None:
        # 80 mV peak-to-peak at 100 rpm = 5 Hz (3 cycles per turn): 8 mV peak per Hz
        assert CFG.amplitude_v_per_hz == pytest.approx(0.008)
        sig = _steady(0.098 * 500, 0.0, seconds=0.5, rate=20_000.0)  # 10,000 rpm
        assert np.ptp(sig.speed_v) == pytest.approx(8.0, rel=1e-3)

    def test_tower(self) -> None:
        t = datas_tower(declination_deg=-14.0)
        assert [c.height_m for c in t] == [3.0, 5.0, 10.0]
        assert [c.speed_channel for c in t] == [0, 2, 4]
        assert all(c.declination_deg == -14.0 for c in t)


def test_payloads_and_topics() -> None:
    sp, di, _ = _decode(_steady(5.0, 90.0))
    assert sp[0].topic == "/wind/10m/speed" and di[0].topic == "/wind/10m/direction"
    assert sp[0].payload() == {"speed_mps": sp[0].speed_mps, "height_m": 10.0}
    assert di[0].payload() == {"direction_deg": di[0].direction_deg, "height_m": 10.0}
