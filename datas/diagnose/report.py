"""The diagnosis report: the JSON of the stable interface, the words, and the plots.

``diagnosis.json`` has the keys the diagnosis issue fixes: ``verdict``, ``mismatches``,
``candidates``, ``chosen``, ``fit``, ``explanation``. ``report.md`` / ``report.html`` say in
words what differs, what the model leaves out and why, the fitted values with their
uncertainty and how much better the fit is, with the mismatch map before and after and
the spectra of recording, baseline and fitted model.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from datas.diagnose.effects import EFFECTS  # noqa: E402
from datas.diagnose.engine import DiagnosisResult, _parse_key  # noqa: E402
from datas.postproc.report import html_page, html_table, img_figure, md_table  # noqa: E402

__all__ = ["result_json", "explanation", "write_diagnosis_report", "plot_mismatch_map"]

_STAT_WORDS = {
    "log_power": "power",
    "log_sigma": "standard deviation",
    "mean_m": "mean",
    "mean_n": "mean",
    "mean_angle_rad": "mean tether angle",
    "coherence_z": "coherence",
    "coherency_im": "quadrature coherency (its lag)",
    "l_kurtosis": "L-kurtosis",
    "offset_t2_cbrt": "mean direction's offset from the flight's (cube root of mean t^2)",
}


def _describe(m: Mapping[str, Any]) -> str:
    ch = m["channel"].replace("~", " against ")
    stat = _STAT_WORDS.get(m["statistic"], m["statistic"])
    band = m.get("band_hz")
    where = f" in {band[0]:g}-{band[1]:g} Hz" if band else ""
    return f"{ch} {stat}{where} at {m['segment_m']:g} m"


def result_json(res: DiagnosisResult, context: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The stable JSON of a diagnosis."""
    doc: dict[str, Any] = {
        "verdict": res.verdict,
        "mismatches": [
            {
                "segment_m": m.segment_m,
                "channel": m.channel,
                "statistic": m.statistic,
                "band_hz": list(m.band_hz) if m.band_hz else None,
                "recorded": m.recorded,
                "simulated": m.simulated,
                "z": m.z,
            }
            for m in res.mismatches
        ],
        "candidates": [
            {"effect": c.effect, "score": c.score, "params": c.params} for c in res.candidates
        ],
        "chosen": [
            {
                "effect": c.effect,
                "params": c.params,
                "uncertainty": c.uncertainty,
                "held": {
                    k: {"range": list(v["range"]), "primary": list(v["primary"])}
                    for k, v in c.held.items()
                },
            }
            for c in res.chosen
        ],
        # fitted, but stopped at the end of the plausible range: no estimate, not chosen
        "at_range_end": [{"effect": e, "params": p} for e, p in res.at_range_end.items()],
        "fit": {
            **res.fit,
            "stopped_at_range_end": res.stopped_at_range_end,
            # a further effect not chosen because a held secondary, freed, explains as much
            "held_explains": res.held_explains,
        },
        "explanation": explanation(res),
        "detection": {
            "loss": res.loss,
            "threshold": res.threshold,
            "null_losses": res.null_losses,
            "statistics": len(res.z),
            "found_by_direction": res.found_by_direction,
            "found_by_exact": res.found_by_exact,
            # per effect, the p-value of an exact test of the recording alone
            "exact": dict(res.exact),
            "tests": {k: _finite_or_null(t) for k, t in res.tests.items()},
            # per effect, the directional test against its own null (see the engine)
            # (null where an effect has no test of its own)
            "directional": {e: _finite_or_null(t) for e, t in res.directional.items()},
        },
        "confounded": [{"effects": [a, b], "signature_cosine": c} for a, b, c in res.confounded],
        # every effect fitted, round by round, and why it was or was not chosen
        "considered": [_considered(c) for c in res.considered],
        # before each further round, what the model so far leaves, by the detection's tests
        "left": res.left,
        "simulations": res.simulations,
    }
    if context:
        doc["context"] = dict(context)
    return doc


