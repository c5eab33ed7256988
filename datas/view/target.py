"""Open a Rerun recording stream on a :class:`~datas.view.options.ViewTarget`, and close it.

Nothing listens on a network port unless asked: ``save`` writes a file; ``connect`` is a
client; ``serve`` and ``spawn`` listen on ``target.bind``, localhost by default. (The
Rerun SDK's own ``spawn`` and ``serve_grpc`` bind every interface; this module starts
the viewer itself with ``--bind`` and builds the server sink with ``bind_ip`` instead.)
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path
from urllib.parse import urlsplit

import rerun as rr
import rerun.blueprint as rrb

from datas.errors import ConfigError, DatasError
from datas.view.options import DEFAULT_PORT, ViewOptions, ViewTarget

__all__ = [
    "ViewerError",
    "new_recording",
    "open_recording",
    "close_recording",
    "viewer_command",
    "viewer_url",
    "viewer_reachable",
]

#: How long a spawned viewer may take to start listening (s).
SPAWN_TIMEOUT_S = 15.0
#: How long a viewer may take to receive a whole recording when closing (s).
FLUSH_TIMEOUT_S = 60.0
#: A spawned viewer that exits within this time of listening did not start (s).
SPAWN_GRACE_S = 1.5
#: How long to wait for a remote viewer to accept a connection (s).
CONNECT_TIMEOUT_S = 3.0


class ViewerError(DatasError):
    """A Rerun viewer could not be spawned, reached or served."""


def new_recording(
    name: str, options: ViewOptions | None = None, recording_id: uuid.UUID | None = None
) -> rr.RecordingStream:
    """A fresh recording stream (not the global one), named ``name``.

    Its recording id is new unless ``recording_id`` is given (a stream that reconnects
    to a viewer continues the same recording there). Only the ``gpst`` timeline is
    used: the SDK's ``log_time``/``log_tick`` are off.
    """
    opts = options or ViewOptions()
    rec = rr.RecordingStream(opts.application_id, recording_id=recording_id or uuid.uuid4())
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.send_recording_name(name)
    return rec


def viewer_url(host: str, port: int) -> str:
    """The gRPC URL of a viewer or server listening on ``host``:``port``."""
    if host in ("0.0.0.0", "::", ""):  # noqa: S104 - a wildcard bind is reached on localhost
        host = "127.0.0.1"
    if ":" in host:
        host = f"[{host}]"
    return f"rerun+http://{host}:{port}/proxy"


def _rerun_executable() -> str:
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).parent / "rerun"
        if exe.is_file() and os.access(exe, os.X_OK):
            return str(exe)
    except ImportError:  # pragma: no cover - rerun-sdk ships rerun_cli
        pass
    found = shutil.which("rerun")
    if found is None:
        raise ViewerError("no Rerun viewer executable (install rerun-sdk: pip install datas[view])")
    return found


def viewer_command(target: ViewTarget, executable: str | None = None) -> list[str]:
    """The command line that spawns a local viewer for ``target``: listening on
    ``target.bind`` (localhost by default), ``target.port``."""
    return [
        executable or _rerun_executable(),
        "--port",
        str(target.port),
        "--bind",
        target.bind,
        "--memory-limit",
        target.memory_limit,
        "--hide-welcome-screen",
        "--expect-data-soon",
    ]


def _listening(host: str, port: int, timeout_s: float = 0.3) -> bool:
    if host in ("0.0.0.0", "::", ""):  # noqa: S104
        host = "127.0.0.1"
    with contextlib.suppress(OSError), socket.create_connection((host, port), timeout=timeout_s):
        return True
    return False


def _await_listening(
    host: str, port: int, listening: bool, timeout_s: float = CONNECT_TIMEOUT_S
) -> bool:
    """Wait until ``host:port`` listens (or, ``listening`` False, no longer does); whether
    it came to that within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while _listening(host, port, timeout_s=0.2) != listening:
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def _port_free(host: str, port: int) -> bool:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _url_address(url: str) -> tuple[str, int]:
    parts = urlsplit(url.replace("rerun+", "", 1).replace("rerun://", "https://", 1))
    try:
        port = parts.port
    except ValueError:
        raise ConfigError(f"viewer URL {url!r}: bad port") from None
    if not parts.hostname:
        raise ConfigError(f"viewer URL {url!r}: no host")
    return parts.hostname, port or DEFAULT_PORT


def viewer_reachable(url: str, timeout_s: float = CONNECT_TIMEOUT_S) -> bool:
    """Whether something accepts TCP connections at the viewer URL's host and port."""
    host, port = _url_address(url)
    return _listening(host, port, timeout_s=timeout_s)


def _check_reachable(url: str) -> None:
    if not viewer_reachable(url):
        raise ViewerError(
            f"no viewer answers at {url} (start one there with: rerun --bind 0.0.0.0)"
        )


