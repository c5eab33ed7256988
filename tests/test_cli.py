"""The `datas` command: subcommands, exit status and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.flight.test_flight_file import write_contract_flight


def run(*args: str, cwd: Path | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "datas", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
    )


def test_check_prints_topics_and_counts_of_a_contract_file(tmp_path):
    path = tmp_path / "flight.mcap"
    counts = write_contract_flight(path, seconds=5)
    r = run("check", str(path))
    assert r.returncode == 0, r.stderr
    for topic, n in counts.items():
        line = next(ln for ln in r.stdout.splitlines() if f" {topic} " in ln)
        assert f" {n} " in line, line
    assert "contract: ok" in r.stdout
    r = run("check", str(path), "--json", "-")
    report = json.loads(r.stdout)
    assert report["ok"] and {t["topic"]: t["count"] for t in report["topics"]} == counts


@pytest.mark.parametrize(
    "content, message",
    [(None, "no such file"), (b"", "empty file"), (b"PK\x03\x04zip", "not an MCAP file")],
)
def test_bad_files_get_one_line_and_exit_1(tmp_path, content, message):
    path = tmp_path / "bad.mcap"
    if content is not None:
        path.write_bytes(content)
    r = run("check", str(path))
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"datas: error: {path}: {message}")
    assert "Traceback" not in r.stderr


def test_debug_shows_the_traceback(tmp_path):
    r = run("--debug", "check", str(tmp_path / "nope.mcap"))
    assert r.returncode == 1 and "Traceback" in r.stderr


def test_bad_usage_exits_2():
    assert run("no-such-command").returncode == 2
    assert run("check").returncode == 2


def test_every_subcommand_has_help(capsys):
    """`datas CMD --help` of each subcommand (in this process: each subprocess would pay for
    the imports again; `python -m datas --help` runs the real entry point once)."""
    from datas.cli import main

    r = run("--help")
    assert r.returncode == 0 and r.stdout.startswith("usage: datas")

    for cmd in (
        "demo",
        "check",
        "analyze",
        "sim",
        "modes",
        "validate",
        "diagnose",
        "batch",
        "view",
        "dgps",
        "acquire",
        "replay",
        "event",
        "recover",
    ):
        with pytest.raises(SystemExit) as e:
            main([cmd, "--help"])
        assert e.value.code == 0, cmd
        out = capsys.readouterr().out
        assert out.startswith(f"usage: datas {cmd}"), (cmd, out[:200])


def test_truncated_file_fails_check_and_recover_fixes_it(tmp_path):
    path = tmp_path / "flight.mcap"
    write_contract_flight(path, seconds=30, chunk_size=8 * 1024)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: int(path.stat().st_size * 0.6)])
    r = run("check", str(cut))
    assert r.returncode == 1 and "truncated" in r.stdout
    fixed = tmp_path / "fixed.mcap"
    r = run("recover", str(cut), "-o", str(fixed))
    assert r.returncode == 0 and "was truncated" in r.stdout
    assert run("check", str(fixed)).returncode == 0


def test_demo_runs_on_the_bundled_flight(tmp_path):
    r = run("demo", "--quick", "--out", str(tmp_path / "demo"), timeout=900)
    assert r.returncode == 0, r.stderr
    report = (tmp_path / "demo" / "report.md").read_text()
    assert "contract ok" in report and "tether_length" in report
    assert "## 5. Diagnosis" in report and "vertical gusts" in report
    # the diagnosis named the hidden effect (vertical gusts, sigma_w 0.8 m/s) without being told
    doc = json.loads((tmp_path / "demo" / "diagnosis" / "diagnosis.json").read_text())
    assert {"verdict", "mismatches", "candidates", "chosen", "fit", "explanation"} <= set(doc)
    assert doc["verdict"] == "mismatch"
    assert doc["candidates"][0]["effect"] == "vertical_gusts"
    assert [c["effect"] for c in doc["chosen"]] == ["vertical_gusts"]
    assert 0.5 < doc["chosen"][0]["params"]["sigma_w"] < 1.1
    assert doc["fit"]["heldout_after"] < doc["fit"]["heldout_before"]
    assert (tmp_path / "demo" / "diagnosis" / "mismatch_before.png").exists()
