"""datas.ensemble: the same members, the same numbers, wherever they run."""

from __future__ import annotations

import os
import signal
import sys
import time

import pandas as pd
import pytest

from datas.diagnose.simsource import Nuisance, SimSummarySource
from datas.ensemble import (
    ENV_SCHEDULER,
    DaskExecutor,
    SerialExecutor,
    make_executor,
    resolve_cluster,
)
from datas.errors import ConfigError, DatasError
from datas.sim.config import SimConfig
from datas.sim.output import FlightSpec

SPEC = FlightSpec(lengths_m=(15.0,), segment_s=60.0, spinup_s=30.0, truth_rate_hz=0.0)
SEEDS = [11, 12, 13, 14]
SETTINGS = {"vertical_gusts": {"sigma_w": 0.6}}


def _summaries(executor, settings=None, seeds=SEEDS) -> list[pd.Series]:
    with SimSummarySource(SimConfig(), SPEC, Nuisance.for_duration(60), executor=executor) as src:
        return src.summaries(settings or {}, seeds)


def _assert_same(a: list[pd.Series], b: list[pd.Series]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        pd.testing.assert_series_equal(x, y, check_exact=True)


@pytest.fixture(scope="module")
def reference() -> dict[str, list[pd.Series]]:
    with make_executor(workers=2, cluster=None) as ex:
        return {"base": _summaries(ex), "gusts": _summaries(ex, SETTINGS)}


@pytest.fixture(scope="module")
def dask_cluster():
    pytest.importorskip("distributed")
    with make_executor(cluster="local:2") as ex:
        yield ex


def test_serial_executor_matches_pool(reference):
    with make_executor(workers=1) as ex:
        assert isinstance(ex, SerialExecutor)
        _assert_same(_summaries(ex, seeds=SEEDS[:2]), reference["base"][:2])


def test_local_cluster_matches_process_pool(reference, dask_cluster):
    assert isinstance(dask_cluster, DaskExecutor)
    assert dask_cluster.address.startswith("tcp://127.0.0.1:")
    assert len(dask_cluster.client.scheduler_info()["workers"]) == 2
    _assert_same(_summaries(dask_cluster), reference["base"])
    _assert_same(_summaries(dask_cluster, SETTINGS), reference["gusts"])


def test_source_builds_its_own_cluster_from_a_url(reference, dask_cluster):
    # what diagnose_flight / validate_flight do with DiagnoseOptions(cluster=...)
    with SimSummarySource(
        SimConfig(), SPEC, Nuisance.for_duration(60), cluster=dask_cluster.address
    ) as src:
        assert isinstance(src.executor, DaskExecutor)
        got = src.summaries({}, SEEDS)
    _assert_same(got, reference["base"])


def test_killed_worker_is_redone(reference, dask_cluster):
    client = dask_cluster.client
    seeds = SEEDS * 2  # 8 tasks on 2 single-threaded workers: both stay busy for a while
    with SimSummarySource(
        SimConfig(), SPEC, Nuisance.for_duration(60), executor=dask_cluster
    ) as src:
        args = [(src.cfg, src.spec, {}, s, src.nuisance, src.summary_cfg) for s in seeds]
        from datas.diagnose.simsource import simulate_summaries

        futs = [dask_cluster.submit(simulate_summaries, *a) for a in args]
        futs[0].result(timeout=60)
        # a worker that holds a task right now
        deadline = time.monotonic() + 30
        victim = None
        while victim is None and time.monotonic() < deadline:
            busy = [w for w, ts in client.processing().items() if ts]
            victim = busy[0] if busy else None
            time.sleep(0.05)
        assert victim is not None, "no worker was busy"
        pids = client.run(os.getpid)
        os.kill(pids[victim], signal.SIGKILL)
        got = [f.result(timeout=120) for f in futs]
    _assert_same(got, reference["base"] * 2)
    # the nanny brought a new worker process up in its place
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        now = client.run(os.getpid)
        if len(now) == 2 and pids[victim] not in now.values():
            break
        time.sleep(0.2)
    assert victim not in client.scheduler_info()["workers"]


def test_unreachable_scheduler_is_one_line_error():
    pytest.importorskip("distributed")
    t = time.perf_counter()
    with pytest.raises(ConfigError) as e:
        with make_executor(cluster="tcp://127.0.0.1:1", connect_timeout=2.0):
            pass
    assert time.perf_counter() - t < 10
    msg = str(e.value)
    assert "\n" not in msg and "tcp://127.0.0.1:1" in msg
    assert isinstance(e.value, DatasError)


def test_missing_dask_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import raises ImportError
    with pytest.raises(ConfigError, match=r"--cluster needs dask\[distributed\]"):
        with make_executor(cluster="local:2"):
            pass
    # the local default never imports it
    with make_executor(workers=1) as ex:
        assert ex.submit(pow, 2, 5).result() == 32


def test_resolve_cluster(monkeypatch):
    monkeypatch.delenv(ENV_SCHEDULER, raising=False)
    assert resolve_cluster(None) is None
    assert resolve_cluster("local:3") == "local:3"
    assert resolve_cluster("tcp://10.0.0.2:8786") == "tcp://10.0.0.2:8786"
    assert resolve_cluster("sched.lan:8786") == "tcp://sched.lan:8786"
    assert resolve_cluster("none") is None
    monkeypatch.setenv(ENV_SCHEDULER, "tcp://h:1")
    assert resolve_cluster(None) == "tcp://h:1"
    assert resolve_cluster("none") is None  # an explicit choice beats the environment
    with pytest.raises(ConfigError, match="expected tcp://HOST:PORT"):
        resolve_cluster("http//oops")
    with pytest.raises(ConfigError, match="workers"):
        with make_executor(workers=0):
            pass


def test_batch_records_errors_and_writes_summary(tmp_path):
    from datas.batch import SUMMARY_COLUMNS, batch_diagnose
    from datas.diagnose.run import DiagnoseOptions

    folder = tmp_path / "flights"
    folder.mkdir()
    (folder / "broken.mcap").write_bytes(b"not an mcap file")
    out = tmp_path / "out"
    df = batch_diagnose(folder, DiagnoseOptions(seeds=3, workers=1, quick=True), out=out)
    assert list(df.columns) == list(SUMMARY_COLUMNS)
    assert df.loc[0, "flight"] == "broken.mcap" and df.loc[0, "verdict"] == "error"
    assert (out / "summary.csv").exists() and (out / "summary.md").exists()
    assert "broken.mcap" in (out / "summary.md").read_text()
    with pytest.raises(ConfigError):
        batch_diagnose(tmp_path / "nowhere", out=out)
