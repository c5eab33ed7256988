"""``datas acquire`` as a separate process: SIGTERM closes the file; kill -9 loses ~1 s."""

from __future__ import annotations

import dataclasses
import json
import signal
import subprocess
import sys
import time

import pytest

from datas.drivers.daq import save_capture
from datas.flight import check_flight, iter_raw_messages, read_flight, recover_flight
from datas.gpstime import week_tow_to_gpst_ns
from datas.recorder.config import dump_config
from datas.recorder.replay import expected_positions, replay_config, start_devices
from tests.recorder.conftest import ROOT

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="ptys, signals")


class Field:
    """The bundled fixture's devices served in this process (real time), and `datas acquire`
    recording them in another."""

    def __init__(self, tmp_path, fixture):
        self.fixture = fixture
        self.out = tmp_path / "flight.mcap"
        self.devices = start_devices(fixture, tmp_path)
        cfg = replay_config(fixture, {n: d.url for n, d in self.devices.items()}, self.out)
        # the DAQ: the acquiring process plays the capture itself (the fake backend, real time)
        cap = save_capture(tmp_path / "tower.npz", fixture.daq("tower").capture)
        tower = cfg.device("tower")
        assert tower.daq is not None
        tower = dataclasses.replace(tower, daq=dataclasses.replace(tower.daq, capture=str(cap)))
        cfg = dataclasses.replace(
            cfg, devices=tuple(tower if d.name == "tower" else d for d in cfg.devices)
        )
        self.devices.pop("tower")
        self.config = tmp_path / "FIELD.toml"
        self.config.write_text(dump_config(cfg))
        self.log = open(tmp_path / "acquire.stderr", "w+")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "datas.recorder", "acquire", "--config", str(self.config),
             "--no-status"],
            stdout=subprocess.PIPE, stderr=self.log, text=True, cwd=ROOT,
        )  # fmt: skip
        deadline = time.monotonic() + 30
        for d in self.devices.values():
            while not d.ready.wait(0.05):
                assert self.proc.poll() is None, self.stderr()
                assert time.monotonic() < deadline, "the recorder did not connect"
        self.t0 = time.monotonic() + 0.05
        for d in self.devices.values():
            d.begin(self.t0)

    def stderr(self) -> str:
        self.log.seek(0)
        return self.log.read()

    def delivered_at(self, name):
        """Real time at which each of the device's positions had been delivered whole."""
        d = self.devices[name]
        log = d.delivered
        out = {}
        j = 0
        for p in expected_positions(d.device):
            end = p.offset + len(p.raw)
            while j < len(log) and log[j][1] < end:
                j += 1
            if j < len(log):
                out[week_tow_to_gpst_ns(p.gps_week, p.tow_s)] = log[j][0]
        return out

    def close(self):
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        for d in self.devices.values():
            d.stop()
        self.log.close()


def recorded(path, topic):
    return {
        week_tow_to_gpst_ns(p["gps_week"], p["tow_s"])
        for p in (json.loads(m.data) for m in iter_raw_messages(path, {topic}))
    }


@pytest.fixture
def field(tmp_path, gnss_demo):
    f = Field(tmp_path, gnss_demo)
    yield f
    f.close()


def test_sigterm_finishes_the_file_cleanly(field):
    time.sleep(2.5)
    t_term = time.monotonic()
    field.proc.send_signal(signal.SIGTERM)
    assert field.proc.wait(20) == 0, field.stderr()
    report = check_flight(field.out)
    assert report.ok and not report.truncated, report.violations
    flight = read_flight(field.out)
    clock = flight.metadata["datas.time"]["clock"]
    assert "uncertainty" in clock or "wall clock" in clock
    for name in ("base", "rover"):
        got = recorded(field.out, f"/gnss/{name}/position")
        sent = {g for g, t in field.delivered_at(name).items() if t < t_term - 0.3}
        assert sent and sent <= got
    # the anemometers, read from the fake DAQ by the acquiring process
    assert len(flight.topics["/wind/10m/speed"]) >= 5 and "/daq/tower/voltages" in flight.topics
    assert "flight.mcap: " in field.proc.stdout.read()


def test_kill_9_then_recover_keeps_all_but_the_last_second(field, tmp_path):
    time.sleep(3.5)
    t_kill = time.monotonic()
    field.proc.send_signal(signal.SIGKILL)
    field.proc.wait(10)
    assert read_flight(field.out).truncated
    fixed = tmp_path / "fixed.mcap"
    r = recover_flight(field.out, fixed)
    assert r.truncated and r.messages > 0
    losses = []
    for name in ("base", "rover"):
        got = recorded(fixed, f"/gnss/{name}/position")
        at = field.delivered_at(name)
        sent = {g: t for g, t in at.items() if t < t_kill}
        missing = [t for g, t in sent.items() if g not in got]
        loss = t_kill - min(missing) if missing else 0.0
        losses.append(loss)
        # everything delivered more than ~1 s before the kill survived
        assert loss < 1.8, f"{name}: lost the last {loss:.2f} s"
        assert len(got) >= len(sent) - (18 if name == "rover" else 2)
    print(
        f"kill -9: lost the last {max(losses):.2f} s (base {losses[0]:.2f}, rover {losses[1]:.2f})"
    )
    rep = check_flight(fixed)
    assert not rep.truncated