def _considered(c: Mapping[str, Any]) -> dict[str, Any]:
    """One fitted effect of :attr:`DiagnosisResult.considered`, for JSON."""
    z = c["change_z"]
    return {
        **{k: c[k] for k in ("round", "effect", "params", "loss", "bic", "bic_before")},
        "heldout_gains": [{"segment_m": h, "gain": g} for h, g in c["heldout_gains"].items()],
        "change_z": z if z is None or math.isfinite(z) else None,
        "outcome": c["outcome"],
    }


def _finite_or_null(d: Mapping[str, float]) -> dict[str, float | None]:
    """``d`` with inf and nan as None (JSON has neither)."""
    return {k: (v if math.isfinite(v) else None) for k, v in d.items()}


def _fmt_params(params: Mapping[str, float], unc: Mapping[str, float] | None = None) -> str:
    parts = []
    for k, v in params.items():
        u = (unc or {}).get(k)
        parts.append(f"{k} = {v:.3g}" + (f" ± {u:.2g}" if u is not None else ""))
    return ", ".join(parts)


def _directional(res: DiagnosisResult) -> str:
    """The sentence for a mismatch only one effect's own test found."""
    if res.found_by_exact is not None:
        p = res.exact[res.found_by_exact]
        alpha = 10.0 ** -res.tests["exact"]["threshold"]
        return (
            f"The whole loss is within the simulated flights' scatter, but the segments' "
            f"mean wind directions differ by more than the vanes' own disagreement allows "
            f"for one direction held through the flight (F test on the vanes, p = {p:.1g} "
            f"against {alpha:.1g}): {res.found_by_exact.replace('_', ' ')}."
        )
    e = res.found_by_direction
    if e is None:
        return ""
    t = res.directional[e]
    return (
        f"The whole loss is within the simulated flights' scatter, but the statistics that "
        f"{e.replace('_', ' ')} moves have moved together, beyond what the flight's own "
        f"sampling of the wind would do: their projection on its signature explains "
        f"{t['value']:.0f}, against a threshold of {t['threshold']:.0f} "
        f"({t['threshold'] / t['null_var']:.0f} times the {t['null_var']:.1f} that "
        f"simulated flights show)."
    )


def _at_range_end(res: DiagnosisResult) -> str:
    """The sentence for effects whose fit stopped at the end of their plausible range."""
    if not res.at_range_end:
        return ""
    names = " and ".join(e.replace("_", " ") for e in res.at_range_end)
    values = "; ".join(_fmt_params(p) for p in res.at_range_end.values())
    too = " too" if res.chosen else ""
    if len(res.at_range_end) == 1:
        text = (
            f"{names.capitalize()} was fitted{too}, but its fit stopped at the end of its "
            f"plausible range ({values}): the data want more of it than is physical, so the "
            "value is no estimate and stands for something no candidate gives; it is not "
            "chosen."
        )
    else:
        text = (
            f"{names.capitalize()} were fitted{too}, but their fits stopped at the ends of "
            f"their plausible ranges ({values}): the data want more of them than is "
            "physical, so the values are no estimates and stand for something no candidate "
            "gives; they are not chosen."
        )
    if res.stopped_at_range_end:
        text += (
            f" {'One of them' if len(res.at_range_end) > 1 else 'It'} explains more than "
            "any effect that could be chosen"
            + (
                f" beside the {'one' if len(res.chosen) == 1 else 'ones'} above"
                if res.chosen
                else ""
            )
            + ", and another effect would only take up what it stands for with the wrong "
            "physics, so no further effect is chosen."
        )
    return text


_WHY_NOT = {  # outcome -> why not chosen, of one effect and of several
    "held-out": (
        "it does not predict every segment left out of its fit better",
        "none of them predicts every segment left out of its fit better",
    ),
    "bic": (
        "what it explains does not pay for a parameter more",
        "what each explains does not pay for a parameter more",
    ),
    "change within its uncertainty": (
        "its change from the baseline is within two of its stated uncertainties",
        "each one's change from the baseline is within two of its stated uncertainties",
    ),
    "a held parameter explains as much": (
        "a parameter the fit holds explains as much (below)",
        "a parameter the fit holds explains as much as the best of them (below)",
    ),
}


