"""The analysis report: ``report.html`` (self-contained), ``report.md``, ``analysis.json``, PNGs.

Plots follow the paper's figures: the fitted wind (Fig. 6), the drag coefficient
against Reynolds number with the fixed-sphere references (Fig. 8), the oscillation in
the wind frame (Fig. 9), A* against reduced velocity (Fig. 10), and spectra (Fig. 13).
The HTML embeds its images as data URIs and loads nothing from anywhere.
"""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from datas.postproc.analysis import FlightAnalysis  # noqa: E402
from datas.postproc.wind import power_law  # noqa: E402

__all__ = ["write_report", "write_multi_report", "PAPER_REFERENCES", "html_page", "img_figure"]

#: Reference values drawn on the plots (paper-data.toml).
PAPER_REFERENCES = {
    "cd_mean": 0.56,
    "fixed_sphere_cd_subcritical": 0.40,  # Re < 2e5
    "fixed_sphere_cd_supercritical": 0.15,  # Re > 3.5e5
    "gw_a_star_saturation": 1.0,  # Govardhan & Williamson, U* > 13
    # Flight 9, Table 4 (experiment): A*; U* from Table 1 U10 = 4.55 m/s, m = 0.11,
    # Table 2 mean heights, eq. 5 with m_e = 27.47 kg.
    "flight9": [
        {"L": 15, "a_star": 1.80, "z": 16.34},
        {"L": 30, "a_star": 2.72, "z": 29.26},
        {"L": 45, "a_star": 3.71, "z": 40.81},
    ],
}


def _flight9_points() -> list[tuple[float, float, float]]:
    out = []
    for p in PAPER_REFERENCES["flight9"]:
        U = float(power_law(4.55, p["z"], 0.11))
        fn = np.sqrt(136.5 / (27.47 * p["L"])) / (2 * np.pi)
        out.append((U / (fn * 3.5), p["a_star"], p["L"] / 3.5))
    return out


def _fmt(x: object, nd: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        if not np.isfinite(x):
            return "-"
        if abs(x) >= 1e4:
            return f"{x:.3g}"
        return f"{x:.{nd}f}"
    return str(x)


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# -- plots --------------------------------------------------------------------------------


def plot_wind(a: FlightAnalysis, path: Path) -> Path | None:
    """Fig. 6: U10(t), its polynomial fit, and the power law at each segment's height."""
    ref = next(
        (s for s in a.wind_series if a.wind and s.height_m == a.wind.reference_height_m), None
    )
    if ref is None or a.u10_polynomial is None:
        return None
    fig, ax = plt.subplots(figsize=(8, 3.6))
    t0 = ref.t_speed_s[0]
    ax.plot(ref.t_speed_s - t0, ref.speed_mps, lw=0.4, color="0.6", label=f"{ref.height_m:g} m")
    tt = np.linspace(ref.t_speed_s[0], ref.t_speed_s[-1], 500)
    ax.plot(tt - t0, a.u10_polynomial(tt), lw=2, color="k", label="U10, 10th-order fit")
    m = a.wind.shear_exponent if a.wind.shear_exponent is not None else 0.11
    for s in a.segments:
        sel = (tt >= s.start_gpst_s) & (tt < s.start_gpst_s + s.duration_s)
        ax.plot(
            tt[sel] - t0,
            power_law(1.0, s.z_m, m) * a.u10_polynomial(tt[sel]),
            lw=2,
            label=f"U at {s.z_m:.1f} m (L = {s.tether_length_m:g} m)",
        )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("wind speed (m/s)")
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title("Fitted wind speed (cf. paper Fig. 6)")
    return _save(fig, path)


def plot_oscillations(a: FlightAnalysis, path: Path) -> Path | None:
    """Fig. 9: streamwise and transverse positions in each segment's wind frame."""
    if not a.segments:
        return None
    fig, axes = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True)
    t0 = a.segments[0].start_gpst_s
    for s in a.segments:
        if s.series is None:
            continue
        t = s.series["t_s"] - t0
        axes[0].plot(t, s.series["x_m"], lw=0.6)
        axes[1].plot(t, s.series["y_m"], lw=0.6, label=f"L = {s.tether_length_m:g} m")
    axes[0].set_ylabel("streamwise x (m)")
    axes[1].set_ylabel("transverse y (m)")
    axes[1].set_xlabel("time (s)")
    axes[1].legend(fontsize=7)
    axes[0].set_title("Oscillation in the wind frame (cf. paper Fig. 9)")
    return _save(fig, path)


