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


def test_flights_written_apart_are_diagnosed_only_as_written(tmp_path, capsys):
    """--flights-only writes a case's flight and a note of what wrote it; --reuse-flights
    refuses a flight that another secret or segment length wrote, naming the file."""
    from bench.blind import main

    out = tmp_path / "blind"
    argv = ["--cases", "1", "--minutes", "0.1", "--out", str(out)]
    assert main(argv + ["--flights-only"]) == 0
    assert (out / "case00.mcap").stat().st_size > 0
    made = (out / "case00.made.json").read_text()
    assert '"minutes": 0.1' in made and '"generator": "datas"' in made
    capsys.readouterr()
    assert main(["--cases", "1", "--minutes", "0.2", "--out", str(out), "--reuse-flights"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "case00.mcap" in err and "'minutes': 0.2" in err
    (out / "case00.mcap").unlink()
    assert main(argv + ["--reuse-flights"]) == 2
    assert "no flight" in capsys.readouterr().err
