"""Fixtures of the view tests: no drain thread outlives its test; readers of .rrd files."""

from __future__ import annotations

import threading
import time
from collections import Counter
from pathlib import Path

import psutil
import pytest
import rerun as rr

FIXTURE = Path(__file__).resolve().parents[2] / "fixtures" / "flight9-demo.mcap"


@pytest.fixture(autouse=True)
def no_live_view_thread_left():
    """Fail a test that leaves a live-view drain thread running (after a grace period)."""
    yield
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        alive = [t for t in threading.enumerate() if t.name == "datas-live-view"]
        if not alive:
            return
        time.sleep(0.05)
    pytest.fail(f"{len(alive)} live-view thread(s) still running after the test")


def listening() -> set[tuple[str, int]]:
    """(address, port) of every socket this process listens on."""
    return {
        (c.laddr.ip, c.laddr.port)
        for c in psutil.Process().net_connections("inet")
        if c.status == psutil.CONN_LISTEN
    }


def rrd_rows(path: Path) -> tuple[Counter[str], set[str], set[str]]:
    """Temporal rows per entity, entities with static data, and timelines of an .rrd file."""
    rows: Counter[str] = Counter()
    static: set[str] = set()
    timelines: set[str] = set()
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
        else:
            rows[chunk.entity_path] += chunk.num_rows
            timelines.update(chunk.timeline_names)
    return rows, static, timelines


def rrd_column(path: Path, entity: str, column: str) -> tuple[list[int], list]:
    """The gpst times (ns, POSIX scale) and values of one temporal column, in time order."""
    out = []
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        t = batch.column("gpst").cast("int64").to_pylist()
        out.extend(zip(t, batch.column(column).to_pylist(), strict=True))
    out.sort(key=lambda r: r[0])
    return [r[0] for r in out], [r[1] for r in out]