def plot_spectra(a: FlightAnalysis, path: Path) -> Path | None:
    """Spectra of y and of tension per segment, with f_n and the peaks found."""
    segs = [s for s in a.segments if s.spectrum_y is not None]
    if not segs:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for s in segs:
        (line,) = axes[0].loglog(
            s.spectrum_y.f[1:], s.spectrum_y.Pxx[1:], lw=0.9, label=f"L = {s.tether_length_m:g} m"
        )
        axes[0].axvline(s.fn_hz, color=line.get_color(), ls="--", lw=0.7)
        if s.spectrum_tension is not None:
            axes[1].loglog(
                s.spectrum_tension.f[1:], s.spectrum_tension.Pxx[1:], lw=0.9, color=line.get_color()
            )
            if s.axial_peak_hz:
                axes[1].axvline(s.axial_peak_hz, color=line.get_color(), ls=":", lw=0.7)
    axes[0].set_title("transverse y (dashed: f_n, eq. 5)")
    axes[0].set_xlabel("f (Hz)")
    axes[0].set_ylabel("PSD (m^2/Hz)")
    axes[0].legend(fontsize=7)
    axes[1].set_title("tension (dotted: axial peak)")
    axes[1].set_xlabel("f (Hz)")
    axes[1].set_ylabel("PSD (N^2/Hz)")
    return _save(fig, path)


def plot_wind_spectra(a: FlightAnalysis, path: Path) -> Path | None:
    """Fig. 13: along-wind spectra at each height against the baseline's von Karman model."""
    if not a.wind_spectra:
        return None
    fig, ax = plt.subplots(figsize=(6, 3.8))
    for h, (spec, model) in sorted(a.wind_spectra.items()):
        (line,) = ax.loglog(spec.f[1:], spec.Pxx[1:], lw=0.8, label=f"{h:g} m measured")
        ax.loglog(
            spec.f[1:],
            model[1:],
            lw=1.5,
            ls="--",
            color=line.get_color(),
            label=f"{h:g} m von Karman",
        )
    ax.set_xlabel("f (Hz)")
    ax.set_ylabel("S_u (m^2/s^2/Hz)")
    ax.legend(fontsize=7)
    ax.set_title("Wind spectra (cf. paper Fig. 13)")
    return _save(fig, path)


def plot_cd(analyses: Sequence[FlightAnalysis], path: Path) -> Path | None:
    """Fig. 8: C_D against Reynolds number with the fixed-sphere references."""
    pts = [
        (s.reynolds, s.cd, s.cd_corrected, a.flight)
        for a in analyses
        for s in a.segments
        if s.cd is not None
    ]
    if not pts:
        return None
    fig, ax = plt.subplots(figsize=(6, 3.8))
    re = np.array([p[0] for p in pts])
    ax.semilogx(re, [p[1] for p in pts], "o", label="eq. 3 (paper's method)")
    ax.semilogx(re, [p[2] for p in pts], "s", mfc="none", label="corrected")
    lo, hi = min(1e5, re.min() / 2), max(3e6, re.max() * 2)
    ax.hlines(
        PAPER_REFERENCES["fixed_sphere_cd_subcritical"],
        lo,
        2e5,
        colors="0.4",
        label="fixed sphere, subcritical",
    )
    ax.hlines(
        PAPER_REFERENCES["fixed_sphere_cd_supercritical"],
        3.5e5,
        hi,
        colors="0.4",
        linestyles="--",
        label="fixed sphere, supercritical",
    )
    ax.axhline(PAPER_REFERENCES["cd_mean"], color="r", lw=0.8, label="paper mean 0.56")
    ax.set_xlabel("Reynolds number")
    ax.set_ylabel("C_D")
    ax.set_ylim(0, max(1.0, max(p[1] for p in pts) * 1.2))
    ax.legend(fontsize=7)
    ax.set_title("Drag coefficient (cf. paper Fig. 8)")
    return _save(fig, path)


def plot_a_star(analyses: Sequence[FlightAnalysis], path: Path) -> Path | None:
    """Fig. 10: A* against reduced velocity, by L/D, with the paper's Flight 9 points."""
    fig, ax = plt.subplots(figsize=(6, 3.8))
    any_pt = False
    for a in analyses:
        for s in a.segments:
            if s.reduced_velocity is None:
                continue
            any_pt = True
            ax.plot(
                s.reduced_velocity,
                s.a_star,
                "o",
                label=f"{a.flight}: L/D = {s.tether_length_m / 3.5:.2f}",
            )
    if not any_pt:
        plt.close(fig)
        return None
    for u, astar, ld in _flight9_points():
        ax.plot(u, astar, "k^", mfc="none")
        ax.annotate(f"paper F9 L/D={ld:.1f}", (u, astar), fontsize=6)
    ax.axhline(
        PAPER_REFERENCES["gw_a_star_saturation"],
        color="0.5",
        ls="--",
        label="Govardhan & Williamson saturation",
    )
    ax.set_xlabel("reduced velocity U / (f_n D)")
    ax.set_ylabel("A*")
    ax.legend(fontsize=6)
    ax.set_title("Normalised amplitude (cf. paper Fig. 10)")
    return _save(fig, path)


