"""`datas batch DIR`: diagnose every flight of a folder as one job.

:func:`batch_diagnose` runs :func:`datas.diagnose.run.diagnose_flight` on each ``*.mcap``
of a folder (sorted by name), writes each flight's report under ``OUT/<stem>/`` and one
table of the outcomes, ``OUT/summary.csv`` and ``OUT/summary.md``: the verdict, the
effects chosen and their parameters, the loss before and after the fit, the held-out
check and the wall time. A flight that cannot be diagnosed (a :class:`DatasError`: no
anemometer, no segment, a broken file) gets a row with its error; the others go on.

With ``cluster`` every flight's ensembles go to the same cluster (a ``local:N`` cluster is
started once for the whole job) and ``parallel`` flights are diagnosed at once, so that a
cluster wider than one diagnosis's ensemble stays busy. The numbers do not depend on
either (the seeds fix them).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import pandas as pd

from datas.errors import ConfigError, DatasError

__all__ = ["SUMMARY_COLUMNS", "add_batch", "batch_diagnose"]

#: The columns of ``summary.csv``, in order.
SUMMARY_COLUMNS = (
    "flight",
    "verdict",
    "chosen",
    "params",
    "loss_before",
    "loss_after",
    "threshold",
    "heldout_segment_m",
    "heldout_before",
    "heldout_after",
    "simulations",
    "wall_time_s",
    "report",
    "error",
)

Say = Callable[[str], None]


def _row(path: Path, out_dir: Path, options: Any) -> dict[str, Any]:
    from datas.diagnose.report import write_diagnosis_report
    from datas.diagnose.run import diagnose_flight
    from datas.flight import read_flight, screen_for_analysis

    t0 = time.perf_counter()
    row: dict[str, Any] = dict.fromkeys(SUMMARY_COLUMNS)
    row["flight"] = path.name
    try:
        # an unusable flight is a row with its error, before any simulation
        screen_for_analysis(read_flight(path), purpose="datas batch", need_wind=True)
        res, ctx = diagnose_flight(path, options)
        files = write_diagnosis_report(res, out_dir / path.stem, ctx)
    except DatasError as exc:
        row.update(verdict="error", error=str(exc).splitlines()[0] if str(exc) else repr(exc))
        row["wall_time_s"] = time.perf_counter() - t0
        return row
    fit = res.fit
    row.update(
        verdict=res.verdict,
        chosen=";".join(c.effect for c in res.chosen),
        params=json.dumps({c.effect: c.params for c in res.chosen}, sort_keys=True, default=float),
        loss_before=float(fit.get("before", res.loss)),
        loss_after=float(fit.get("after", res.loss)),
        threshold=float(res.threshold),
        heldout_segment_m=fit.get("heldout_segment_m"),
        heldout_before=fit.get("heldout_before"),
        heldout_after=fit.get("heldout_after"),
        simulations=int(res.simulations),
        wall_time_s=time.perf_counter() - t0,
        report=str(files.get("html", out_dir / path.stem)),
        error="",
    )
    return row


def batch_diagnose(
    folder: Path,
    options: Any = None,
    cluster: str | None = None,
    out: Path | None = None,
    parallel: int = 1,
    progress: Say | None = None,
) -> pd.DataFrame:
    """Diagnose every ``*.mcap`` of ``folder``; the summary table (one row a flight).

    ``options`` is a :class:`datas.diagnose.run.DiagnoseOptions` (its own ``cluster`` is
    used when ``cluster`` is None); ``out`` defaults to ``FOLDER/batch-diagnosis``.
    """
    from datas.diagnose.run import DiagnoseOptions
    from datas.ensemble import DaskExecutor, make_executor, resolve_cluster

    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(f"{folder}: not a folder")
    flights = sorted(folder.glob("*.mcap"))
    if not flights:
        raise ConfigError(f"{folder}: no *.mcap flight file in it")
    if parallel < 1:
        raise ConfigError(f"--parallel = {parallel}; expected >= 1")
    opt = options or DiagnoseOptions()
    out = Path(out) if out is not None else folder / "batch-diagnosis"
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda m: None)
    target = resolve_cluster(cluster if cluster is not None else opt.cluster)
    t_all = time.perf_counter()
    rows: list[dict[str, Any]] = []
    if target is None:
        opt = replace(opt, cluster="none")  # local processes, whatever the environment says
        rows = _run(flights, out, opt, parallel, say)
    else:
        # one cluster for the whole job: each diagnosis connects to its scheduler
        with make_executor(opt.workers, target) as ex:
            assert isinstance(ex, DaskExecutor)
            rows = _run(flights, out, replace(opt, cluster=ex.address), parallel, say)
    df = pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))
    df.to_csv(out / "summary.csv", index=False)
    (out / "summary.md").write_text(_markdown(df, folder, time.perf_counter() - t_all, target))
    return df


def _run(flights: list[Path], out: Path, opt: Any, parallel: int, say: Say) -> list[dict]:
    n = len(flights)
    if parallel == 1 or n == 1:
        rows = []
        for i, p in enumerate(flights):
            rows.append(_row(p, out, opt))
            say(_line(i + 1, n, rows[-1]))
        return rows
    with ThreadPoolExecutor(min(parallel, n)) as pool:
        futs = [pool.submit(_row, p, out, opt) for p in flights]
        rows = []
        for i, f in enumerate(futs):
            rows.append(f.result())
            say(_line(i + 1, n, rows[-1]))
        return rows


def _line(i: int, n: int, row: dict[str, Any]) -> str:
    what = row["error"] if row["verdict"] == "error" else (row["chosen"] or "nothing chosen")
    return f"[{i}/{n}] {row['flight']}: {row['verdict']} ({what}) {row['wall_time_s']:.0f} s"


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and v != v):
        return ""
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v).replace("|", "\\|")


def _markdown(df: pd.DataFrame, folder: Path, wall_s: float, target: str | None) -> str:
    cols = [
        "flight",
        "verdict",
        "chosen",
        "params",
        "loss_before",
        "loss_after",
        "heldout_before",
        "heldout_after",
        "wall_time_s",
        "error",
    ]
    counts = df["verdict"].value_counts().to_dict()
    lines = [
        f"# Batch diagnosis of {folder}",
        "",
        f"{len(df)} flights in {wall_s:.0f} s on {target or 'local processes'}: "
        + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())),
        "",
        "| " + " | ".join(cols) + " |",
        "|" + "|".join("---" for _ in cols) + "|",
    ]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(_fmt(r[c]) for c in cols) + " |")
    lines.append("")
    lines.append("Each flight's report: `<stem>/report.html`; every column: `summary.csv`.")
    return "\n".join(lines) + "\n"


def _cmd_batch(args: argparse.Namespace) -> int:
    from datas.diagnose.run import DiagnoseOptions
    from datas.ensemble import resolve_cluster

    resolve_cluster(args.cluster)  # a bad --cluster is one line before any flight is read

    opt = DiagnoseOptions(seeds=args.seeds, workers=args.workers, quick=args.quick)
    out = args.out or args.folder / "batch-diagnosis"
    df = batch_diagnose(
        args.folder,
        opt,
        cluster=args.cluster,
        out=out,
        parallel=args.parallel,
        progress=lambda m: print(m, flush=True),
    )
    bad = int((df["verdict"] == "error").sum())
    print(f"{len(df)} flights, {bad} errors; summary: {out / 'summary.md'}")
    if bad == len(df):
        first = df.iloc[0]
        raise DatasError(
            f"{args.folder}: none of its {len(df)} flight(s) could be diagnosed "
            f"(e.g. {first['error']})"
        )
    return 0


def add_batch(sub: argparse._SubParsersAction) -> None:
    """Register ``datas batch DIR [--out DIR] [--cluster URL] [--seeds N] [--quick]``."""
    p = sub.add_parser(
        "batch",
        help="diagnose every flight file of a folder as one job, with one summary table",
        description="Run `datas diagnose` on each *.mcap of a folder, write each report "
        "under OUT/<stem>/ and a summary (summary.csv, summary.md) of the verdicts, the "
        "effects chosen and their parameters, the losses and the wall times.",
    )
    p.add_argument("folder", type=Path, help="folder of MCAP flight files")
    p.add_argument("--out", type=Path, help="output folder (default: DIR/batch-diagnosis)")
    p.add_argument(
        "--cluster",
        metavar="URL",
        help="run the ensembles on a Dask scheduler (tcp://HOST:PORT) or a local Dask "
        "cluster (local:N); default: local processes, or $DATAS_DASK_SCHEDULER",
    )
    p.add_argument("--seeds", type=int, default=12, help="ensemble size (default 12)")
    p.add_argument("--workers", type=int, default=2, help="local processes (default 2)")
    p.add_argument("--parallel", type=int, default=1, help="flights diagnosed at once (default 1)")
    p.add_argument("--quick", action="store_true", help="small ensembles, for CI-sized runs")
    p.set_defaults(handler=_cmd_batch)
