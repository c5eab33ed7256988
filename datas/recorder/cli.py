"""Command-line handlers of the recorder: ``datas acquire``, ``datas replay``, ``datas event``.

``datas.cli`` registers them with :func:`add_acquire`, :func:`add_replay` and
:func:`add_event`; ``python -m datas.recorder`` runs them on their own (:func:`main`). These
are the only functions of ``datas.recorder`` that print; failures are raised as
:class:`~datas.errors.DatasError` for ``datas.cli`` to report in one line.

``datas acquire --config FIELD.toml`` records until SIGINT (Ctrl-C) or SIGTERM, which finish
the flight file cleanly; a live status screen shows each device (``--no-status``, or a
non-terminal output, logs to stderr instead). The log goes beside the flight file
(``NAME.log``).

``--view`` (``datas acquire`` and ``datas replay``) streams the readings to a Rerun viewer as
they are written: a viewer is spawned (listening on ``--bind``, localhost by default, port
``--port``), or ``--connect URL`` sends to one elsewhere, ``--save FILE.rrd`` writes a
recording without a display, ``--serve`` hosts one for viewers to connect to; each of these
implies ``--view``. The view runs off the recorder's writer through
:class:`~datas.view.live.LiveViewSink`: a viewer that is slow, absent or closed drops view
updates, never data. Without the Rerun SDK, the option says so in one line and the recording
goes on without the view.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as dt
import logging
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from datas.errors import DatasError, DeviceError

if TYPE_CHECKING:
    from datas.recorder.config import RecorderConfig
    from datas.recorder.daemon import Recorder, RecorderResult, RecorderStatus
    from datas.recorder.writer import ViewSink

__all__ = ["add_acquire", "add_event", "add_replay", "main"]

_LOGGER = "datas.recorder"
_FORMAT = "%(asctime)s %(levelname)s %(message)s"


class _Lines(logging.Handler):
    """Keeps the last log lines for the status screen."""

    def __init__(self, n: int = 50) -> None:
        super().__init__(logging.INFO)
        self.lines: deque[str] = deque(maxlen=n)
        self.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s", "%H:%M:%S"))

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(self.format(record))


@contextlib.contextmanager
def _logging(log_file: Path, *, to_stderr: bool) -> Iterator[_Lines]:
    """Send the recorder's log to `log_file` (and stderr) for the length of the block."""
    log = logging.getLogger(_LOGGER)
    old = (log.level, log.propagate)
    log_file.parent.mkdir(parents=True, exist_ok=True)
    handlers: list[logging.Handler] = []
    fh = logging.FileHandler(log_file, encoding="utf-8")
    fh.setFormatter(logging.Formatter(_FORMAT))
    handlers.append(fh)
    lines = _Lines()
    handlers.append(lines)
    if to_stderr:
        sh = logging.StreamHandler(sys.stderr)
        sh.setFormatter(logging.Formatter("%(asctime)s %(message)s", "%H:%M:%S"))
        handlers.append(sh)
    for h in handlers:
        log.addHandler(h)
    log.setLevel(logging.INFO)
    log.propagate = False
    try:
        yield lines
    finally:
        for h in handlers:
            log.removeHandler(h)
            h.close()
        log.setLevel(old[0])
        log.propagate = old[1]


