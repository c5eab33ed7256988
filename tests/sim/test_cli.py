"""`datas sim` (and the effect names it shares with the diagnosis)."""

from __future__ import annotations

import argparse
import math
import sys
import tomllib
from dataclasses import fields

import pytest

from datas.errors import ConfigError, DatasError
from datas.flight import check_flight, read_flight
from datas.sim.cli import (
    TABLE1,
    add_modes,
    add_sim,
    effects_from_page_params,
    flight_conditions,
    page_params_from_effects,
)
from datas.sim.config import EFFECT_IDS, EFFECT_PARAMETERS, Effects
from datas.sim.effect_names import PAGE_PARAMETERS, format_page_params, parse_effect_option
from datas.sim.validate_paper import shared_path


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run a subcommand as ``datas.cli.main`` does: one line on stderr for a DatasError."""
    parser = argparse.ArgumentParser(prog="datas")
    sub = parser.add_subparsers(dest="command", required=True)
    add_sim(sub)
    add_modes(sub)
    args = parser.parse_args(argv)
    try:
        rc = int(args.handler(args) or 0)
    except DatasError as e:
        print(f"datas: error: {e}", file=sys.stderr)
        rc = 1
    out, err = capsys.readouterr()
    return rc, out, err


def test_sim_writes_a_contract_flight_that_analyze_reads(tmp_path, capsys):
    from datas.postproc import analyze

    path = tmp_path / "one.mcap"
    rc, out, err = run_cli(
        [
            "sim",
            "--minutes",
            "1",
            "--lengths",
            "30",
            "--seed",
            "2",
            "--nodes",
            "--effect",
            "lateral_forcing:gain=1.5",
            "--hide-effects",
            "-o",
            str(path),
        ],
        capsys,
    )
    assert rc == 0, err
    assert f"wrote {path}" in out and "Flight 9" in out
    report = check_flight(path)
    assert report.ok, report.violations
    counts = {t.topic: t.count for t in report.topics}
    assert counts["/dgps/rover_enu"] >= 590 and "/sim/truth/aerostat" in counts
    notes = read_flight(path).flight_info.notes
    assert "effects: not disclosed" in notes and "lateral_forcing" not in notes
    a = analyze(path)
    assert [s.tether_length_m for s in a.segments] == [30.0]
    assert a.segments[0].duration_s == pytest.approx(60.0, abs=1.0)
    assert 0.3 < a.segments[0].tether_angle_rad < 0.9


def test_sim_default_name_and_named_effects(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc, out, err = run_cli(
        [
            "sim",
            "--minutes",
            "0.25",
            "--lengths",
            "45",
            "--effect",
            "wind_direction_meander:sigma_theta=10,tau=120",
        ],
        capsys,
    )
    assert rc == 0, err
    path = tmp_path / "sim-flight9-seed1.mcap"
    assert path.exists()
    notes = read_flight(path).flight_info.notes
    assert "wind_direction_meander:sigma_theta=10,tau=120" in notes
    assert "U_ref 4.55" in notes and "direction 76.95" in notes


@pytest.mark.parametrize(
    "effect, words",
    [
        ("gusts:sigma_w=1", ["unknown effect 'gusts'", "vertical_gusts", "position_noise"]),
        ("vertical_gusts:sigma=1", ["no parameter 'sigma'", "sigma_w, L_w"]),
        ("added_mass:C_a=x", ["needs a number"]),
        ("drag_coefficient", ["C_D"]),
    ],
)
def test_bad_effect_gives_one_line(effect, words, tmp_path, capsys):
    rc, out, err = run_cli(["sim", "--effect", effect, "-o", str(tmp_path / "x.mcap")], capsys)
    lines = err.strip().splitlines()
    assert rc == 1 and len(lines) == 1 and lines[0].startswith("datas: error: ")
    for w in words:
        assert w in lines[0]
    assert not (tmp_path / "x.mcap").exists()


def test_bad_values_give_one_line(tmp_path, capsys):
    for argv in (
        ["--flight", "12"],
        ["--lengths", "15,abc"],
        ["--minutes", "0"],
        ["--effect", "vertical_gusts:sigma_w=-1"],
    ):
        rc, _, err = run_cli(["sim", *argv, "-o", str(tmp_path / "x.mcap")], capsys)
        assert rc == 1 and len(err.strip().splitlines()) == 1, (argv, err)


def test_flight_conditions_from_table1():
    c = flight_conditions(9)
    assert (c.U_ref, c.I, c.m, c.direction_deg) == (4.55, 0.22, 0.11, 76.95)
    assert c.notes == () and c.tag == "flight9"
    c = flight_conditions(2)
    assert c.direction_deg == 0.0 and c.m == 0.11
    assert any("no wind direction" in n for n in c.notes)
    c = flight_conditions(7, wind=6.0, direction=10.0)
    assert (c.U_ref, c.I, c.direction_deg) == (6.0, 0.21, 10.0)
    c = flight_conditions(None, wind=3.0)
    assert c.tag == "custom" and c.I == 0.22
    with pytest.raises(ConfigError, match="Table 1 has flights"):
        flight_conditions(10)


def test_table1_matches_paper_data():
    p = shared_path("paper", "paper-data.toml")
    if not p.is_file():
        pytest.skip(f"{p} not present")
    flights = tomllib.loads(p.read_text())["flights"]
    assert sorted(TABLE1) == [f["id"] for f in flights]
    for f in flights:
        date, u10, i10, d, m = TABLE1[f["id"]]
        assert (date, u10, i10) == (f["date"], f["u10_mps"], f["intensity"])
        assert d == f.get("direction_deg") and m == f.get("shear_exponent")


# ---- effect names ---------------------------------------------------------------------
def test_page_parameters_cover_every_effects_field():
    assert tuple(PAGE_PARAMETERS) == EFFECT_IDS
    mapped = {f for names in PAGE_PARAMETERS.values() for f in names.values()}
    assert mapped == {f.name for f in fields(Effects)}
    for eid, names in PAGE_PARAMETERS.items():
        assert tuple(names.values()) == EFFECT_PARAMETERS[eid]


def test_effects_from_page_names():
    e = effects_from_page_params(
        {
            "vertical_gusts": {"sigma_w": 0.5, "L_w": 20},
            "wind_direction_meander": {"sigma_theta": 10, "tau": 120},
            "tension_time_offset": {"offset": 0.3},
            "position_noise": {"sigma": 0.05},
            "tether_stiffness": {"EA": 3e4},
            "none": {},
        }
    )
    assert e.vertical_gusts_sigma_w == 0.5 and e.vertical_gusts_L_w == 20.0
    assert e.wind_direction_meander_sigma_theta_deg == 10.0
    assert e.wind_direction_meander_tau_s == 120.0
    assert e.tension_time_offset_s == 0.3 and e.position_noise_sigma_m == 0.05
    assert e.tether_stiffness_EA == 3e4
    assert set(e.active()) == {
        "vertical_gusts",
        "wind_direction_meander",
        "tension_time_offset",
        "position_noise",
        "tether_stiffness",
    }
    # the same as Effects.with_effect with the field suffixes
    assert e.with_effect("added_mass", C_a=0.7) == effects_from_page_params(
        {"added_mass": {"C_a": 0.7}}, base=e
    )


def test_effects_round_trip():
    e = Effects(
        vertical_gusts_sigma_w=0.4,
        vertical_gusts_L_w=15.0,
        wind_direction_meander_tau_s=90.0,  # meander itself off: kept by the full round trip
        lateral_forcing_gain=2.0,
        wind_shear_m=0.2,
        drag_coefficient_C_D=0.45,
        added_mass_C_a=0.8,
        tension_time_offset_s=-0.5,
    )
    full = page_params_from_effects(e, active_only=False)
    assert effects_from_page_params(full) == e
    active = page_params_from_effects(e)
    assert set(active) == set(e.active())
    assert "wind_direction_meander" not in active
    back = effects_from_page_params(active)
    assert back.active() == e.active()
    assert page_params_from_effects(Effects()) == {}
    # the --effect syntax reads what format_page_params writes
    text = format_page_params(active)
    parsed: dict[str, dict[str, float]] = {}
    for part in text.split("; "):
        k, v = parse_effect_option(part)
        parsed[k] = v
    assert effects_from_page_params(parsed) == back


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(ConfigError, match="valid ids: vertical_gusts, wind_direction_meander"):
        effects_from_page_params({"gust": {"sigma_w": 1.0}})
    with pytest.raises(ConfigError, match="valid: sigma_theta, tau"):
        effects_from_page_params({"wind_direction_meander": {"sigma_theta_deg": 1.0}})
    with pytest.raises(ConfigError, match="must be a number"):
        effects_from_page_params({"lateral_forcing": {"gain": "2"}})  # type: ignore[dict-item]


def test_parse_effect_option():
    assert parse_effect_option("vertical_gusts:sigma_w=0.5,L_w=20") == (
        "vertical_gusts",
        {"sigma_w": 0.5, "L_w": 20.0},
    )
    assert parse_effect_option(" lateral_forcing : gain = 2 ") == ("lateral_forcing", {"gain": 2.0})
    assert parse_effect_option("none") == ("none", {})
    for bad in (
        "lateral_forcing",
        "lateral_forcing:gain",
        "lateral_forcing:gain=",
        "lateral_forcing:g=1",
        "x:y=1",
    ):
        with pytest.raises(ConfigError):
            parse_effect_option(bad)
    with pytest.raises(ConfigError, match="EA"):
        effects_from_page_params({"tether_stiffness": {"EA": math.inf}})


def test_help_lists_the_effects(capsys):
    parser = argparse.ArgumentParser(prog="datas")
    sub = parser.add_subparsers(dest="command")
    add_sim(sub)
    add_modes(sub)
    for cmd in ("sim", "modes"):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args([cmd, "--help"])
        assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "wind_direction_meander:sigma_theta=V,tau=V" in out and "--hide-effects" in out
    assert "--elements" in out and "--json" in out
