"""Where ensemble members run: one executor interface for validate, diagnose and the harness.

:func:`make_executor` is a context manager yielding a :class:`concurrent.futures.Executor`:

* ``cluster=None`` (and no ``DATAS_DASK_SCHEDULER`` in the environment): local processes,
  a :class:`~concurrent.futures.ProcessPoolExecutor` ``workers`` wide (or, for
  ``workers=1``, an in-process executor that runs each call when it is submitted);
* ``cluster="tcp://HOST:PORT"`` (or ``tls://``): a running Dask scheduler; its workers
  must have the same ``datas`` (and numpy, numba) installed;
* ``cluster="local:N"`` (or ``"local"``, ``workers`` wide): a Dask ``LocalCluster`` of N
  single-threaded worker processes bound to 127.0.0.1, no dashboard.

A member is a pure function of its arguments (the seed fixes every random draw), so the
numbers do not depend on which executor ran it. On a Dask cluster a worker lost mid-run
has its tasks redone elsewhere (the scheduler reschedules them; ``retries`` also re-runs a
task that raised). Dask is imported only when a cluster is asked for.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from typing import Any

from datas.errors import ConfigError

__all__ = [
    "ENV_SCHEDULER",
    "DaskExecutor",
    "SerialExecutor",
    "make_executor",
    "resolve_cluster",
]

#: The environment variable naming a default scheduler (used when ``cluster`` is None).
ENV_SCHEDULER = "DATAS_DASK_SCHEDULER"

_MISSING = "--cluster needs dask[distributed] (pip install 'datas[cluster]')"
_LOCAL = re.compile(r"^local(?::(\d+))?$")
_REMOTE = re.compile(r"^(tcp|tls|ws|wss|inproc)://\S+$")


class SerialExecutor(Executor):
    """Runs each call in this process when it is submitted (``workers=1``)."""

    def __init__(self) -> None:
        self._shutdown = False

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        if self._shutdown:
            raise RuntimeError("cannot schedule new futures after shutdown")
        f: Future = Future()
        f.set_running_or_notify_cancel()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - delivered through the future
            f.set_exception(exc)
        return f

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._shutdown = True


class DaskExecutor(Executor):
    """A Dask client's work, seen as a :class:`concurrent.futures.Executor`.

    ``submit`` returns a :class:`concurrent.futures.Future`; every task is submitted with
    ``pure=False`` (members are never deduplicated) and ``retries``. ``client`` and
    ``cluster`` (a ``LocalCluster`` this executor started, or None) stay reachable.
    """

    def __init__(self, client: Any, cluster: Any = None, retries: int = 3) -> None:
        self.client = client
        self.cluster = cluster
        self.retries = retries
        self._inner = client.get_executor(retries=retries, pure=False)

    @property
    def address(self) -> str:
        return str(self.client.scheduler.address)

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        return self._inner.submit(fn, *args, **kwargs)

    def map(self, fn: Callable[..., Any], *iterables: Iterable[Any], **kw: Any) -> Iterator[Any]:
        return self._inner.map(fn, *iterables, **kw)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._inner.shutdown(wait=wait and not cancel_futures)


def resolve_cluster(cluster: str | None) -> str | None:
    """The cluster asked for: ``cluster`` itself, else ``$DATAS_DASK_SCHEDULER``, else None."""
    if cluster is None:
        cluster = os.environ.get(ENV_SCHEDULER) or None
    if cluster is None:
        return None
    cluster = cluster.strip()
    if not cluster or cluster.lower() in ("none", "processes"):
        return None
    if _LOCAL.match(cluster) or _REMOTE.match(cluster):
        return cluster
    if re.match(r"^[\w.\-]+:\d+$", cluster):  # HOST:PORT without a scheme
        return f"tcp://{cluster}"
    raise ConfigError(
        f"--cluster {cluster!r}: expected tcp://HOST:PORT (a Dask scheduler) or local:N"
    )


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError as exc:
        raise ConfigError(_MISSING) from exc
    return distributed


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _datas_version() -> str | None:
    try:
        from importlib.metadata import version

        return version("datas")
    except Exception:  # noqa: BLE001 - absent or broken install
        return None


@contextmanager
def make_executor(
    workers: int = 2,
    cluster: str | None = None,
    *,
    connect_timeout: float = 10.0,
    retries: int = 3,
) -> Iterator[Executor]:
    """An executor for ensemble members; see the module's docstring for ``cluster``.

    ``workers`` sizes the local process pool (and ``cluster="local"``); on a remote
    scheduler the cluster's own workers are used. ``connect_timeout`` (s) bounds the wait
    for the scheduler and for its first worker; ``retries`` is Dask's re-run count for a
    task that raised. On an error inside the block, queued tasks are cancelled.
    """
    if workers < 1:
        raise ConfigError(f"--workers = {workers}; expected >= 1")
    target = resolve_cluster(cluster)
    if target is None:
        ex: Executor = ProcessPoolExecutor(workers) if workers > 1 else SerialExecutor()
        ok = False
        try:
            yield ex
            ok = True
        finally:
            ex.shutdown(wait=True, cancel_futures=not ok)
        return
    distributed = _import_distributed()
    m = _LOCAL.match(target)
    local = None
    try:
        if m:
            n = int(m.group(1)) if m.group(1) else workers
            if n < 1:
                raise ConfigError(f"--cluster {target}: expected at least one worker")
            local = distributed.LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                scheduler_port=0,
                dashboard_address=None,
                silence_logs=40,  # logging.ERROR
            )
            client = distributed.Client(local, timeout=connect_timeout)
        else:
            client = distributed.Client(target, timeout=connect_timeout)
    except ConfigError:
        raise
    except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, CommClosedError, ...
        if local is not None:
            local.close()
        what = "cannot start a local Dask cluster" if m else "cannot reach the Dask scheduler"
        raise ConfigError(f"--cluster {target}: {what} ({_first_line(exc)})") from None
    ex = DaskExecutor(client, local, retries=retries)
    ok = False
    try:
        if local is None:
            _check_workers(client, target, connect_timeout)
        yield ex
        ok = True
    finally:
        try:
            ex.shutdown(wait=ok, cancel_futures=not ok)
        finally:
            client.close()
            if local is not None:
                local.close()


def _check_workers(client: Any, target: str, timeout: float) -> None:
    """A remote scheduler must have a worker, and its workers the same datas."""
    try:
        client.wait_for_workers(1, timeout=timeout)
    except Exception:  # noqa: BLE001 - TimeoutError in its various spellings
        raise ConfigError(
            f"--cluster {target}: the scheduler has no worker (waited {timeout:g} s)"
        ) from None

    def remote_version() -> str | None:
        # nested, so pickled by value: this module may be absent on the worker
        try:
            from importlib.metadata import version

            return version("datas")
        except Exception:  # noqa: BLE001
            return None

    mine = _datas_version()
    theirs = client.run(remote_version)
    bad = {w: v for w, v in theirs.items() if v != mine}
    if bad:
        w, v = next(iter(bad.items()))
        found = "no datas" if v is None else f"datas {v}"
        raise ConfigError(
            f"--cluster {target}: worker {w} has {found}, this machine datas {mine} "
            f"({len(bad)}/{len(theirs)} workers differ)"
        )
