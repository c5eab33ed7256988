"""The live status screen's contents (a rich renderable; ``datas.recorder.cli`` shows it).

Per device: link, rate, last value, bytes, bad frames, reconnects, dropped, what happened last;
then the clock (locked, offset, uncertainty, drift, path latencies), the writer (queue, items
held for the clock, messages written, slow flushes) and the disk space left.
"""

from __future__ import annotations

from collections.abc import Iterable

from rich.console import Group
from rich.table import Table
from rich.text import Text

from datas.recorder.daemon import RecorderStatus

__all__ = ["render_status"]


def _size(n: int | None) -> str:
    if n is None:
        return "-"
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000  # type: ignore[assignment]
    return str(n)


def render_status(st: RecorderStatus, log_lines: Iterable[str] = ()) -> Group:
    """The status screen of a recorder.

    Parameters
    ----------
    st : RecorderStatus
        From :meth:`Recorder.status`.
    log_lines : iterable of str
        The last log lines, shown under the tables.

    Returns
    -------
    rich.console.Group
    """
    t = Table(title=f"{st.path}  ({st.elapsed_s:.0f} s)", title_justify="left", expand=True)
    for col, just in (
        ("device", "left"),
        ("link", "left"),
        ("rate Hz", "right"),
        ("last value", "left"),
        ("bytes", "right"),
        ("bad", "right"),
        ("reconn.", "right"),
        ("dropped", "right"),
        ("status", "left"),
    ):
        if col in ("last value", "status"):
            t.add_column(col, justify=just, no_wrap=True, overflow="ellipsis", ratio=1)  # type: ignore[arg-type]
        else:
            t.add_column(col, justify=just, no_wrap=True, min_width=len(col))  # type: ignore[arg-type]
    for d in st.devices:
        if d.error is not None:
            link = "[bold red]failed[/]"
        elif d.connected:
            link = "[green]up[/]"
        else:
            gap = "" if d.gap_s is None else f" {d.gap_s:.0f} s"
            link = f"[red]down{gap}[/]"
        t.add_row(
            d.name,
            link,
            f"{d.rate_hz:.1f}",
            d.last_value or "-",
            _size(d.bytes),
            f"[red]{d.bad_frames}[/]" if d.bad_frames else "0",
            str(d.reconnects),
            f"[bold red]{d.dropped}[/]" if d.dropped else "0",
            Text(d.text),
        )
    c = st.clock
    if c.offset_ns is None:
        clock = "clock: waiting for the first GNSS log of the reference receiver"
    else:
        lock = "[green]locked[/]" if c.locked else "[yellow]not locked[/]"
        u = "-" if c.uncertainty_ms is None else f"{c.uncertainty_ms:.3f} ms"
        drift = "-" if c.drift_ppm is None else f"{c.drift_ppm:+.2f} ppm"
        off = "-" if st.clock_offset_ms is None else f"{st.clock_offset_ms:+.1f} ms"
        paths = ", ".join(
            f"{p.path} +{p.latency.relative_ms:.1f} ms ({p.latency.source})"
            for p in c.paths
            if p.latency is not None
        )
        clock = (
            f"clock: {lock}, uncertainty {u}, drift {drift}, {c.points} points over "
            f"{c.span_s:.0f} s, resets {c.resets}; host wall clock - GPS time {off}"
            + (f"; path latency {paths}" if paths else "")
        )
    q = f"queue {st.queue_depth}/{st.queue_size}"
    if st.queue_depth > st.queue_size // 2:
        q = f"[bold red]{q} (the disk is not keeping up)[/]"
    writer = (
        f"writer: {q}, {st.held} held for the clock, {st.written} messages written"
        + (f", [red]{st.slow_flushes} slow flushes[/]" if st.slow_flushes else "")
        + f"; disk free {_size(st.disk_free_bytes)}"
    )
    parts: list[object] = [t, Text.from_markup(clock), Text.from_markup(writer)]
    if st.writer_error:
        parts.append(Text.from_markup(f"[bold red]writer failed: {st.writer_error}[/]"))
    lines = list(log_lines)
    if lines:
        parts.append(Text("\n".join(lines[-6:]), style="dim"))
    return Group(*parts)  # type: ignore[arg-type]
