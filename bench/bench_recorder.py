"""Recorder: a 2-hour soak with faults at random times, and a load test at 20x nominal rates.

Both replay the bundled fixture (fixtures/gnss-demo: a serial base receiver, the rover and the
load cell through the SeriaLan on TCP, three anemometers on the DAQ) to the real recorder over
real ptys and sockets (:func:`datas.recorder.replay.replay`).

* **soak**: the fixture looped into 2 hours of flight (:func:`datas.fixtures_format.looped`),
  replayed ``SOAK_SPEED`` times faster than real time with faults at random times (fixed
  seed, :func:`datas.drivers.fake.random_faults`). Twice:

  - *the recorder alone* (:func:`run_recorder_soak`): ``datas acquire`` in its own process
    (its DAQ playing the looped capture), the fake devices in this one, with the byte
    devices' faults (unplugs, dropped and silent links, corrupt bytes, receiver reboots,
    garbage). Its resident memory (psutil RSS) after the warm-up (the first loop of the
    fixture) and at its highest afterwards: the growth must stay under 10 MB;
  - *every fault kind* (:func:`run_soak`): the replay in this process, with DAQ unplugs and
    stalls and host clock steps too; this process's RSS (recorder and fake devices) is shown.

  Both print every reading accounted for (expected = recorded + lost inside the outages,
  none lost outside).
* **load**: every device at ``LOAD_MULTIPLE`` times its nominal rate for ``LOAD_SECONDS`` of
  real time, the recorder's clock real (:func:`datas.fixtures_format.densified`: the rover's
  positions at 200 Hz, the base's at 20 Hz, the load cell's lines at 100 Hz, the DAQ scanning
  at 6 kHz, their GPST as dense), against the baseline: the same devices at their nominal
  rate for ``LOAD_SECONDS``. Prints the CPU used by the recorder's threads (readers and
  writer; the fake devices apart) and by the whole process, the deepest writer queue, the
  drops (must be 0), and the latency from a chunk's arrival at its reader to the flight file
  (written) and to the disk (fsynced), percentiles.

``DATAS_SOAK_HOURS``, ``DATAS_SOAK_SPEED``, ``DATAS_LOAD_SECONDS`` change the sizes
(``python -m bench recorder``).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from datas.drivers.daq import save_capture
from datas.drivers.fake import DaqReplayDevice, random_faults
from datas.fixtures_format import Fixture, densified, excerpt, load_fixture, looped
from datas.recorder.config import dump_config
from datas.recorder.replay import (
    ReplayResult,
    compare,
    compare_tension,
    compare_wind,
    replay,
    replay_config,
    start_devices,
)

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "gnss-demo"
SOAK_HOURS = float(os.environ.get("DATAS_SOAK_HOURS", "2.0"))
#: 25x: the fastest this 2-core machine keeps up with while busy (50x backs the queue up).
SOAK_SPEED = float(os.environ.get("DATAS_SOAK_SPEED", "25"))
SOAK_SEED = 20057390
RSS_LIMIT_MB = 10.0
#: The memory baseline is taken after this much flight (or a quarter of a shorter one): by
#: then buffers and allocator pools have their working size, and every kind of fault has
#: been met once or more (the growth before it is shown too).
WARMUP_S = 600.0
LOAD_MULTIPLE = 20.0
LOAD_SECONDS = float(os.environ.get("DATAS_LOAD_SECONDS", "60"))
_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def rss_mb() -> float:
    """Resident memory of this process, MB (VmRSS)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return math.nan


