"""`datas demo`: the main job on the bundled fixture flight, with a report at the end.

The demo is a list of steps, each reading what the previous ones wrote and adding a
section to ``report.md`` in the output folder. It grows as the parts of datas land:
first the bundled receiver, load-cell and anemometer streams (``fixtures/gnss-demo``, a
simulated Flight 9 through the instrument encoders) are replayed through fake ports into the
real recorder; then the bundled flight is checked, read, analysed, validated against the
simulator and diagnosed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from rich.console import Console

from datas.errors import FlightFormatError
from datas.flight import check_flight, read_flight

__all__ = ["run_demo", "bundled_fixture", "DemoContext"]


def bundled_fixture() -> Path:
    """The bundled demo flight (``fixtures/flight9-demo.mcap`` beside the package)."""
    root = Path(__file__).resolve().parent.parent
    path = root / "fixtures" / "flight9-demo.mcap"
    if not path.exists():
        raise FlightFormatError(
            f"{path}: the bundled fixture flight is missing (run "
            "`python fixtures/make_demo_flight.py` in a clone of the repository)"
        )
    return path


@dataclass
class DemoContext:
    """What the steps share: the flight, the output folder and the report being written."""

    flight_path: Path
    out_dir: Path
    console: Console
    sections: list[str] = field(default_factory=list)
    quick: bool = False  # small ensembles (CI)


def bundled_replay_fixture() -> Path:
    """The bundled device streams (``fixtures/gnss-demo`` beside the package)."""
    return Path(__file__).resolve().parent.parent / "fixtures" / "gnss-demo"


def _step_replay(ctx: DemoContext) -> None:
    from datas.recorder.replay import replay

    fixture = bundled_replay_fixture()
    if not (fixture / "fixture.toml").exists():
        ctx.console.print(f"[yellow]replay skipped[/]: no fixture at {fixture}")
        return
    out = ctx.out_dir / "replay" / "gnss-demo.mcap"
    out.parent.mkdir(parents=True, exist_ok=True)
    ctx.console.print("[bold]replay[/]: the bundled device streams into the real recorder ...")
    res = replay(fixture, out, speed=10.0)
    lines = [
        "## 0. Acquisition, replayed",
        "",
        f"`datas replay {fixture.name} --speed 10`: the receivers on a pty and a socket, the "
        "load cell on a socket (SeriaLan), the anemometer tower as a DAQ capture, into the "
        f"real recorder in {res.wall_s:.0f} s; `datas check` "
        f"{'ok' if res.check_ok else 'BROKEN'}.",
        "",
        "| device | topic | expected | recorded | missing |",
        "|---|---|---:|---:|---:|",
    ]
    for d in res.devices:
        lines.append(f"| {d.device} | `{d.topic}` | {d.expected} | {d.recorded} | {d.missing} |")
    for t in res.tension:
        lines.append(f"| {t.device} | `{t.topic}` | {t.expected} | {t.recorded} | {t.missing} |")
    for w in res.wind:
        err = (
            ""
            if w.speed_error_mps is None
            else f" (speed within {w.speed_error_mps:.3f} m/s, direction within "
            f"{w.direction_error_deg:.2f} deg of the truth)"
        )
        lines.append(f"- tower {w.height_m:g} m: {w.speeds} speeds, {w.directions} directions{err}")
    ctx.sections.append("\n".join(lines))
    lost = sum(d.missing for d in res.devices) + sum(t.missing for t in res.tension)
    ctx.console.print(
        f"[bold]replay[/]: {sum(d.recorded for d in res.devices)} positions, "
        f"{sum(t.recorded for t in res.tension)} tensions, "
        f"{sum(w.speeds for w in res.wind)} wind speeds; {lost} lost; check "
        + ("[green]ok[/]" if res.check_ok else "[red]broken[/]")
    )


def _step_check(ctx: DemoContext) -> None:
    report = check_flight(ctx.flight_path)
    (ctx.out_dir / "check.json").write_text(json.dumps(report.to_json(), indent=2) + "\n")
    lines = [
        "## 1. The flight file",
        "",
        f"`datas check {ctx.flight_path.name}`: {len(report.topics)} topics, "
        f"{sum(t.count for t in report.topics)} messages, contract "
        f"{'ok' if report.ok else 'BROKEN'}.",
        "",
        "| topic | schema | count | rate (Hz) |",
        "|---|---|---:|---:|",
    ]
    for t in report.topics:
        rate = "-" if t.rate_hz is None else f"{t.rate_hz:.3g}"
        lines.append(f"| `{t.topic}` | {t.schema} | {t.count} | {rate} |")
    for v in report.violations:
        lines.append(f"- violation: {v}")
    ctx.sections.append("\n".join(lines))
    ctx.console.print(
        f"[bold]check[/]: {len(report.topics)} topics, "
        f"{sum(t.count for t in report.topics)} messages, contract "
        + ("[green]ok[/]" if report.ok else "[red]broken[/]")
    )
    if not report.ok:
        raise FlightFormatError(f"{ctx.flight_path}: the demo flight breaks the contract")


def _step_read(ctx: DemoContext) -> None:
    flight = read_flight(ctx.flight_path)
    info = flight.flight_info
    events = flight.topics.get("/events")
    lines = ["## 2. What it holds", ""]
    if info is not None:
        lines.append(f"Flight `{info.name}` of {info.date} ({info.source}): {info.notes}")
        lines.append("")
    if events is not None:
        lines += ["| GPST | event | value |", "|---|---|---|"]
        for t, row in events.iterrows():
            value = "" if row["value"] != row["value"] else row["value"]  # NaN -> blank
            lines.append(f"| {t} | {row['kind']} {row['text']} | {value} |")
    ctx.sections.append("\n".join(lines))
    lengths = [] if events is None else events.loc[events["kind"] == "tether_length", "value"]
    ctx.console.print(
        f"[bold]read[/]: {len(flight.topics)} DataFrames; segments at "
        + ", ".join(f"{v:g} m" for v in lengths)
    )


def _step_analyze(ctx: DemoContext) -> None:
    from datas.postproc import analyze
    from datas.postproc.report import write_report

    a = analyze(ctx.flight_path)
    files = write_report(a, ctx.out_dir / "analysis")
    lines = ["## 3. Analysis (paper, Section III)", ""]
    if a.wind is not None:
        m = a.wind.shear_exponent
        lines.append(
            f"Wind: U10 {a.wind.u10_mps:.2f} m/s, sigma {a.wind.sigma_u10_mps:.2f} m/s, "
            f"intensity {a.wind.intensity:.2f}, from {a.wind.direction_deg or float('nan'):.1f} deg"
            + ("" if m is None else f", shear exponent m = {m:.3f}")
            + "."
        )
        lines.append("")
    lines += [
        "| L (m) | alpha (rad) | C_D eq. 3 | C_D corrected | A* | sigma_y (m) |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for seg in a.segments:
        cd = "-" if seg.cd is None else f"{seg.cd:.3f}"
        cdc = "-" if seg.cd_corrected is None else f"{seg.cd_corrected:.3f}"
        lines.append(
            f"| {seg.tether_length_m:g} | {seg.tether_angle_rad:.3f} | {cd} | {cdc} | "
            f"{seg.a_star:.2f} | {seg.sigma_y_m:.2f} |"
        )
    lines += [
        "",
        f"Full report: [{files['html'].relative_to(ctx.out_dir)}]"
        f"({files['html'].relative_to(ctx.out_dir)})",
    ]
    ctx.sections.append("\n".join(lines))
    ctx.console.print(
        f"[bold]analyze[/]: mean C_D {a.cd_mean:.3f} (eq. 3), "
        f"{a.cd_corrected_mean:.3f} corrected; report {files['html']}"
        if a.cd_mean is not None
        else f"[bold]analyze[/]: report {files['html']}"
    )


def _step_validate(ctx: DemoContext) -> None:
    from datas.diagnose.run import validate_flight

    rows, info = validate_flight(ctx.flight_path, seeds=3 if ctx.quick else 6, workers=2)
    off = [r for r in rows if r.z is not None and abs(r.z) > 3]
    lines = [
        "## 4. Validation against the baseline simulation",
        "",
        f"The baseline model configured from the recording ({info['conditions']}), "
        f"{info['seeds']} simulated flights: {len(off)} of {len(rows)} statistics lie "
        "beyond |z| = 3.",
        "",
        "| L (m) | statistic | recorded | ensemble | spread | z |",
        "|---:|---|---:|---:|---:|---:|",
    ]
    for r in sorted(off, key=lambda r: -abs(r.z or 0))[:12]:
        lines.append(
            f"| {r.segment_m:g} | {r.statistic} | {r.recorded:.3g} | {r.mean:.3g} | "
            f"{r.sd:.2g} | {r.z:+.1f} |"
        )
    ctx.sections.append("\n".join(lines))
    worst = ", ".join(
        f"{r.statistic} at {r.segment_m:g} m (z {r.z:+.1f})"
        for r in sorted(off, key=lambda r: -abs(r.z or 0))[:3]
    )
    ctx.console.print(
        f"[bold]validate[/]: {len(off)}/{len(rows)} statistics beyond |z| = 3"
        + (f": {worst}" if worst else "")
    )


def _step_diagnose(ctx: DemoContext) -> None:
    from datas.diagnose.report import result_json, write_diagnosis_report
    from datas.diagnose.run import DiagnoseOptions, diagnose_flight

    def progress(msg: str, frac: float) -> None:
        if not msg.endswith("simulated flights)"):  # a line per phase, not one per member
            ctx.console.print(f"  diagnose {100 * frac:3.0f}%: {msg}", highlight=False)

    res, info = diagnose_flight(
        ctx.flight_path, DiagnoseOptions(seeds=8, signature_seeds=4, quick=ctx.quick), progress
    )
    files = write_diagnosis_report(res, ctx.out_dir / "diagnosis", info)
    doc = result_json(res, info)
    lines = [
        "## 5. Diagnosis",
        "",
        f"**{res.verdict}** ({res.simulations} simulated flights, {info['wall_time_s']:.0f} s).",
        "",
        doc["explanation"],
        "",
        f"Full report: [{files['html'].relative_to(ctx.out_dir)}]"
        f"({files['html'].relative_to(ctx.out_dir)})",
    ]
    ctx.sections.append("\n".join(lines))
    chosen = ", ".join(f"{c['effect']} {c['params']}" for c in doc["chosen"]) or "nothing"
    ctx.console.print(
        f"[bold]diagnose[/]: {res.verdict}; chosen: {chosen}; loss "
        f"{res.fit['before']:.0f} -> {res.fit['after']:.0f}"
    )


STEPS = (_step_replay, _step_check, _step_read, _step_analyze, _step_validate, _step_diagnose)


def run_demo(
    out_dir: Path = Path("out/demo"), fixture: Path | None = None, quick: bool = False
) -> int:
    """Run every demo step on the bundled fixture (or ``fixture``) and write the report."""
    console = Console(highlight=False)
    path = fixture if fixture is not None else bundled_fixture()
    out_dir.mkdir(parents=True, exist_ok=True)
    ctx = DemoContext(flight_path=path, out_dir=out_dir, console=console, quick=quick)
    console.print(f"datas demo on [bold]{path}[/] -> {out_dir}/")
    for step in STEPS:
        step(ctx)
    report = out_dir / "report.md"
    report.write_text(f"# datas demo: {path.name}\n\n" + "\n\n".join(ctx.sections) + "\n")
    console.print(f"report: {report}")
    return 0
