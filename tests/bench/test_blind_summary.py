"""The blind harness's scoring, on records whose score is known."""

from __future__ import annotations

from bench.blind import _summary


def _rec(case, truth, chosen, unc=None, held=(100.0, 40.0)):
    return {
        "case": case,
        "truth": truth,
        "verdict": "mismatch" if chosen else "consistent",
        "chosen": chosen,
        "uncertainty": unc or {},
        "fit": {"heldout_before": held[0], "heldout_after": held[1]},
        "seconds": 1.0,
        "top": [],
    }


def test_the_summary_scores_names_parameters_coverage_and_false_alarms(capsys):
    records = [
        # C_D 0.75 (change 0.19) fitted 0.70: 26 % of the change, within 2 x 0.03
        _rec(
            0,
            {"drag_coefficient": {"C_D": 0.75}},
            {"drag_coefficient": {"C_D": 0.70}},
            {"drag_coefficient": {"C_D": 0.03}},
        ),
        # gain 2.0 (change 1.0) fitted 2.1: 10 %, but 0.1 > 2 x 0.02
        _rec(
            1,
            {"lateral_forcing": {"gain": 2.0}},
            {"lateral_forcing": {"gain": 2.1}},
            {"lateral_forcing": {"gain": 0.02}},
        ),
        _rec(2, {"added_mass": {"C_a": 1.0}}, {}),  # missed
        _rec(3, {}, {}),  # none, consistent
        _rec(4, {}, {"vertical_gusts": {"sigma_w": 0.5}}),  # a false alarm
    ]
    _summary(records, 60.0)
    out = capsys.readouterr().out
    assert "effects named correctly: 2/3 = 67 %" in out
    assert "parameters within 25 %: 1/2" in out
    assert "drag_coefficient:C_D 26 %" in out and "lateral_forcing:gain 10 %" in out
    assert "truth within 2 stated uncertainties of the fit: 1/2" in out
    assert "false alarms on none: 1/2" in out
    assert "added_mass                 -> none" in out