# -- tables -------------------------------------------------------------------------------

_SEG_COLUMNS = [
    ("tether_length_m", "L (m)"),
    ("duration_s", "duration (s)"),
    ("x_m", "x (m)"),
    ("sigma_x_m", "σx (m)"),
    ("y_m", "y (m)"),
    ("sigma_y_m", "σy (m)"),
    ("z_m", "z (m)"),
    ("sigma_z_m", "σz (m)"),
    ("tether_angle_rad", "α (rad)"),
    ("wind_at_aerostat_mps", "U (m/s)"),
    ("drag_force_n", "F_D (N)"),
    ("cd", "C_D eq. 3"),
    ("cd_corrected", "C_D corrected"),
    ("reynolds", "Re"),
    ("a_star", "A*"),
    ("fn_hz", "f_n (Hz)"),
    ("reduced_velocity", "U*"),
    ("transverse_peak_hz", "y peak (Hz)"),
    ("tension_mean_n", "T (N)"),
    ("tension_sigma_n", "σT (N)"),
    ("axial_peak_hz", "T peak (Hz)"),
]


def _segment_rows(a: FlightAnalysis) -> tuple[list[str], list[list[str]]]:
    head = [h for _, h in _SEG_COLUMNS]
    rows = []
    for s in a.segments:
        d = s.to_json()
        rows.append([_fmt(d.get(k), 0 if k in ("reynolds",) else 3) for k, _ in _SEG_COLUMNS])
    return head, rows


def _wind_rows(analyses: Sequence[FlightAnalysis]) -> tuple[list[str], list[list[str]]]:
    head = [
        "flight",
        "date",
        "U10 (m/s)",
        "σU (m/s)",
        "σU/U10",
        "θw (deg)",
        "σθ (deg)",
        "m",
        "mean C_D",
        "mean C_D corrected",
    ]
    rows = []
    for a in analyses:
        w = a.wind
        rows.append(
            [
                a.flight,
                a.date or "-",
                _fmt(w.u10_mps if w else None, 2),
                _fmt(w.sigma_u10_mps if w else None, 2),
                _fmt(w.intensity if w else None, 2),
                _fmt(w.direction_deg if w else None, 1),
                _fmt(w.sigma_direction_deg if w else None, 1),
                _fmt(w.shear_exponent if w else None, 3),
                _fmt(a.cd_mean),
                _fmt(a.cd_corrected_mean),
            ]
        )
    return head, rows