@contextlib.contextmanager
def _signals(stop: threading.Event) -> Iterator[None]:
    """SIGINT and SIGTERM set `stop` (the file is then closed cleanly) for the block."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {}

    def handler(signum: int, frame: object) -> None:
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        old[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


def _show_status(args: argparse.Namespace) -> bool:
    return not args.no_status and sys.stdout.isatty()


def _fmt_ms(x: float | None) -> str:
    return "-" if x is None else f"{x:.3g} ms"


# -- live view --------------------------------------------------------------------------


def _add_view_options(p: argparse.ArgumentParser) -> None:
    from datas.view.options import DEFAULT_PORT, LOCALHOST

    g = p.add_argument_group(
        "live view",
        "stream the readings to a Rerun viewer as they are written (needs rerun-sdk: "
        "pip install 'datas[view]'); a slow or absent viewer drops view updates, never data",
    )
    g.add_argument(
        "--view",
        action="store_true",
        help="show the readings live: spawn a viewer (listening on --bind:--port), unless "
        "--connect, --save or --serve says otherwise",
    )
    where = g.add_mutually_exclusive_group()
    where.add_argument(
        "--connect",
        metavar="URL",
        help="send to a viewer already running, e.g. rerun+http://192.168.1.20:9876/proxy",
    )
    where.add_argument(
        "--save", type=Path, metavar="FILE.rrd", help="write a Rerun recording, no display"
    )
    where.add_argument(
        "--serve", action="store_true", help="host the live recording for viewers to connect to"
    )
    g.add_argument(
        "--bind",
        default=LOCALHOST,
        metavar="IP",
        help=f"address a spawned or served viewer listens on (default {LOCALHOST}; 0.0.0.0 "
        "opens it to the field network)",
    )
    g.add_argument(
        "--port", type=int, default=None, help=f"viewer or server port (default {DEFAULT_PORT})"
    )


def _view_wanted(args: argparse.Namespace) -> bool:
    return bool(args.view or args.connect or args.save or args.serve)


def _live_view(args: argparse.Namespace, cfg: RecorderConfig) -> ViewSink | None:
    """The live view the options ask for, or None (not asked, or no Rerun SDK: said once)."""
    if not _view_wanted(args):
        return None
    try:
        import rerun  # noqa: F401
    except ImportError:
        print(
            "datas: --view needs the Rerun SDK (pip install 'datas[view]'); recording without "
            "the live view",
            file=sys.stderr,
            flush=True,
        )
        return None
    from datas.view.live import LiveViewSink
    from datas.view.options import DEFAULT_PORT, ViewTarget

    target = ViewTarget(
        save=args.save,
        connect=args.connect,
        serve=bool(args.serve),
        bind=args.bind,
        port=args.port if args.port is not None else DEFAULT_PORT,
    )
    heights = tuple(a.height_m for d in cfg.devices if d.daq is not None for a in d.daq.anemometers)
    return LiveViewSink(
        target=target,
        site=cfg.site,
        aerostat=cfg.aerostat,
        name=f"{cfg.flight.name} (live)",
        heights=heights or (3.0, 5.0, 10.0),
    )


class _ViewWatch:
    """Says in the log when the live view meets a problem (viewer absent, closed...)."""

    def __init__(self) -> None:
        self.sink: object | None = None
        self._said: str | None = None

    def check(self) -> None:
        st = getattr(self.sink, "stats", None)
        err = getattr(st, "last_error", None)
        if err and err != self._said:
            self._said = err
            logging.getLogger(_LOGGER).warning(
                "live view: %s (view updates are dropped; the recording goes on)", err
            )


def _print_view(result: RecorderResult) -> None:
    st = result.view
    if st is None:
        return
    why = f"; {st.last_error}" if getattr(st, "last_error", None) else ""
    print(f"  live view: {st.shown} readings shown, {st.dropped} view updates dropped{why}")


# -- acquire ----------------------------------------------------------------------------


def _cmd_acquire(args: argparse.Namespace) -> int:
    from datas.recorder.config import load_config
    from datas.recorder.daemon import Recorder

    cfg = load_config(args.config)
    if args.duration is not None and not args.duration > 0:
        raise DatasError(f"--duration must be > 0 s, got {args.duration}")
    view = _live_view(args, cfg)
    watch = _ViewWatch()
    watch.sink = view
    try:
        rec = Recorder(cfg, output=args.output, view=view)
    except BaseException:
        if view is not None:
            view.close()
        raise
    show = _show_status(args)
    stop = threading.Event()
    with _logging(rec.path.with_suffix(".log"), to_stderr=not show) as lines, _signals(stop):
        try:
            rec.start()
        except BaseException:
            if view is not None:
                view.close()
            raise
        print(f"recording to {rec.path} (Ctrl-C to stop)", file=sys.stderr, flush=True)
        try:
            _run(rec, stop, args.duration, show, lines, watch)
        finally:
            result = rec.stop()
    _print_result(result)
    _print_view(result)
    if result.errors:
        where = f"{result.path}: "
        raise DeviceError(
            "; ".join(e if e.startswith(str(result.path)) else where + e for e in result.errors)
        )
    return 0


def _run(
    rec: Recorder,
    stop: threading.Event,
    duration: float | None,
    show: bool,
    lines: _Lines,
    watch: _ViewWatch,
) -> None:
    from datas.recorder.status import render_status

    end = None if duration is None else time.monotonic() + duration

    def over() -> bool:
        watch.check()
        return (
            stop.is_set() or rec.failed is not None or (end is not None and time.monotonic() >= end)
        )

    if not show:
        while not over():
            stop.wait(0.2)
        return
    from rich.live import Live

    with Live(render_status(rec.status(), lines.lines), refresh_per_second=2) as live:
        while not over():
            stop.wait(0.5)
            live.update(render_status(rec.status(), lines.lines))


def _print_result(result: RecorderResult) -> None:
    print(f"{result.path}: {result.messages} messages")
    for d in result.devices:
        print(
            f"  {d.name}: {d.messages} readings, {d.bytes} bytes, {d.bad_frames} bad frames, "
            f"{d.reconnects} reconnects, {d.dropped} dropped; {d.text}"
        )
    if result.time_info is not None:
        print(
            f"  datas.time: leap_seconds {result.time_info.leap_seconds}; {result.time_info.clock}"
        )


def add_acquire(sub: argparse._SubParsersAction) -> None:
    """Register ``datas acquire``."""
    p = sub.add_parser(
        "acquire",
        help="record a flight from the devices of a FIELD.toml (the DATAS daemon)",
        description="Record every device of the configuration into one flight file, until "
        "Ctrl-C or SIGTERM (the file is then closed cleanly). One reader thread per device, "
        "GNSS readings stamped with the receivers' GPST, every byte on /raw/<device>.",
    )
    p.add_argument("--config", type=Path, required=True, help="the field configuration (TOML)")
    p.add_argument("-o", "--output", type=Path, help="the flight file (default: [output] path)")
    p.add_argument("--no-status", action="store_true", help="no live status screen; log to stderr")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    _add_view_options(p)
    p.set_defaults(handler=_cmd_acquire)


# -- replay -----------------------------------------------------------------------------


def _cmd_replay(args: argparse.Namespace) -> int:
    from datas.drivers.fake import parse_faults
    from datas.recorder.replay import replay

    faults = parse_faults(args.faults) if args.faults else ()
    src = Path(args.fixture)
    out = args.output or Path("out/replay") / f"{src.stem if src.is_file() else src.name}.mcap"
    show = _show_status(args)
    stop = threading.Event()
    state: dict[str, object] = {}
    watch = _ViewWatch()

    def make_view(cfg: RecorderConfig) -> ViewSink | None:
        watch.sink = _live_view(args, cfg)
        return watch.sink  # type: ignore[return-value]

    with _logging(out.with_suffix(".log"), to_stderr=not show) as lines, _signals(stop):
        live = None
        if show:
            from rich.live import Live

            live = Live(refresh_per_second=2)
            live.start()

        def on_status(st: RecorderStatus) -> None:
            watch.check()
            if live is not None:
                from datas.recorder.status import render_status

                live.update(render_status(st, lines.lines))

        def on_start(wall_s: float) -> None:
            state["start"] = wall_s
            print(
                f"replay: streaming {src} at {args.speed:g}x from "
                f"{dt.datetime.fromtimestamp(wall_s, dt.UTC):%H:%M:%S.%f} UTC (t0={wall_s:.6f})",
                file=sys.stderr,
                flush=True,
            )

        try:
            res = replay(src, out, speed=args.speed, faults=faults, on_start=on_start,
                         on_status=on_status, stop=stop, view=make_view)  # fmt: skip
        finally:
            if live is not None:
                live.stop()
    print(f"{res.flight}: replay of {res.fixture} at {res.speed:g}x in {res.wall_s:.1f} s")
    for d in res.devices:
        mark = "ok" if d.ok else "FAILED"
        print(
            f"  {d.device}: {d.recorded}/{d.expected} positions recorded on {d.topic} [{mark}]"
            f"; {d.missing} missing ({d.affected} hit by faults, {d.missing_outside_outages} "
            f"outside them); {d.stamp_errors} stamp errors; {d.bad_frames} bad frames, "
            f"{d.reconnects} reconnects, {d.dropped} dropped"
        )
    for t in res.tension:
        mark = "ok" if t.ok else "FAILED"
        stamps = ""
        if t.stamp_error_ms is not None:
            med, p95, worst = t.stamp_error_ms
            stamps = (
                f"; stamps vs truth {med:.1f} ms median, {p95:.0f} ms at 95 %, "
                f"{worst:.0f} ms at most (WLAN bursts)"
            )
        value = "" if t.value_error_n is None else f"; values within {t.value_error_n:.3f} N"
        print(
            f"  {t.device}: {t.recorded}/{t.expected} tension readings on {t.topic} [{mark}]; "
            f"{t.missing} missing ({t.affected} hit by faults, {t.missing_outside_outages} "
            f"outside them), {t.extra} extra; {t.bad_lines} bad lines, {t.overloads} "
            f"overloads, {t.reconnects} reconnects{stamps}{value}"
        )
    for w in res.wind:
        mark = "ok" if w.ok else "FAILED"
        err = ""
        if w.speed_error_mps is not None and w.direction_error_deg is not None:
            err = (
                f"; within {w.speed_error_mps:.3f} m/s and {w.direction_error_deg:.2f} deg "
                "of the truth"
            )
        stamp = "" if w.stamp_error_ms is None else f"; stamps {w.stamp_error_ms[0]:.1f} ms median"
        print(
            f"  {w.device} {w.height_m:g} m: {w.speeds} speeds, {w.directions} directions "
            f"[{mark}]; {w.speeds_lost} speeds and {w.directions_lost} directions lost "
            f"({w.speed_gap_outside_s + w.direction_gap_outside_s:.1f} s outside the "
            f"outages){err}{stamp}"
        )
    for o in res.outages:
        lost = sum(b - a for a, b in o.lost)
        resume = "never" if o.resume_s is None else f"resumed after {o.resume_s:.2f} s"
        extra = f", {len(o.corrupted)} frames corrupted" if o.kind == "corrupt" else ""
        extra += f", {len(o.altered)} frames with a cold-start time" if o.altered else ""
        extra += f", {o.injected} garbage bytes sent" if o.injected else ""
        unit = "scans" if o.device in {w.device for w in res.wind} else "bytes"
        print(
            f"  fault {o.kind} on {o.device} at {o.start_s:.2f} s: {resume} "
            f"({o.resume_s / res.speed if o.resume_s is not None else 0:.2f} s real), "
            f"{lost} {unit} lost{extra}"
        )
        for e in res.effects:
            if e.outage is o and (e.hit or o.device == "host"):
                r = "never" if e.resume_s is None else f"{e.resume_s:.2f} s after the return"
                print(
                    f"    {e.topic}: {e.lost} of {e.hit} readings hit lost; recording resumed {r}"
                )
    _print_view(res.recorder)
    print(f"  datas check: {'ok' if res.check_ok else 'FAILED'}; config: {res.config_path}")
    for v in res.violations:
        print(f"    - {v}")
    if stop.is_set():
        raise DatasError(f"{res.flight}: replay interrupted (the flight file is complete)")
    if res.recorder.errors:
        where = f"{res.flight}: "
        raise DatasError(
            "; ".join(
                e if e.startswith(str(res.flight)) else where + e for e in res.recorder.errors
            )
        )
    if not res.ok:
        raise DatasError(f"{res.flight}: the replay did not record every reading of {res.fixture}")
    return 0


def add_replay(sub: argparse._SubParsersAction) -> None:
    """Register ``datas replay``."""
    from datas.recorder._constants import DEFAULT_FAULTS

    p = sub.add_parser(
        "replay",
        help="play a fixture's device streams to the recorder and check the flight file",
        description="Serve each device of a fixture (serial ones on ptys, TCP ones on "
        "127.0.0.1, DAQ captures behind the DAQ interface) at its recorded pace, run the "
        "recorder against them, and check that the flight file holds every GNSS position, "
        "tension reading and wind reading of the fixture, stamped in GPST.",
    )
    p.add_argument("fixture", type=Path, help="a fixture folder (fixture.toml) or a flight file")
    p.add_argument(
        "-o", "--output", type=Path, help="the flight file (default out/replay/NAME.mcap)"
    )
    p.add_argument("--speed", type=float, default=1.0, help="play N times faster (default 1)")
    p.add_argument(
        "--faults",
        nargs="?",
        const=DEFAULT_FAULTS,
        metavar="SPEC",
        help="inject faults: KIND:DEVICE@S[+DUR][xN], comma-separated, KIND one of unplug, "
        "drop, silence, corrupt, reboot (a receiver's cold start: +DUR until its time is "
        "valid), garbage (xN random bytes), and the host's clockstep:host@S+STEP or -STEP "
        f"(its wall clock) and diskfull:host@S (no SPEC: {DEFAULT_FAULTS})",
    )
    p.add_argument("--no-status", action="store_true", help="no live status screen")
    _add_view_options(p)
    p.set_defaults(handler=_cmd_replay)


# -- event ------------------------------------------------------------------------------


def _event_folder(args: argparse.Namespace) -> Path:
    if args.dir is not None:
        return args.dir
    config = args.config
    if config is None and Path("FIELD.toml").is_file():
        config = Path("FIELD.toml")
    if config is None:
        return Path.cwd()
    from datas.recorder.config import load_config

    cfg = load_config(config)
    now = dt.datetime.now(dt.UTC)
    date = cfg.flight.date or now.date().isoformat()
    return cfg.output.resolve(cfg.flight.name, date, now).parent


def _cmd_event(args: argparse.Namespace) -> int:
    from datas.recorder.events import make_event, send_event

    ev = make_event(args.kind, args.arg, args.text or "")
    folder = _event_folder(args)
    lock = send_event(folder, ev)
    what = ev.text if ev.value is None else f"{ev.value:g}" + (f" {ev.text}" if ev.text else "")
    print(f"event {ev.kind} {what} sent to the recorder of {lock.flight} (pid {lock.pid})")
    return 0


def add_event(sub: argparse._SubParsersAction) -> None:
    """Register ``datas event``."""
    p = sub.add_parser(
        "event",
        help="mark an operator event (tether_length 30, winch out) in the running recording",
        description="Send an operator event to the recorder running in a flight folder (a "
        "spool file there; nothing listens on a network port). The recorder stamps it in "
        "GPST at the moment this command ran.",
    )
    p.add_argument("kind", help="tether_length, winch, note, ...")
    p.add_argument(
        "arg", nargs="?", help="tether_length: metres; winch: in, out or stop; note: text"
    )
    p.add_argument("--text", help="extra text")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--dir", type=Path, help="the flight folder of the running recorder")
    where.add_argument(
        "--config", type=Path, help="the recorder's FIELD.toml (default ./FIELD.toml, if any)"
    )
    p.set_defaults(handler=_cmd_event)


# -- standalone -------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """A parser with the recorder's three commands (``python -m datas.recorder``)."""
    parser = argparse.ArgumentParser(prog="python -m datas.recorder")
    parser.add_argument("--debug", action="store_true", help="show a traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for add in (add_acquire, add_replay, add_event):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one of the recorder's commands; ``datas.cli.main``'s exit statuses."""
    import traceback

    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except DatasError as e:
        if args.debug:
            traceback.print_exc()
        print(f"datas: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("datas: interrupted", file=sys.stderr)
        return 130