def _further(res: DiagnosisResult) -> str:
    """Sentences on the search for a further effect: each fitted beside the chosen ones and
    not chosen (and why), and, where the search stopped, that what is left is within the
    null."""
    out = []
    by_why: dict[str, list[str]] = {}  # the further effects not chosen, by the reason
    for c in res.considered:
        if c["round"] > 1 and str(c["outcome"]) in _WHY_NOT:
            name = str(c["effect"]).replace("_", " ")
            by_why.setdefault(str(c["outcome"]), []).append(f"{name} ({_fmt_params(c['params'])})")
    for outcome, names in by_why.items():
        one = len(names) == 1
        listed = names[0] if one else ", ".join(names[:-1]) + " and " + names[-1]
        out.append(
            f"{listed[0].upper()}{listed[1:]} {'was' if one else 'were'} also fitted, beside "
            f"the chosen, but not chosen: {_WHY_NOT[outcome][0 if one else 1]}."
        )
    h = res.held_explains
    if h is not None:
        name = str(h["effect"]).replace("_", " ")
        spec = EFFECTS[str(h["effect"])]
        out.append(
            f"The {h['param']} of {name} is held at {spec.secondary[str(h['param'])]:g}; freed "
            f"over its plausible range it would be {float(h['value']):.3g} and leave a loss "
            f"of {float(h['loss']):.0f}, against {float(h['further_loss']):.0f} with "
            f"{str(h['further']).replace('_', ' ')}: a parameter more either way, so the "
            "further effect is not needed to explain what the model leaves."
        )
    last = res.left[-1] if res.left else None
    if last is not None and not last["more"]:
        loss, top, sig = last["loss"], last["top"], last["signature"]
        out.append(
            "What the model then leaves does not call for another effect: loss "
            f"{loss['value']:.0f} (threshold {loss['threshold']:.0f}), the largest few z^2 "
            f"{top['value']:.0f} ({top['threshold']:.0f}) with {last['beyond_z_flag']} "
            f"statistics beyond |z| = 4, the most one signature explains {sig['value']:.0f} "
            f"({sig['threshold']:.0f})."
        )
    return " ".join(out)


