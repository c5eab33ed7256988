"""Nothing listens on a network port unless asked (issue 9, security).

The recorder only opens client connections (to its devices, to a viewer with ``--connect``);
a replay's fake TCP devices listen on 127.0.0.1 only; ``datas event`` talks to the recorder
through a spool file. A live view saved to a file opens no port either.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import re
import subprocess
import sys
import time

import psutil
import pytest

from datas.fixtures_format import excerpt
from datas.recorder.config import dump_config
from datas.recorder.replay import replay, replay_config, start_devices
from tests.recorder.conftest import ROOT

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="ptys, /proc")


def sockets(pid: int | None = None) -> list:
    return psutil.Process(pid).net_connections("inet")


def loopback(ip: str) -> bool:
    return ipaddress.ip_address(ip).is_loopback


def test_a_replay_listens_on_localhost_only_for_its_fake_devices(tmp_path, gnss_demo):
    before = {(c.laddr.ip, c.laddr.port) for c in sockets() if c.status == psutil.CONN_LISTEN}
    seen: list = []

    def on_status(_):
        seen.extend(c for c in sockets() if (c.laddr.ip, c.laddr.port) not in before)

    res = replay(excerpt(gnss_demo, 15.0), tmp_path / "sec.mcap", speed=10.0,
                 on_status=on_status, status_interval_s=0.1)  # fmt: skip
    assert res.ok
    ports = {
        int(p) for p in re.findall(r"socket://127\.0\.0\.1:(\d+)", res.config_path.read_text())
    }
    assert len(ports) == 2  # the rover and the load cell through the SeriaLan
    listening = {(c.laddr.ip, c.laddr.port) for c in seen if c.status == psutil.CONN_LISTEN}
    assert listening == {("127.0.0.1", p) for p in ports}, listening  # the fakes, on localhost
    assert all(loopback(c.laddr.ip) for c in seen)  # nothing bound to another address
    assert not [c for c in seen if c.type == 2 and not loopback(c.laddr.ip)]  # no UDP out
    assert all(loopback(c.raddr.ip) for c in seen if c.raddr)


def test_datas_acquire_opens_client_connections_only(tmp_path, gnss_demo):
    """`datas acquire` (with a live view saved to a file) listens on no port: its sockets are
    connections to the devices, on 127.0.0.1 here."""
    fx = excerpt(gnss_demo, 30.0)
    devices = start_devices(fx, tmp_path)
    ports = {int(d.url.rsplit(":", 1)[1]) for d in devices.values() if d.kind == "tcp"}
    proc = None
    try:
        devices.pop("tower")  # the DAQ is not a socket; leave it out of this recording
        urls = {n: d.url for n, d in devices.items()} | {"tower": "daq://fake/tower"}
        cfg = replay_config(fx, urls, tmp_path / "acq.mcap")
        cfg = dataclasses.replace(cfg, devices=tuple(d for d in cfg.devices if d.type != "daq"))
        config = tmp_path / "FIELD.toml"
        config.write_text(dump_config(cfg))
        proc = subprocess.Popen(
            [sys.executable, "-m", "datas.recorder", "acquire", "--config", str(config),
             "--no-status", "--duration", "6", "--save", str(tmp_path / "acq.rrd")],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        )  # fmt: skip
        deadline = time.monotonic() + 30
        for d in devices.values():
            while not d.ready.wait(0.05):
                assert proc.poll() is None, proc.communicate()
                assert time.monotonic() < deadline, "the recorder did not connect"
        t0 = time.monotonic() + 0.05
        for d in devices.values():
            d.begin(t0)
        seen = []
        while proc.poll() is None:
            try:
                seen.extend(sockets(proc.pid))
            except psutil.NoSuchProcess:
                break
            time.sleep(0.2)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(10)
        for d in devices.values():
            d.stop()
    assert len(ports) == 2 and seen, "no socket seen"
    assert not [c for c in seen if c.status == psutil.CONN_LISTEN], seen  # nothing listens
    assert {c.raddr.port for c in seen if c.raddr} <= ports  # only the devices
    assert all(loopback(c.raddr.ip) for c in seen if c.raddr)
    assert (tmp_path / "acq.rrd").is_file() and "live view:" in out