def _thread_cpu_s(native_id: int) -> float | None:
    try:
        with open(f"/proc/self/task/{native_id}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / _TICK  # utime + stime


@dataclass
class Probe:
    """Samples a replay as it runs (its ``on_status``): memory, CPU per thread, queue depth.

    Attributes
    ----------
    warmup_s : float
        Host (fixture) seconds of recording after which the memory baseline is taken.
    """

    warmup_s: float = 0.0
    rss: list[tuple[float, float]] = field(default_factory=list)  # (fixture s, MB)
    baseline_mb: float | None = None
    peak_after_mb: float = 0.0
    max_queue: int = 0
    max_backlog: int = 0
    max_held: int = 0
    cpu: dict[tuple[str, int], float] = field(default_factory=dict)
    cpu0: dict[tuple[str, int], float] = field(default_factory=dict)
    window: list[float] = field(default_factory=list)  # real and process time, first and last

    def __call__(self, st: Any) -> None:
        now = (time.monotonic(), time.process_time())
        if not self.window:
            self.window = [*now, *now]
        self.window[2:] = now
        m = rss_mb()
        self.rss.append((st.elapsed_s, m))
        if self.baseline_mb is None and st.elapsed_s >= self.warmup_s:
            self.baseline_mb = m
        elif self.baseline_mb is not None:
            self.peak_after_mb = max(self.peak_after_mb, m)
        self.max_queue = max(self.max_queue, st.queue_depth)
        self.max_held = max(self.max_held, st.held)
        self.max_backlog = max(self.max_backlog, *(d.backlog for d in st.devices))
        for t in threading.enumerate():
            if t.native_id is not None and t.name.startswith("datas-"):
                c = _thread_cpu_s(t.native_id)
                if c is not None:
                    self.cpu[(t.name, t.native_id)] = c
                    self.cpu0.setdefault((t.name, t.native_id), c)

    @property
    def growth_mb(self) -> float:
        if self.baseline_mb is None:
            return math.nan
        return max(0.0, self.peak_after_mb - self.baseline_mb)

    def cpu_s(self, *prefixes: str) -> float:
        """CPU seconds of the threads named so, between the first and the last sample."""
        return sum(c - self.cpu0[k] for k, c in self.cpu.items() if k[0].startswith(prefixes))

    @property
    def wall_s(self) -> float:
        """Real seconds between the first and the last sample (the streams playing)."""
        return self.window[2] - self.window[0] if self.window else math.nan

    @property
    def process_cpu_s(self) -> float:
        return self.window[3] - self.window[1] if self.window else math.nan


def _quiet_log() -> logging.Logger:
    log = logging.getLogger("datas.recorder.bench")
    log.handlers[:] = [logging.NullHandler()]
    log.propagate = False
    return log


@dataclass(frozen=True)
class SoakResult:
    result: ReplayResult
    probe: Probe
    flight_s: float
    faults: int

    @property
    def accounted(self) -> bool:
        r = self.result
        return r.ok and all(d.dropped == 0 for d in r.devices)

    def lines(self) -> list[str]:
        r, p = self.result, self.probe
        out = [
            f"soak, every fault kind: {self.flight_s / 3600:.2f} h of flight at {r.speed:g}x in "
            f"{r.wall_s:.0f} s real, {self.faults} faults ({len(r.outages)} outages), "
            f"{len({o.kind for o in r.outages})} kinds"
        ]
        for d in r.devices:
            out.append(
                f"  {d.device}: {d.expected} positions = {d.recorded} recorded + "
                f"{d.missing} lost inside outages ({d.missing_outside_outages} outside); "
                f"{d.extra} extra, {d.stamp_errors} stamp errors, {d.dropped} dropped, "
                f"{d.reconnects} reconnects"
            )
        for t in r.tension:
            out.append(
                f"  {t.device}: {t.expected} readings = {t.recorded - t.extra} recorded + "
                f"{t.missing} lost inside outages ({t.missing_outside_outages} outside); "
                f"{t.extra} extra"
            )
        for w in r.wind:
            out.append(
                f"  {w.device} {w.height_m:g} m: {w.speeds} speeds, {w.speeds_lost} lost inside "
                f"outages, {w.speed_gap_outside_s + w.direction_gap_outside_s:.1f} s outside"
            )
        resumes = [e.resume_s for e in r.effects if e.resume_s is not None and e.hit]
        if resumes:
            out.append(
                f"  recording resumed after each outage within {max(resumes):.2f} s of the "
                f"device's return (median {sorted(resumes)[len(resumes) // 2]:.2f} s)"
            )
        out.append(
            f"  resident memory of this process (recorder and fake devices): "
            f"{p.baseline_mb:.1f} MB after the warm-up ({p.warmup_s:.0f} s of flight), "
            f"{p.peak_after_mb:.1f} MB at most afterwards: +{p.growth_mb:.1f} MB"
        )
        out.append(
            f"  every reading accounted for: {'yes' if self.accounted else 'NO'}; "
            f"writer queue at most {r.recorder.max_queue_depth} items, datas check "
            f"{'ok' if r.check_ok else 'FAILED'}"
        )
        return out


def run_soak(
    hours: float = SOAK_HOURS,
    speed: float = SOAK_SPEED,
    seed: int = SOAK_SEED,
    out: Path | None = None,
    fixture: Fixture | None = None,
) -> SoakResult:  # `out`: keep the flight file in that folder
    """Replay `hours` of the looped fixture with random faults; see the module docstring."""
    fx, _ = _soak_fixture(hours, fixture)
    faults = random_faults(fx, seed, min_gap_s=max(45.0, 1.5 * speed))
    probe = Probe(warmup_s=min(WARMUP_S, 0.25 * fx.duration_s))
    with tempfile.TemporaryDirectory(prefix="datas-soak-") as tmp:
        path = (out or Path(tmp)) / "soak.mcap"
        res = replay(fx, path, speed=speed, faults=faults, log=_quiet_log(), on_status=probe)
    return SoakResult(res, probe, fx.duration_s, len(faults))


def _soak_fixture(hours: float, fixture: Fixture | None) -> tuple[Fixture, int]:
    base = fixture or load_fixture(FIXTURE)
    period = math.ceil(base.duration_s) + 1
    fx = looped(base, max(1, math.ceil(hours * 3600 / period)))
    return (excerpt(fx, hours * 3600) if hours * 3600 < fx.duration_s else fx), period


@dataclass(frozen=True)
class RecorderSoakResult:
    """The recorder alone (``datas acquire`` in its own process) through a long replay."""

    flight_s: float
    speed: float
    wall_s: float
    faults: int
    outages: int
    devices: tuple
    tension: tuple
    wind: tuple
    rss: tuple[tuple[float, float], ...]  # (fixture s, MB) of the recorder's process
    warmup_s: float
    returncode: int

    @property
    def baseline_mb(self) -> float:
        return next((m for t, m in self.rss if t >= self.warmup_s), math.nan)

    @property
    def growth_mb(self) -> float:
        after = [m for t, m in self.rss if t >= self.warmup_s]
        return max(after) - after[0] if after else math.nan

    @property
    def early_growth_mb(self) -> float:
        """From the first loop of the fixture to the end of the warm-up."""
        first = next((m for t, m in self.rss if t >= min(142.0, self.warmup_s)), math.nan)
        return self.baseline_mb - first

    @property
    def accounted(self) -> bool:
        return (
            self.returncode == 0
            and all(d.ok and d.dropped == 0 for d in self.devices)
            and all(t.ok for t in self.tension)
            and all(w.ok for w in self.wind)
        )

    def lines(self) -> list[str]:
        out = [
            f"soak, the recorder alone: {self.flight_s / 3600:.2f} h of flight at "
            f"{self.speed:g}x in {self.wall_s:.0f} s real, {self.faults} faults on the byte "
            f"devices ({self.outages} outages); datas acquire in its own process"
        ]
        for d in self.devices:
            out.append(
                f"  {d.device}: {d.expected} positions = {d.recorded} recorded + {d.missing} "
                f"lost inside outages ({d.missing_outside_outages} outside); {d.extra} extra, "
                f"{d.stamp_errors} stamp errors, {d.dropped} dropped"
            )
        for t in self.tension:
            out.append(
                f"  {t.device}: {t.expected} readings = {t.recorded - t.extra} recorded + "
                f"{t.missing} lost inside outages ({t.missing_outside_outages} outside); "
                f"{t.extra} extra"
            )
        for w in self.wind:
            out.append(
                f"  {w.device} {w.height_m:g} m: {w.speeds} speeds, gaps {w.speed_gap_s:.1f} s"
            )
        growth = self.growth_mb
        out.append(
            f"  resident memory of the recorder: {self.baseline_mb:.1f} MB after the warm-up "
            f"({self.warmup_s:.0f} s of flight; +{self.early_growth_mb:.1f} MB during it after "
            f"the first loop), +{growth:.1f} MB at most afterwards (limit {RSS_LIMIT_MB:g} MB) "
            f"[{'ok' if growth < RSS_LIMIT_MB else 'FAILED'}]"
        )
        out.append(f"  every reading accounted for: {'yes' if self.accounted else 'NO'}")
        step = max(1, len(self.rss) // 12)
        out.append(
            "  RSS (flight s: MB): "
            + ", ".join(f"{t:.0f}: {m:.1f}" for t, m in self.rss[::step] + self.rss[-1:])
        )
        return out


def run_recorder_soak(
    hours: float = SOAK_HOURS,
    speed: float = SOAK_SPEED,
    seed: int = SOAK_SEED,
    fixture: Fixture | None = None,
    keep: Path | None = None,
) -> RecorderSoakResult:
    """``datas acquire`` in a process of its own through `hours` of the looped fixture, its
    byte devices served here with random faults; its RSS sampled every half second. The
    flight file and the recorder's log are kept in `keep`, if given."""
    import psutil

    fx, _ = _soak_fixture(hours, fixture)
    faults = [
        f
        for f in random_faults(fx, seed, min_gap_s=max(45.0, 1.5 * speed), host=False)
        if f.device not in {q.name for q in fx.daqs}
    ]
    t_start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="datas-soak-") as tmp_s:
        tmp = Path(tmp_s)
        out = (keep or tmp) / "soak.mcap"
        devices = start_devices(fx, tmp, speed=speed, faults=faults)
        proc = None
        rss: list[tuple[float, float]] = []
        try:
            fakes = {n: d for n, d in devices.items() if not isinstance(d, DaqReplayDevice)}
            urls = {n: d.url for n, d in fakes.items()}
            urls |= {q.name: f"daq://fake/{q.name}" for q in fx.daqs}
            cfg = replay_config(fx, urls, out, speed=speed)
            daqs = []
            for d in cfg.devices:  # the DAQs play the looped capture in the recorder's process
                if d.daq is not None:
                    cap = save_capture(tmp / f"{d.name}.npz", fx.daq(d.name).capture)
                    d = dataclasses.replace(
                        d, daq=dataclasses.replace(d.daq, capture=str(cap), pace=speed)
                    )
                daqs.append(d)
            cfg = dataclasses.replace(cfg, devices=tuple(daqs))
            config = tmp / "FIELD.toml"
            config.write_text(dump_config(cfg))
            proc = subprocess.Popen(
                [sys.executable, "-m", "datas.recorder", "acquire", "--config", str(config),
                 "--no-status"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )  # fmt: skip
            deadline = time.monotonic() + 60
            for d in fakes.values():
                while not d.ready.wait(0.05):
                    if proc.poll() is not None or time.monotonic() > deadline:
                        raise RuntimeError("the recorder did not connect")
            t0 = time.monotonic() + 0.05
            for d in fakes.values():
                d.begin(t0)
            child = psutil.Process(proc.pid)
            while not all(d.done.is_set() for d in fakes.values()):
                rss.append(((time.monotonic() - t0) * speed, child.memory_info().rss / 2**20))
                time.sleep(0.5)
            time.sleep(2.0)  # the DAQ began with the recorder, before the streams: it is done
            proc.terminate()
            code = proc.wait(120)
        finally:
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(10)
            for d in devices.values():
                d.stop()
        outages = [o for d in devices.values() for o in d.outages]
        if keep is not None:
            (keep / "outages.txt").write_text("\n".join(map(repr, outages)))
        return RecorderSoakResult(
            flight_s=fx.duration_s,
            speed=speed,
            wall_s=time.monotonic() - t_start,
            faults=len(faults),
            outages=len(outages),
            devices=compare(out, fx, outages),
            tension=compare_tension(out, fx, outages),
            wind=compare_wind(out, fx, outages),
            rss=tuple(rss),
            warmup_s=min(WARMUP_S, 0.25 * fx.duration_s),
            returncode=code,
        )


@dataclass(frozen=True)
class LoadResult:
    multiple: float
    result: ReplayResult
    probe: Probe

    def lines(self, baseline: LoadResult | None = None) -> list[str]:
        r, p = self.result, self.probe
        wall = p.wall_s
        rec = p.cpu_s("datas-reader-", "datas-writer")
        fakes = p.cpu_s("datas-fake-")
        drops = sum(d.dropped for d in r.recorder.devices)
        name = "baseline (nominal rate)" if baseline is None else f"{self.multiple:g}x nominal"
        out = [
            f"{name}: {wall:.0f} s real time, {r.recorder.messages} messages "
            f"({r.recorder.messages / wall:.0f}/s), "
            f"{sum(d.bytes for d in r.recorder.devices) / wall / 1e3:.1f} kB/s read from the "
            f"byte devices, {sum(d.expected for d in r.devices) / wall:.0f} positions/s",
            f"  CPU: recorder threads {100 * rec / wall:.1f} % of a core, fake devices "
            f"{100 * fakes / wall:.1f} %, whole process {100 * p.process_cpu_s / wall:.1f} %",
            f"  writer queue: at most {r.recorder.max_queue_depth} items (of 10000); reader "
            f"backlog at most {p.max_backlog}; drops {drops} "
            f"[{'ok' if drops == 0 else 'FAILED'}]",
            f"  latency byte -> file: {r.recorder.write_latency}",
            f"  latency byte -> disk (fsync): {r.recorder.disk_latency}",
            f"  (before the clock first locked, chunks waited for it up to "
            f"{r.recorder.startup_hold_s:.1f} s real: not in the percentiles)",
        ]
        if baseline is not None:
            b, bw = baseline.result, baseline.probe.wall_s
            brec = baseline.probe.cpu_s("datas-reader-", "datas-writer") / bw
            out.append(
                f"  vs baseline: {r.recorder.messages / wall / (b.recorder.messages / bw):.1f}"
                f" x the messages per second for {rec / wall / brec:.1f} x the recorder's CPU; "
                f"disk latency p50 {1e3 * r.recorder.disk_latency.p50_s:.0f} ms vs "
                f"{1e3 * b.recorder.disk_latency.p50_s:.0f} ms"
            )
        return out


def run_load(multiple: float, seconds: float = LOAD_SECONDS) -> LoadResult:
    """Every device at `multiple` times its nominal rate for `seconds` of real time."""
    base = load_fixture(FIXTURE)
    flight_s = seconds * multiple
    period = math.ceil(base.duration_s) + 1
    fx = looped(base, max(1, math.ceil(flight_s / period)))
    fx = excerpt(fx, flight_s) if flight_s < fx.duration_s else fx
    if multiple != 1:
        fx = densified(fx, multiple)
    probe = Probe()
    with tempfile.TemporaryDirectory(prefix="datas-load-") as tmp:
        res = replay(fx, Path(tmp) / "load.mcap", speed=1.0, log=_quiet_log(),
                     on_status=probe, status_interval_s=0.25)  # fmt: skip
    return LoadResult(multiple, res, probe)


def main() -> None:
    base = run_load(1.0)
    for line in base.lines():
        print(line, flush=True)
    load = run_load(LOAD_MULTIPLE)
    for line in load.lines(base):
        print(line, flush=True)
    for line in run_recorder_soak().lines():
        print(line, flush=True)
    for line in run_soak().lines():
        print(line, flush=True)


if __name__ == "__main__":
    main()