def explanation(res: DiagnosisResult) -> str:
    """The diagnosis in a scientist's words."""
    n = len(res.z)
    null_max = max(res.null_losses) if res.null_losses else float("nan")
    if res.verdict == "consistent":
        return (
            f"The recording is consistent with the baseline model: over {n} phase-free "
            f"statistics its mismatch (robust loss {res.loss:.0f}) is within what simulated "
            f"flights show against each other (up to {null_max:.0f}; threshold "
            f"{res.threshold:.0f}). No missing physics is supported by the data."
        )
    top = res.mismatches[:4]
    what = "; ".join(
        f"{_describe(vars(m) if not isinstance(m, Mapping) else m)} (z = {m.z:+.1f})" for m in top
    )
    text = [
        f"The recording differs from the baseline model: robust loss {res.loss:.0f} over {n} "
        f"statistics, against at most {null_max:.0f} between simulated flights "
        f"(threshold {res.threshold:.0f}); {len(res.mismatches)} statistics lie beyond "
        f"|z| = 4" + (f". The largest: {what}." if top else ".")
    ]
    directional = _directional(res)
    if directional:
        text.append(directional)
    ends = _at_range_end(res)
    if not res.chosen:
        if ends:
            text.append(ends)
        best = res.candidates[0] if res.candidates else None
        small = [
            c
            for c in res.considered
            if c["round"] == 1 and c["outcome"] == "change within its uncertainty"
        ]
        if small:
            one = len(small) == 1
            listed = "; ".join(
                f"{str(c['effect']).replace('_', ' ')} ({_fmt_params(c['params'])}, "
                f"{float(c['change_z']):.1f} stated uncertainties from its baseline)"
                for c in small
            )
            text.append(
                f"The {'closest fit' if one else 'closest fits'}, {listed}, "
                f"{'predicts' if one else 'predict'} the segments left out better, but "
                f"{'moves its parameter' if one else 'move their parameters'} by less than "
                "two of the stated uncertainties, which count the flight's own sampling of "
                "the wind: no candidate effect is supported. What differs is not "
                "identified: something outside the candidate list, a fault of the "
                "recording, or latitude that the baseline page leaves a simulator and that "
                "the simulated flights do not share (if another program made this one)."
            )
            return " ".join(text)
        text.append(
            "None of the candidate effects explains the mismatch in a way that carries over "
            "to a segment it was not fitted on"
            + (
                f" (the closest, {best.effect}, explains {100 * best.score:.0f} % of it)"
                if best
                else ""
            )
            + ": the model lacks something outside the candidate list, or the recording is "
            "faulty in those segments."
        )
        return " ".join(text)
    for c in res.chosen:
        spec = EFFECTS[c.effect]
        text.append(
            f"The model leaves out {c.effect.replace('_', ' ')}: {spec.physics}. Fitted "
            f"{_fmt_params(c.params, c.uncertainty)}"
            + "".join(
                f" ({k} held at {c.params[k]:.3g}: over {h['range'][0]:g}-{h['range'][1]:g} "
                f"the fit would give {spec.primary} {h['primary'][0]:.3g}-{h['primary'][1]:.3g}, "
                "which the uncertainty allows for)"
                for k, h in c.held.items()
            )
            + "."
        )
    f = res.fit
    text.append(
        f"With {'it' if len(res.chosen) == 1 else 'them'} the loss falls from "
        f"{f['before']:.0f} to {f['after']:.0f}"
        + (
            f"; on the {f['heldout_segment_m']:g} m segment, left out of the fit, from "
            f"{f['heldout_before']:.0f} to {f['heldout_after']:.0f}"
            if f.get("heldout_segment_m") is not None
            else ""
        )
        + "."
    )
    further = _further(res)
    if further:
        text.append(further)
    if ends:
        text.append(ends)
    for a, b, cos in res.confounded:
        if any(c.effect in (a, b) for c in res.chosen):
            text.append(
                f"{a} and {b} leave similar signatures (cosine {cos:+.2f}): the data separate "
                "them less well than the other candidates."
            )
    return " ".join(text)


