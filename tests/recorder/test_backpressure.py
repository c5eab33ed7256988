"""The reader -> writer queue: a slow disk is reported, and nothing is ever dropped silently."""

from __future__ import annotations

import json
import logging
import queue
import threading
import time

import pytest

from datas.drivers.fake import ScriptedTransport
from datas.drivers.novatel_encode import encode_bestpos
from datas.flight import FlightWriter, iter_raw_messages
from datas.recorder.config import parse_config
from datas.recorder.daemon import Recorder
from datas.recorder.items import Item, Outbox


def frames(n: int) -> list[bytes]:
    return [
        encode_bestpos(1295, 399613.0 + 0.1 * k, 45.4, -73.9, 40.0, 1.1, 0.9, 2.2, num_sats=8)
        for k in range(n)
    ]


def config(tmp_path, **recorder):
    return parse_config(
        {
            "flight": {"name": "bp", "date": "2004-11-04"},
            "site": {"base_lat_deg": 45.4, "base_lon_deg": -73.9, "base_height_m": 30.0},
            "output": {"path": str(tmp_path / "bp.mcap")},
            "recorder": recorder,
            "devices": {"base": {"type": "novatel", "url": "loop://", "watchdog_s": 60.0}},
        }
    )


class SlowWriter(FlightWriter):
    """A flight file on a disk that cannot keep up."""

    delay_s = 0.001

    def write(self, *a, **kw):
        time.sleep(self.delay_s)
        super().write(*a, **kw)


def item(k: int) -> Item:
    return Item("/x", "datas.Event", {"k": k}, k, k, None)


class TestOutbox:
    def test_a_full_queue_fills_the_backlog_in_order(self, caplog):
        q: queue.Queue[Item] = queue.Queue(maxsize=2)
        log = logging.getLogger("datas.recorder.test")
        ob = Outbox(q, "dev", 100, log)
        with caplog.at_level(logging.WARNING, logger="datas.recorder.test"):
            for k in range(10):
                ob.put(item(k))
        assert (q.qsize(), ob.backlog, ob.dropped, ob.peak_backlog) == (2, 8, 0, 8)
        assert "writer queue full" in caplog.text and "not keeping up" in caplog.text
        got = []
        while len(got) < 10:
            got.append(q.get().payload["k"])
            ob.drain()
        assert got == list(range(10)) and ob.backlog == 0

    def test_past_the_limit_the_oldest_are_dropped_and_counted(self, caplog):
        q: queue.Queue[Item] = queue.Queue(maxsize=2)
        ob = Outbox(q, "dev", 3, logging.getLogger("datas.recorder.test"))
        with caplog.at_level(logging.ERROR, logger="datas.recorder.test"):
            for k in range(10):
                ob.put(item(k))
        assert (ob.backlog, ob.dropped) == (3, 5)
        assert "dropped so far" in caplog.text
        out = []

        def consume():
            for _ in range(5):
                out.append(q.get(timeout=2).payload["k"])

        th = threading.Thread(target=consume)
        th.start()
        assert ob.close(timeout=2) == 0
        th.join()
        assert out == [0, 1, 7, 8, 9]  # 2..6 dropped, and counted


class TestSlowDisk:
    @pytest.mark.parametrize("backlog_limit", [100_000, 40])
    def test_nothing_is_dropped_silently(self, tmp_path, caplog, backlog_limit):
        n = 300
        t = ScriptedTransport(frames(n))
        cfg = config(
            tmp_path, queue_size=16, backlog_limit=backlog_limit, diagnostics_period_s=0.05
        )
        rec = Recorder(cfg, opener=lambda url, baud: t, sink_factory=SlowWriter)
        with caplog.at_level(logging.WARNING, logger="datas.recorder"):
            rec.start()
            deadline = time.monotonic() + 10
            seen_backlog = 0
            while time.monotonic() < deadline:
                st = rec.status()
                seen_backlog = max(seen_backlog, st.devices[0].backlog)
                if (
                    st.devices[0].messages >= n
                    and st.devices[0].backlog == 0
                    and st.queue_depth == 0
                ):
                    break
                time.sleep(0.01)
            result = rec.stop()
        (dev,) = result.devices
        counts = {"/raw/base": 0, "/gnss/base/position": 0}
        diags = []
        for m in iter_raw_messages(rec.path):
            if m.topic in counts:
                counts[m.topic] += 1
            elif m.topic == "/diagnostics/base":
                diags.append(json.loads(m.data))
        produced = 2 * n  # a raw chunk and a position per frame
        assert seen_backlog > 0 and "writer queue full" in caplog.text
        assert counts["/raw/base"] + counts["/gnss/base/position"] + dev.dropped == produced
        assert diags[-1]["dropped"] == dev.dropped
        if backlog_limit > produced:
            assert dev.dropped == 0 and counts == {"/raw/base": n, "/gnss/base/position": n}
            # the backlog lasts as long as the slow disk needs: the diagnostics say so
            assert any(
                "the disk is not keeping up" in d["text"] and d["backlog"] > 0 for d in diags
            )
        else:
            assert dev.dropped > 0 and "dropped so far" in caplog.text
            assert any(d["dropped"] > 0 for d in diags)
