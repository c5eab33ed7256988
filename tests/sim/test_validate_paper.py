"""`datas validate --paper`: the layout, the files, the references and the blow-down note.

The run here is tiny (2 seeds, 1 minute, 1 process): it checks the machinery, not the
tolerances, which need the page's 8 seeds and 10 minutes.
"""

from __future__ import annotations

import json

import pytest

from datas.errors import ConfigError
from datas.sim.cli import run_validate_paper
from datas.sim.reference_check import PAGE_FLIGHT9
from datas.sim.validate_paper import (
    PAPER_TABLE2,
    PAPER_TABLE4,
    PaperValidationError,
    blow_down,
    load_page_reference,
    load_paper_tables,
    shared_path,
    validate_paper,
)


def test_tiny_run_prints_the_layout_and_writes_the_files(tmp_path, capsys):
    try:
        rc = run_validate_paper(seeds=2, minutes=1.0, workers=1, out=tmp_path, json_path="-")
    except PaperValidationError as e:  # likely with 2 seeds of 1 minute: not asserted
        rc = 1
        assert "\n" not in str(e) and "outside the baseline page's tolerances" in str(e)
    out, err = capsys.readouterr()
    doc = json.loads(out)  # json '-': stdout is the JSON alone, the table on stderr
    assert rc == (0 if doc["passed"] else 1)
    for text in ("L = 15 m", "L = 30 m", "L = 45 m", "exp", "sim", "page", "ours", "sigma_T"):
        assert text in err
    assert "0.47 rad" in err and "6.22" in err and "not a defect" in err
    assert err.count("PASS:") + err.count("FAIL:") == 1
    assert doc["seeds"] == [0, 1] and doc["minutes_per_segment"] == 1.0
    assert len(doc["cells"]) == 30 and len(doc["per_seed"]["45"]) == 2
    cell = next(c for c in doc["cells"] if c["L_m"] == 45 and c["stat"] == "theta")
    assert (cell["paper_exp"], cell["paper_sim"], cell["page_mean"]) == (0.51, 0.47, 0.631)
    assert cell["tolerance"] == 0.03
    assert next(c for c in doc["cells"] if c["stat"] == "y")["passed"] is None
    saved = json.loads((tmp_path / "validate_paper.json").read_text())
    assert saved["cells"] == doc["cells"]
    md = (tmp_path / "validate_paper.md").read_text()
    assert "| 45 | theta |" in md and md.count("\n|") >= 32


def test_page_reference_parsed_from_the_page():
    page, source = load_page_reference()
    assert page == PAGE_FLIGHT9
    if not shared_path("docs", "baseline-model.md").is_file():
        pytest.skip("baseline-model.md not present: the built-in figures were used")
    assert source.endswith("baseline-model.md")


def test_page_reference_falls_back(tmp_path):
    p = tmp_path / "page.md"
    p.write_text("# nothing here\n")
    page, source = load_page_reference(p)
    assert page == PAGE_FLIGHT9 and source.startswith("built in")


def test_paper_tables_match_the_built_in_copy():
    t4, t2, source = load_paper_tables()
    assert t4 == PAPER_TABLE4 and t2 == PAPER_TABLE2
    if not shared_path("paper", "paper-data.toml").is_file():
        pytest.skip("paper-data.toml not present")
    assert source.endswith("paper-data.toml")


def test_blow_down_is_the_pages_static_balance():
    bd = blow_down(PAGE_FLIGHT9, PAPER_TABLE4, PAPER_TABLE2)
    assert bd.U_z == pytest.approx(5.3, abs=0.05)
    assert bd.drag_n == pytest.approx(96.0, abs=1.0)
    assert bd.tan_theta == pytest.approx(0.70, abs=0.01)
    assert bd.paper_tan == pytest.approx(0.51, abs=0.01)
    assert 1 - bd.drag_ratio == pytest.approx(0.27, abs=0.015)
    assert bd.flight9_C_D_mean == pytest.approx(0.47, abs=0.01)
    assert "finding about the paper" in bd.text()


def test_bad_arguments():
    with pytest.raises(ConfigError, match="seeds"):
        validate_paper(seeds=1)
    with pytest.raises(ConfigError, match="workers"):
        validate_paper(workers=0)
    with pytest.raises(ConfigError, match="lengths"):
        validate_paper(lengths=(20,))