def plot_mismatch_map(z: Mapping[str, float], path: Path, title: str) -> Path:
    """Heat map of z-scores: rows = channel and statistic, columns = segment and band."""
    rows: dict[str, dict[str, float]] = {}
    cols: list[str] = []
    for key, val in z.items():
        seg, ch, stat, band = _parse_key(key)
        r = f"{ch} {_STAT_WORDS.get(stat, stat)}"
        c = f"{seg:g} m" + (f" {band[0]:g}-{band[1]:g}" if band else "")
        rows.setdefault(r, {})[c] = val
        if c not in cols:
            cols.append(c)
    cols.sort(key=lambda c: (float(c.split(" m")[0]), c))
    names = sorted(rows)
    grid = np.full((len(names), len(cols)), np.nan)
    for i, r in enumerate(names):
        for j, c in enumerate(cols):
            grid[i, j] = rows[r].get(c, np.nan)
    fig, ax = plt.subplots(figsize=(max(6, 0.28 * len(cols) + 3), max(3, 0.3 * len(names) + 1.5)))
    im = ax.imshow(np.clip(grid, -8, 8), cmap="RdBu_r", vmin=-8, vmax=8, aspect="auto")
    ax.set_yticks(range(len(names)), names, fontsize=6)
    ax.set_xticks(range(len(cols)), cols, fontsize=5, rotation=90)
    fig.colorbar(im, ax=ax, label="z (recording - ensemble) / spread")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _tables(
    res: DiagnosisResult, doc: Mapping[str, Any]
) -> list[tuple[str, list[str], list[list[str]]]]:
    """The report's tables as (caption, head, rows): where the recording differs, the
    candidates ranked, and every effect fitted with why it was or was not chosen."""
    out = []
    if res.mismatches:
        rows = []
        for m in doc["mismatches"][:30]:
            band = "-" if m["band_hz"] is None else f"{m['band_hz'][0]:g}-{m['band_hz'][1]:g}"
            rows.append(
                [
                    f"{m['segment_m']:g} m",
                    m["channel"],
                    m["statistic"],
                    band,
                    f"{m['recorded']:.4g}",
                    f"{m['simulated']:.4g}",
                    f"{m['z']:+.1f}",
                ]
            )
        head = ["segment", "channel", "statistic", "band (Hz)", "recorded", "baseline", "z"]
        out.append(("Where the recording differs", head, rows))
    if res.candidates:
        rows = [[c.effect, f"{c.score:.2f}", _fmt_params(c.params)] for c in res.candidates]
        out.append(("Candidate effects, ranked", ["effect", "score", "linear estimate"], rows))
    if res.considered:
        rows = []
        for c in res.considered:
            folds = ", ".join(f"{h:g} m {100 * g:+.0f} %" for h, g in c["heldout_gains"].items())
            rows.append(
                [
                    str(c["round"]),
                    str(c["effect"]),
                    _fmt_params(c["params"]),
                    f"{c['loss']:.0f}",
                    folds,
                    f"{c['bic']:.0f} ({c['bic_before']:.0f})",
                    str(c["outcome"]),
                ]
            )
        head = ["round", "effect", "fitted", "loss", "held-out gain by segment", "BIC (before)"]
        out.append(("Effects fitted, and why each was or was not chosen", [*head, "outcome"], rows))
    return out


def write_diagnosis_report(
    res: DiagnosisResult,
    out_dir: Path,
    context: Mapping[str, Any] | None = None,
    extra_plots: list[tuple[Path, str]] | None = None,
) -> dict[str, Path]:
    """Write ``diagnosis.json``, ``report.md``, ``report.html`` and the maps into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    doc = result_json(res, context)
    files: dict[str, Path] = {}
    js = out_dir / "diagnosis.json"
    js.write_text(json.dumps(doc, indent=2, default=float) + "\n")
    files["json"] = js
    plots = [
        (
            plot_mismatch_map(
                res.z, out_dir / "mismatch_before.png", "mismatch against the baseline"
            ),
            "Mismatch map, baseline",
        )
    ]
    if res.chosen:
        plots.append(
            (
                plot_mismatch_map(
                    res.z_after, out_dir / "mismatch_after.png", "mismatch against the fitted model"
                ),
                "Mismatch map, fitted model",
            )
        )
    plots += extra_plots or []
    tables = _tables(res, doc)
    md = ["# Diagnosis", "", f"**Verdict: {res.verdict}.**", "", doc["explanation"], ""]
    for caption, head, rows in tables:
        md += [f"## {caption}", "", md_table(head, rows), ""]
    md += ["## Plots", ""] + [f"![{cap}]({p.name})" for p, cap in plots]
    (out_dir / "report.md").write_text("\n".join(md) + "\n")
    files["md"] = out_dir / "report.md"
    body = [
        f"<h1>Diagnosis: {html.escape(res.verdict)}</h1>",
        f"<p>{html.escape(doc['explanation'])}</p>",
    ]
    body += [html_table(head, rows, caption) for caption, head, rows in tables]
    body += [img_figure(p, cap) for p, cap in plots]
    (out_dir / "report.html").write_text(html_page(f"Diagnosis: {res.verdict}", body))
    files["html"] = out_dir / "report.html"
    for p, _ in plots:
        files[p.stem] = p
    return files