def md_table(head: list[str], rows: list[list[str]]) -> str:
    """A Markdown table: ``head`` and ``rows`` as they are, unaligned."""
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def html_table(head: list[str], rows: list[list[str]], caption: str) -> str:
    """An HTML table with its caption, every cell escaped."""
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows
    )
    return (
        f"<table><caption>{html.escape(caption)}</caption><thead><tr>{th}</tr></thead>"
        f"<tbody>{body}</tbody></table>"
    )


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:2em;
max-width:1200px;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.85em}
caption{text-align:left;font-weight:bold;padding:0.3em 0}
th,td{border:1px solid #ccc;padding:0.25em 0.5em;text-align:right}
th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}
figure{display:inline-block;margin:0.5em}img{max-width:100%;border:1px solid #eee}
.note{color:#555;font-size:0.9em}
"""


def html_page(title: str, parts: list[str]) -> str:
    """A self-contained HTML page (inline style, nothing fetched) around ``parts``."""
    return (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"
        + "\n".join(parts)
        + "</body></html>\n"
    )


def img_figure(path: Path, caption: str) -> str:
    """A PNG as an inline ``<figure>`` (a data URI), with its caption."""
    data = base64.b64encode(path.read_bytes()).decode()
    return (
        f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )


def write_report(a: FlightAnalysis, out_dir: Path) -> dict[str, Path]:
    """Write the report folder of one flight; returns the files written by kind."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    js = out_dir / "analysis.json"
    js.write_text(json.dumps(a.to_json(), indent=2) + "\n")
    files["json"] = js
    plots = [
        ("wind", plot_wind(a, out_dir / "wind.png"), "Fitted wind speed (Fig. 6)"),
        ("oscillation", plot_oscillations(a, out_dir / "oscillation.png"), "Oscillation (Fig. 9)"),
        ("cd", plot_cd([a], out_dir / "cd_reynolds.png"), "C_D against Re (Fig. 8)"),
        ("a_star", plot_a_star([a], out_dir / "a_star.png"), "A* against U* (Fig. 10)"),
        ("spectra", plot_spectra(a, out_dir / "spectra.png"), "Spectra of y and tension"),
        (
            "wind_spectra",
            plot_wind_spectra(a, out_dir / "wind_spectra.png"),
            "Wind spectra (Fig. 13)",
        ),
    ]
    wh, wr = _wind_rows([a])
    sh, sr = _segment_rows(a)
    notes = list(a.skipped) + [
        f"L = {s.tether_length_m:g} m: {n}" for s in a.segments for n in s.skipped
    ]
    corr = next((s.cd_corrections for s in a.segments if s.cd_corrections), None)
    md = [
        f"# Analysis of {a.flight}",
        "",
        f"Flight file `{a.path}` ({a.source or 'unknown source'}, {a.date or 'no date'}); "
        f"positions from `{a.position_source}`.",
        "",
        "## Wind (cf. Table 1)",
        "",
        md_table(wh, wr),
        "",
        "## Segments (cf. Tables 2 and 4)",
        "",
        md_table(sh, sr),
        "",
    ]
    if corr:
        md += [f"C_D eq. 3 is the paper's method; the corrected C_D: {corr}.", ""]
    if notes:
        md += ["## What was skipped", ""] + [f"- {n}" for n in notes] + [""]
    md += ["## Plots", ""]
    parts = [
        f"<h1>Analysis of {html.escape(a.flight)}</h1>",
        f'<p class="note">Flight file <code>{html.escape(str(a.path))}</code> '
        f"({html.escape(a.source or 'unknown source')}, {html.escape(a.date or 'no date')});"
        f" positions from <code>{html.escape(a.position_source)}</code>.</p>",
        html_table(wh, wr, "Wind (cf. Table 1)"),
        html_table(sh, sr, "Segments (cf. Tables 2 and 4)"),
    ]
    if corr:
        parts.append(
            f'<p class="note">C_D eq. 3 is the paper\'s method; the corrected C_D: '
            f"{html.escape(corr)}.</p>"
        )
    if notes:
        parts.append(
            "<h2>What was skipped</h2><ul>"
            + "".join(f"<li>{html.escape(n)}</li>" for n in notes)
            + "</ul>"
        )
    parts.append("<h2>Plots</h2>")
    for kind, p, caption in plots:
        if p is None:
            continue
        files[kind] = p
        md.append(f"![{caption}]({p.name})")
        parts.append(img_figure(p, caption))
    mdp = out_dir / "report.md"
    mdp.write_text("\n".join(md) + "\n")
    files["md"] = mdp
    hp = out_dir / "report.html"
    hp.write_text(html_page(f"Analysis of {a.flight}", parts))
    files["html"] = hp
    return files


def write_multi_report(analyses: Sequence[FlightAnalysis], out_dir: Path) -> dict[str, Path]:
    """The across-flight report: Table 1, Figs. 8 and 10 over all flights, the mean C_D."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    cds = [s.cd for a in analyses for s in a.segments if s.cd is not None]
    summary = {
        "flights": [a.to_json() for a in analyses],
        "cd_mean_all": float(np.mean(cds)) if cds else None,
    }
    js = out_dir / "analysis.json"
    js.write_text(json.dumps(summary, indent=2) + "\n")
    files["json"] = js
    p8 = plot_cd(analyses, out_dir / "cd_reynolds.png")
    p10 = plot_a_star(analyses, out_dir / "a_star.png")
    wh, wr = _wind_rows(analyses)
    mean_txt = "-" if summary["cd_mean_all"] is None else f"{summary['cd_mean_all']:.3f}"
    md = ["# Across flights", "", md_table(wh, wr), "", f"Mean C_D of all flights: {mean_txt}", ""]
    parts = [
        "<h1>Across flights</h1>",
        html_table(wh, wr, "Wind and drag by flight (cf. Table 1)"),
        f"<p>Mean C_D of all flights (eq. 3): {mean_txt}</p>",
    ]
    for p, cap in ((p8, "C_D against Re (Fig. 8)"), (p10, "A* against U* (Fig. 10)")):
        if p is not None:
            md.append(f"![{cap}]({p.name})")
            parts.append(img_figure(p, cap))
            files[p.stem] = p
    (out_dir / "report.md").write_text("\n".join(md) + "\n")
    (out_dir / "report.html").write_text(html_page("Across flights", parts))
    files["md"], files["html"] = out_dir / "report.md", out_dir / "report.html"
    return files