def _no_display() -> bool:
    return sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )


def _spawn(target: ViewTarget) -> str:
    """Start a local viewer (detached), or find one already on the port; its URL."""
    url = viewer_url(target.bind, target.port)
    if _listening(target.bind, target.port):
        return url  # a viewer is already there: use it, as rerun's own spawn does
    if _no_display():
        raise ViewerError(
            "no display to spawn the Rerun viewer on (DISPLAY and WAYLAND_DISPLAY are unset); "
            "use --save FILE.rrd, --serve, or --connect URL"
        )
    log = tempfile.TemporaryFile()
    try:
        proc = subprocess.Popen(
            viewer_command(target),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=log,
            start_new_session=True,  # the viewer outlives `datas view`
            env={**os.environ, "RERUN_APP_ONLY": "true"},
        )
    except OSError as e:
        log.close()
        raise ViewerError(f"cannot start the Rerun viewer: {e.strerror}") from None
    deadline = time.monotonic() + SPAWN_TIMEOUT_S
    listening_since: float | None = None
    try:
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                log.seek(0)
                text = log.read().decode(errors="replace")
                lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
                why = next((ln for ln in lines if "panicked" in ln or "rror" in ln), "")
                raise ViewerError(
                    f"the Rerun viewer exited (status {proc.returncode})"
                    + (f": {why[:200]}" if why else "")
                    + "; use --save FILE.rrd, --serve, or --connect URL"
                )
            if listening_since is None and _listening(target.bind, target.port):
                listening_since = time.monotonic()
            # a viewer that cannot open its window exits right after it starts listening
            if listening_since is not None and time.monotonic() - listening_since > SPAWN_GRACE_S:
                return url
            time.sleep(0.1)
    finally:
        log.close()
    raise ViewerError(f"the Rerun viewer did not listen on {url} within {SPAWN_TIMEOUT_S:g} s")


def open_recording(
    target: ViewTarget,
    name: str,
    blueprint: rrb.BlueprintLike | None,
    options: ViewOptions | None = None,
    recording_id: uuid.UUID | None = None,
) -> tuple[rr.RecordingStream, str | None]:
    """A new recording stream sending to ``target``, with ``blueprint`` as its default.

    Returns
    -------
    (RecordingStream, str or None)
        The stream, and the URL a viewer listens on (serve, spawn, connect) or None.

    Raises
    ------
    ConfigError
        The ``.rrd`` file's folder does not exist.
    ViewerError
        The port is taken (serve), or the viewer could not be started (spawn).
    """
    rec = new_recording(name, options, recording_id)
    kind = target.kind
    if kind == "save":
        assert target.save is not None
        out = Path(target.save)
        if not out.parent.is_dir():
            raise ConfigError(f"{out}: folder {out.parent} does not exist")
        if out.is_dir():
            raise ConfigError(f"{out}: is a folder, not an .rrd file")
        rec.save(out, default_blueprint=blueprint)
        return rec, None
    if kind == "connect":
        assert target.connect is not None
        _check_reachable(target.connect)
        rec.connect_grpc(target.connect, default_blueprint=blueprint)
        return rec, target.connect
    if kind == "serve":
        if not _port_free(target.bind, target.port):
            raise ViewerError(f"cannot serve on {target.bind}:{target.port}: the port is in use")
        sink = rr.GrpcServerSink(bind_ip=target.bind, port=target.port)
        rec.set_sinks(sink, default_blueprint=blueprint)
        if not _await_listening(target.bind, target.port, True):  # it binds on its own thread
            rec.disconnect()
            raise ViewerError(f"the server did not listen on {target.bind}:{target.port}")
        return rec, viewer_url(target.bind, target.port)
    url = _spawn(target)
    rec.connect_grpc(url, default_blueprint=blueprint)
    return rec, url


def close_recording(
    rec: rr.RecordingStream,
    target: ViewTarget,
    *,
    timeout_s: float = FLUSH_TIMEOUT_S,
    check: bool = True,
) -> None:
    """Flush and close ``rec`` (finishing the ``.rrd`` file, or stopping the server).

    A served recording returns once its port no longer listens, so that the next run may take it.

    Raises
    ------
    ViewerError
        With ``check``: the viewer did not take the recording within ``timeout_s``.
    """
    error: str | None = None
    try:
        rec.flush(timeout_sec=timeout_s)
    except RuntimeError as e:  # the SDK's way of saying the viewer never answered
        error = str(e).splitlines()[0] if str(e) else type(e).__name__
    finally:
        rec.disconnect()
    # the server stops on its own thread, as it started
    if target.kind == "serve" and not _await_listening(target.bind, target.port, False):
        if check:
            raise ViewerError(f"the server still listens on {target.bind}:{target.port}")
    if error is not None and check:
        where = target.connect or (str(target.save) if target.save else target.kind)
        raise ViewerError(f"the recording did not reach {where}: {error}")
