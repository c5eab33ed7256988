"""The bad-input matrix: every command, every kind of bad input.

Each command is given a file that is missing, empty, not MCAP, a folder, truncated, cut
inside its first chunk, missing a required topic, field or metadata record, or holding NaN,
non-numbers or values out of the contract's range; and bad options and configurations (a
typo, an impossible value, an unknown device). The promise (issue 9): exit status 1 (2 for
bad usage), exactly one line on stderr naming the file or key and what was expected, no
traceback (``--debug`` shows one); commands that simulate or record reject bad input before
any simulation or recording starts.

Commands run in-process through :func:`datas.cli.main` (stdout and stderr captured, warnings
counted as stderr lines); a few run as real processes too. The simulation and the recorder
are replaced by a tripwire: a row that reaches them is a row whose input was accepted.

Also here: the security checks (configuration is data, output stays where pointed, nothing
listens on a port).
"""

from __future__ import annotations

import ast
import io
import json
import os
import re
import shutil
import socket
import struct
import subprocess
import sys
import warnings
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from datas.cli import main
from datas.flight import FlightWriter, iter_raw_messages
from datas.flight.reader import _ReadState

ROOT = Path(__file__).resolve().parents[1]
FIELD_TOML = ROOT / "examples" / "FIELD.toml"
GNSS_FIXTURE = ROOT / "fixtures" / "gnss-demo"


# --------------------------------------------------------------------------- running


class SimulationStarted(BaseException):
    """Raised by the tripwire where a simulation or a recording would start."""


@dataclass
class Run:
    status: int | str
    out: str
    err: list[str]  # stderr lines, then one line per warning shown

    def __str__(self) -> str:
        return f"status {self.status}\nstdout:\n{self.out}\nstderr:\n" + "\n".join(self.err)


def run_cli(*argv: object) -> Run:
    """`datas ARGV` in this process: exit status (or "started"), stdout, stderr lines."""
    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(record=True) as caught, redirect_stdout(out), redirect_stderr(err):
        # Python's own default filters: what a user running `datas` would see
        warnings.resetwarnings()
        warnings.simplefilter("default")
        for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning):
            warnings.simplefilter("ignore", category)
        try:
            status: int | str = main([str(a) for a in argv])
        except SystemExit as e:
            status = e.code if isinstance(e.code, int) else 1
        except SimulationStarted:
            status = "started"
    lines = err.getvalue().splitlines()
    lines += [f"{w.category.__name__}: {w.message}" for w in caught]
    return Run(status, out.getvalue(), lines)


@pytest.fixture(autouse=True)
def tripwire(monkeypatch):
    """No simulation, ensemble, modal analysis or recorder runs in this module."""
    import datas.diagnose.run as diagnose_run
    import datas.recorder.daemon as daemon
    import datas.recorder.replay as replay
    import datas.sim.modes as modes
    import datas.sim.output as sim_output

    def trip(*args, **kwargs):
        raise SimulationStarted("a simulation or recording would start here")

    configure = diagnose_run.configure_from_recording

    def configured(analysis):
        configure(analysis)  # the recording is accepted up to the simulation's set-up
        trip()

    monkeypatch.setattr(diagnose_run, "configure_from_recording", configured)
    monkeypatch.setattr(diagnose_run, "SimSummarySource", trip)
    monkeypatch.setattr(sim_output, "simulate_flight", trip)
    monkeypatch.setattr(modes, "modal_analysis", trip)
    monkeypatch.setattr(modes, "linear_vs_nonlinear", trip)
    monkeypatch.setattr(daemon, "Recorder", trip)
    monkeypatch.setattr(replay, "Recorder", trip)


# --------------------------------------------------------------------------- expectations


@dataclass(frozen=True)
class Err:
    """Exit status 1 (2: usage), one stderr line ``datas...: error: ...`` matching `pattern`."""

    pattern: str
    status: int = 1
    names: str | None = "path"  # what the line must name: the input's path, or this text


@dataclass(frozen=True)
class Ok:
    """Exit status 0 and `pattern` on stdout (a note saying what was wrong)."""

    pattern: str = ""


@dataclass(frozen=True)
class Started:
    """The input is accepted: the command reaches the simulation (the tripwire)."""


STARTED = Started()


def check_outcome(r: Run, expect: Err | Ok | Started, path: object) -> None:
    assert not any("Traceback" in line for line in r.err), r
    if isinstance(expect, Started):
        assert r.status == "started", r
        return
    if isinstance(expect, Ok):
        assert r.status == 0 and not r.err, r  # nothing on stderr: no warning either
        assert re.search(expect.pattern, r.out), r
        return
    assert r.status == expect.status, r
    assert len(r.err) == 1, r
    line = r.err[0]
    assert re.match(r"datas( \w+)?: error: ", line), r
    assert re.search(expect.pattern, line), r
    if expect.names == "path":
        assert str(path) in line, r
    elif expect.names:
        assert expect.names in line, r


# --------------------------------------------------------------------------- bad flights


def _write_base(path: Path) -> None:
    """A small valid flight: two segments with positions, tension, wind at 3 heights."""
    from tests.postproc.synthetic import Synthetic, write

    write(path, Synthetic(lengths=(15.0, 30.0), duration_s=90.0, gap_s=20.0, gust_sigma=0.3))


def _rewrite(src: Path, dst: Path, drop_topics=(), drop_meta=(), edit=None, meta=None) -> None:
    """`src` again through FlightWriter, less some topics or records, payloads edited."""
    st = _ReadState()
    msgs = list(iter_raw_messages(src, None, st))
    with FlightWriter(dst) as w:
        for name, record in st.metadata.items():
            if name not in drop_meta:
                w.add_metadata(name, meta(name, dict(record)) if meta else record)
        for i, m in enumerate(msgs):
            if any(m.topic.startswith(t) for t in drop_topics):
                continue
            payload = json.loads(m.data)
            if edit is not None:
                payload = edit(m.topic, payload, i)
            w.write(m.topic, m.schema, payload, gpst_ns=m.gpst_ns, publish_time_ns=m.publish_time)


def _first_chunk(data: bytes) -> int:
    pos = 8
    while data[pos] != 0x06:
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    return pos


def _positions(fn):
    def edit(topic, p, i):
        if topic == "/dgps/rover_enu":
            fn(p, i)
        return p

    return edit


def _nan_all(p, i):
    p["east_m"] = p["north_m"] = p["up_m"] = float("nan")


def _nan_some(p, i):
    if i % 10 == 0:
        p["east_m"] = float("nan")


def _strings(p, i):
    if i % 50 == 0:
        p["east_m"] = "n/a"


def _no_up(p, i):
    del p["up_m"]


def _negative_wind(topic, p, i):
    if topic == "/wind/10m/speed" and i % 100 == 0:
        p["speed_mps"] = -1e9
    return p


def _zero_diameter(name, record):
    if name == "datas.aerostat":
        record["diameter_m"] = "0"
    return record


#: The bad flights: name -> how it is made from the base flight (None: see `flights`).
FLIGHTS = {
    "missing": None,
    "empty": None,
    "not-mcap": None,
    "folder": None,
    "truncated": None,
    "cut-early": None,
    "no-position": dict(drop_topics=("/dgps/rover_enu",)),
    "no-site": dict(drop_meta=("datas.site",)),
    "no-wind": dict(drop_topics=("/wind/",)),
    "bad-metadata": dict(meta=_zero_diameter),
    "missing-field": dict(edit=_positions(_no_up)),
    "nan-positions": dict(edit=_positions(_nan_all)),
    "some-nan": dict(edit=_positions(_nan_some)),
    "not-a-number": dict(edit=_positions(_strings)),
    "out-of-range": dict(edit=_negative_wind),
}


@pytest.fixture(scope="module")
def flights(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("bad-flights")
    base = d / "base.mcap"
    _write_base(base)
    data = base.read_bytes()
    out = {name: d / f"{name}.mcap" for name in FLIGHTS}
    out["empty"].write_bytes(b"")
    out["not-mcap"].write_bytes(b"PK\x03\x04" + b"a zip archive, not a flight\n" * 20)
    out["folder"].mkdir()
    out["truncated"].write_bytes(data[: int(len(data) * 0.6)])
    out["cut-early"].write_bytes(data[: _first_chunk(data) + 40])
    for name, how in FLIGHTS.items():
        if how is not None:
            _rewrite(base, out[name], **how)
    out["base"] = base
    return out


def _batch_folder(flights: dict[str, Path], name: str) -> Path:
    folder = flights["base"].parent / f"batch-{name}"
    if name == "missing" or folder.exists():
        return folder
    folder.mkdir()
    src = flights[name]
    if src.is_dir():
        (folder / src.name).mkdir()
    else:
        shutil.copy(src, folder / src.name)
    return folder


E_OPEN = {
    "missing": "no such file",
    "empty": "empty file",
    "not-mcap": "not an MCAP file",
    "folder": "is a folder",
}
E_POSITION = r"no /dgps/rover_enu or /gnss/rover/position topic"
E_RAW = r"no /raw/base topic"

#: Expected outcome of each command on each bad flight.
MATRIX: dict[str, dict[str, Err | Ok | Started]] = {
    **{
        row: {
            "check": Err(msg),
            "analyze": Err(msg),
            "recover": Err(msg),
            "validate": Err(msg),
            "diagnose": Err(msg),
            "view": Err(msg),
            "dgps": Err(msg),
            "batch": Err("not a folder") if row == "missing" else Err(f"could be diagnosed.*{msg}"),
        }
        for row, msg in E_OPEN.items()
    },
    "truncated": {
        "check": Err("contract violation"),
        "analyze": Ok("note: the file is truncated"),
        "recover": Ok("the input was truncated"),
        "validate": STARTED,
        "diagnose": STARTED,
        "view": Ok("truncated"),
        "dgps": Err(E_RAW),
        "batch": STARTED,
    },
    "cut-early": {
        "check": Err("contract violation"),
        "analyze": Err(E_POSITION),
        "recover": Err("no message could be recovered"),
        "validate": Err(E_POSITION),
        "diagnose": Err(E_POSITION),
        "view": Ok("truncated"),
        "dgps": Err(E_RAW),
        "batch": Err(E_POSITION),
    },
    "no-position": {
        "check": Err("contract violation"),
        "analyze": Err(E_POSITION),
        "recover": Ok(),
        "validate": Err(E_POSITION),
        "diagnose": Err(E_POSITION),
        "view": Ok(E_POSITION),
        "dgps": Err(E_RAW),
        "batch": Err(E_POSITION),
    },
    "no-site": {
        "check": Err("contract violation"),
        "analyze": Err("no metadata record datas.site"),
        "recover": Ok(),
        "validate": Err("datas.site"),
        "diagnose": Err("datas.site"),
        "view": Ok(),
        "dgps": Err(E_RAW),
        "batch": Err("datas.site"),
    },
    "no-wind": {
        "check": Ok("contract: ok"),
        "analyze": Ok("note: no anemometer"),
        "recover": Ok(),
        "validate": Err(r"no /wind/<h>m/speed"),
        "diagnose": Err(r"no /wind/<h>m/speed"),
        "view": Ok(),
        "dgps": Err(E_RAW),
        "batch": Err(r"no /wind/<h>m/speed"),
    },
    "bad-metadata": {
        "check": Err("contract violation"),
        "analyze": Err(r"diameter_m = 0.0; expected > 0"),
        "recover": Ok(),
        "validate": Err("diameter_m"),
        "diagnose": Err("diameter_m"),
        "view": Err("diameter_m"),
        "dgps": Err(E_RAW),
        "batch": Err("diameter_m"),
    },
    "missing-field": {
        "check": Err("contract violation"),
        "analyze": Err(r"up_m is missing from all"),
        "recover": Ok(),
        "validate": Err("up_m is missing"),
        "diagnose": Err("up_m is missing"),
        "view": Err("up_m is missing"),
        "dgps": Err(E_RAW),
        "batch": Err("up_m is missing"),
    },
    "nan-positions": {
        "check": Err("contract violation"),
        "analyze": Err("has no finite position"),
        "recover": Ok(),
        "validate": Err("no finite position"),
        "diagnose": Err("no finite position"),
        "view": Ok("NaN or null"),
        "dgps": Err(E_RAW),
        "batch": Err("no finite position"),
    },
    "some-nan": {
        "check": Err("contract violation"),
        "analyze": Ok(r"east_m is NaN or null in \d+ of"),
        "recover": Ok(),
        "validate": STARTED,
        "diagnose": STARTED,
        "view": Ok("NaN or null"),
        "dgps": Err(E_RAW),
        "batch": STARTED,
    },
    "not-a-number": {
        "check": Err("contract violation"),
        "analyze": Err(r"east_m is not a number .*'n/a'"),
        "recover": Ok(),
        "validate": Err("not a number"),
        "diagnose": Err("not a number"),
        "view": Err("not a number"),
        "dgps": Err(E_RAW),
        "batch": Err("not a number"),
    },
    "out-of-range": {
        "check": Err("contract violation"),
        "analyze": Err(r"/wind/10m/speed: speed_mps is out of range .*expected >= -50"),
        "recover": Ok(),
        "validate": Err("out of range"),
        "diagnose": Err("out of range"),
        "view": Ok("out of range"),
        "dgps": Err(E_RAW),
        "batch": Err("out of range"),
    },
}
COMMANDS = ("check", "analyze", "recover", "validate", "diagnose", "view", "dgps", "batch")


def _argv(command: str, path: Path, out: Path) -> list[object]:
    return {
        "check": ["check", path],
        "analyze": ["analyze", path, "--out", out / "report"],
        "recover": ["recover", path, "-o", out / "fixed.mcap"],
        "validate": ["validate", path, "--seeds", "2", "--workers", "1"],
        "diagnose": [
            "diagnose",
            path,
            "--quick",
            "--seeds",
            "3",
            "--workers",
            "1",
            "--out",
            out / "diagnosis",
        ],
        "view": ["view", path, "--save", out / "view.rrd"],
        "dgps": ["dgps", path, "-o", out / "dgps.mcap", "-q"],
        "batch": [
            "batch",
            path,
            "--quick",
            "--seeds",
            "3",
            "--workers",
            "1",
            "--out",
            out / "batch",
        ],
    }[command]


def test_the_matrix_is_complete():
    assert set(MATRIX) == set(FLIGHTS)
    for row in MATRIX.values():
        assert set(row) == set(COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("row", list(FLIGHTS))
def test_bad_flight(flights, tmp_path, row, command):
    if command == "view":
        pytest.importorskip("rerun", reason="datas view needs the Rerun SDK")
    path = _batch_folder(flights, row) if command == "batch" else flights[row]
    r = run_cli(*_argv(command, path, tmp_path))
    check_outcome(r, MATRIX[row][command], path)
    if command == "recover" and isinstance(MATRIX[row][command], Err):
        assert not (tmp_path / "fixed.mcap").exists()  # no half-written copy is left


def test_the_base_flight_is_accepted_everywhere(flights, tmp_path):
    """The premise of the matrix: without the damage, every command takes the flight."""
    base = flights["base"]
    for command in ("check", "analyze", "recover", "validate", "diagnose"):
        (tmp_path / command).mkdir()
    for command, expect in (
        ("check", Ok("contract: ok")),
        ("analyze", Ok("report: ")),
        ("recover", Ok("was complete")),
        ("validate", STARTED),
        ("diagnose", STARTED),
    ):
        check_outcome(run_cli(*_argv(command, base, tmp_path / command)), expect, base)


def test_debug_shows_the_traceback(flights):
    r = run_cli("--debug", "analyze", flights["nan-positions"], "--json", "-")
    assert r.status == 1
    text = "\n".join(r.err)
    assert "Traceback (most recent call last)" in text and "FlightFormatError" in text
    assert r.err[-1].startswith("datas: error: ") and "no finite position" in r.err[-1]


def test_without_debug_the_same_error_is_one_line(flights):
    r = run_cli("analyze", flights["nan-positions"], "--json", "-")
    check_outcome(r, Err("no finite position"), flights["nan-positions"])


# --------------------------------------------------------------------------- bad options

#: (argv, expected): bad values of options, none of which may start a simulation.
OPTIONS = {
    "sim-negative-wind": (
        ["sim", "--wind", "-1"],
        Err("U_ref must be a finite number >= 0", names="U_ref"),
    ),
    "sim-nan-wind": (["sim", "--wind", "nan"], Err("got nan", names="U_ref")),
    "sim-negative-intensity": (["sim", "--intensity", "-0.2"], Err(">= 0", names="WindParams.I")),
    "sim-negative-shear": (["sim", "--shear", "-3"], Err(">= 0", names="WindParams.m")),
    "sim-direction": (["sim", "--direction", "400"], Err("expected 0 to 360", names="--direction")),
    "sim-zero-minutes": (["sim", "--minutes", "0"], Err("minutes > 0", names="--minutes")),
    "sim-zero-length": (["sim", "--lengths", "0"], Err("lengths > 0", names="--lengths")),
    "sim-bad-lengths": (["sim", "--lengths", "15,abc"], Err("expected metres", names="--lengths")),
    "sim-unknown-flight": (["sim", "--flight", "12"], Err("Table 1 has flights", names="--flight")),
    "sim-unknown-effect": (["sim", "--effect", "bogus:x=1"], Err("unknown effect", names="bogus")),
    "sim-effect-parameter": (
        ["sim", "--effect", "vertical_gusts:nope=1"],
        Err("no parameter", names="nope"),
    ),
    "sim-negative-effect": (
        ["sim", "--effect", "vertical_gusts:sigma_w=-1"],
        Err(">= 0", names="sigma_w"),
    ),
    "sim-negative-seed": (["sim", "--seed", "-1"], Err(">= 0", names="--seed")),
    "sim-no-output-folder": (
        ["sim", "-o", "/nonexistent-datas-dir/x.mcap"],
        Err("does not exist", names="/nonexistent-datas-dir"),
    ),
    "sim-unknown-scheme": (
        ["sim", "--scheme", "euler"],
        Err("invalid choice", status=2, names="--scheme"),
    ),
    "sim-not-a-number": (["sim", "--wind", "fast"], Err("invalid float", status=2, names="--wind")),
    "modes-zero-length": (["modes", "--length", "0"], Err("length > 0", names="--length")),
    "modes-one-element": (["modes", "--elements", "1"], Err("2..200", names="--elements")),
    "modes-negative-wind": (["modes", "--wind", "-1"], Err(">= 0", names="--wind")),
    "modes-nan-shear": (["modes", "--shear", "nan"], Err(">= 0", names="--shear")),
    "modes-bad-out": (
        ["modes", "--out", "/proc/datas-modes"],
        Err("cannot create", names="/proc/datas-modes"),
    ),
    "analyze-polynomial": (
        ["analyze", "{base}", "--polynomial-order", "-1"],
        Err("expected 0 to 30", names="polynomial_order"),
    ),
    "analyze-temperature": (
        ["analyze", "{base}", "--temperature", "nan"],
        Err("expected -60 to 60", names="temperature_c"),
    ),
    "analyze-settle": (["analyze", "{base}", "--settle", "-5"], Err("settle_s", names="settle_s")),
    "analyze-out-is-a-file": (
        ["analyze", "{base}", "--out", "{base}"],
        Err("exists", names="{base}"),
    ),
    "analyze-json-folder": (
        ["analyze", "{base}", "--json", "/nonexistent-datas-dir/a.json"],
        Err("No such file", names="/nonexistent-datas-dir"),
    ),
    "check-json-folder": (
        ["check", "{base}", "--json", "/nonexistent-datas-dir/c.json"],
        Err("No such file", names="/nonexistent-datas-dir"),
    ),
    "recover-onto-itself": (
        ["recover", "{base}", "-o", "{base}"],
        Err("must not overwrite", names="{base}"),
    ),
    "recover-no-folder": (
        ["recover", "{base}", "-o", "/nonexistent-datas-dir/r.mcap"],
        Err("cannot create", names="/nonexistent-datas-dir"),
    ),
    "validate-zero-seeds": (
        ["validate", "{base}", "--seeds", "0"],
        Err("at least 2", names="--seeds"),
    ),
    "validate-zero-workers": (
        ["validate", "{base}", "--workers", "0"],
        Err(">= 1", names="--workers"),
    ),
    "validate-bad-cluster": (
        ["validate", "{base}", "--cluster", "bogus://x"],
        Err("tcp://HOST:PORT", names="--cluster"),
    ),
    "validate-no-flight": (["validate"], Err("give a flight file", names=None)),
    "diagnose-few-seeds": (
        ["diagnose", "{base}", "--seeds", "2"],
        Err("at least 3", names="--seeds"),
    ),
    "diagnose-zero-workers": (
        ["diagnose", "{base}", "--workers", "0"],
        Err(">= 1", names="--workers"),
    ),
    "diagnose-bad-cluster": (
        ["diagnose", "{base}", "--cluster", "bogus://x"],
        Err("tcp://HOST:PORT", names="--cluster"),
    ),
    "diagnose-no-flight": (["diagnose"], Err("give a flight file", names=None)),
    "batch-parallel": (["batch", "{folder}", "--parallel", "0"], Err(">= 1", names="--parallel")),
    "batch-seeds": (["batch", "{folder}", "--seeds", "0"], Err("at least 3", names="--seeds")),
    "batch-bad-cluster": (
        ["batch", "{folder}", "--cluster", "bogus://x"],
        Err("tcp://HOST:PORT", names="--cluster"),
    ),
    "batch-no-flights": (["batch", "{empty_folder}"], Err(r"no \*.mcap", names="{empty_folder}")),
    "view-trail": (
        ["view", "{base}", "--save", "{tmp}/v.rrd", "--trail", "-1"],
        Err("positive", names="trail_s"),
    ),
    "view-port": (
        ["view", "{base}", "--serve", "--port", "99999"],
        Err("1 to 65535", names="port"),
    ),
    "view-save-folder": (
        ["view", "{base}", "--save", "/nonexistent-datas-dir/v.rrd"],
        Err("does not exist", names="/nonexistent-datas-dir"),
    ),
    "dgps-elevation": (
        ["dgps", "{base}", "--elevation-mask", "100"],
        Err("0 to 90", names="elevation mask"),
    ),
    "dgps-ar-ratio": (["dgps", "{base}", "--ar-ratio", "-1"], Err(">= 1", names="ar ratio")),
    "dgps-base-position": (
        ["dgps", "{base}", "--base-position", "100,0,0"],
        Err("latitude -90 to 90", names="base position"),
    ),
    "dgps-base-position-form": (
        ["dgps", "{base}", "--base-position", "1,2"],
        Err("LAT,LON,H", status=2, names="--base-position"),
    ),
    "dgps-missing-logs": (
        ["dgps", "--rover", "{tmp}/r.log", "--base", "{tmp}/b.log"],
        Err("no such file", names="{tmp}/r.log"),
    ),
    "dgps-one-log": (
        ["dgps", "--rover", "{base}"],
        Err("give both --rover and --base", names=None),
    ),
    "dgps-two-inputs": (
        ["dgps", "{base}", "--rover", "{base}", "--base", "{base}"],
        Err("give one input", names=None),
    ),
    "dgps-missing-rinex": (
        [
            "dgps",
            "--rover-rinex",
            "{tmp}/r.obs",
            "--base-rinex",
            "{tmp}/b.obs",
            "--nav",
            "{tmp}/n.nav",
        ],
        Err("no such RINEX file", names="{tmp}/r.obs"),
    ),
    "dgps-garbage-logs": (
        ["dgps", "-q", "--rover", "{garbage}", "--base", "{garbage}", "-o", "{tmp}/d.mcap"],
        Err("no observations RTKLIB can read", names="{garbage}"),
    ),
    "replay-speed": (
        ["replay", "{fixture}", "--speed", "0", "-o", "{tmp}/r.mcap"],
        Err("--speed must be > 0", names="--speed"),
    ),
    "replay-bad-faults": (
        ["replay", "{fixture}", "--faults", "bogus", "-o", "{tmp}/r.mcap"],
        Err("expected KIND:DEVICE@SECONDS", names="bogus"),
    ),
    "replay-fault-device": (
        ["replay", "{fixture}", "--faults", "unplug:nodev@3", "-o", "{tmp}/r.mcap"],
        Err("no device 'nodev'", names="nodev"),
    ),
    "acquire-duration": (
        ["acquire", "--config", str(FIELD_TOML), "--duration", "-1"],
        Err("--duration must be > 0", names="--duration"),
    ),
    "no-command": ([], Err("required: COMMAND", status=2, names=None)),
    "unknown-command": (["fly"], Err("invalid choice", status=2, names="fly")),
}


@pytest.fixture
def places(flights, tmp_path) -> dict[str, str]:
    folder = tmp_path / "folder"
    folder.mkdir()
    shutil.copy(flights["base"], folder / "base.mcap")
    empty = tmp_path / "empty-folder"
    empty.mkdir()
    garbage = tmp_path / "garbage.log"
    rng = np.random.default_rng(9)
    garbage.write_bytes(
        b"#BESTPOSA,COM1,0;junk*00000000\r\n<OK<OK\r\n" + rng.bytes(20_000) + b"\xaaD\x12\x1c"
    )
    return {
        "base": str(flights["base"]),
        "folder": str(folder),
        "empty_folder": str(empty),
        "tmp": str(tmp_path),
        "garbage": str(garbage),
        "fixture": str(GNSS_FIXTURE),
    }


@pytest.mark.parametrize("case", list(OPTIONS))
def test_bad_option(places, case):
    argv, expect = OPTIONS[case]
    if argv[:1] == ["view"]:
        pytest.importorskip("rerun", reason="datas view needs the Rerun SDK")
    argv = [a.format(**places) for a in argv]
    if expect.names not in (None, "path"):
        expect = Err(expect.pattern, expect.status, expect.names.format(**places))
    check_outcome(run_cli(*argv), expect, None)


# --------------------------------------------------------------------------- configurations


def _edit(text: str, pattern: str, new: str, section: str | None = None) -> str:
    """`text` with the first match of the regex `pattern` (in `section` only) replaced."""
    head, body, tail = "", text, ""
    if section is not None:
        m = re.search(rf"^\[{re.escape(section)}\][^\n]*\n", text, re.M)
        assert m, section
        nxt = re.search(r"^\[", text[m.end() :], re.M)
        stop = m.end() + (nxt.start() if nxt else len(text) - m.end())
        head, body, tail = text[: m.end()], text[m.end() : stop], text[stop:]
    body, n = re.subn(pattern, new, body, count=1, flags=re.M)
    assert n == 1, (pattern, section)
    return head + body + tail


def _field(pattern: str, new: str, section: str | None = None) -> str:
    return _edit(FIELD_TOML.read_text(), pattern, new, section)


def _aerostat(text: str, **values: float) -> str:
    """`text` with an [aerostat] table of `values` (before [clock])."""
    assert not re.search(r"^\[aerostat\]", text, re.M)
    table = "[aerostat]\n" + "".join(f"{k} = {v}\n" for k, v in values.items()) + "\n"
    return _edit(text, r"^\[clock\]", table + "[clock]")


_LIFT = dict(diameter_m=3.5, volume_m3=22.45, net_lift_n=136.5)

#: FIELD.toml for `datas acquire`: name -> (text, pattern, the key the line must name).
CONFIGS = {
    "missing": (None, "no such configuration file", "{path}"),
    "empty-file": ("", r"3 configuration errors: flight: the \[flight\] table", "{path}"),
    "not-toml": ("this is = not [toml\n", "not valid TOML", "{path}"),
    "python-code": ('__import__("os").system("touch PWNED")\n', "not valid TOML", "{path}"),
    "typo-key": (
        _field(r"^flush_interval_s =", "flush_intervall_s =", "output"),
        "unknown key.*did you mean flush_interval_s",
        "output.flush_intervall_s",
    ),
    "typo-device-key": (
        _field(r"^baud =", "baudrate =", "devices.base"),
        "did you mean baud",
        "devices.base.baudrate",
    ),
    "typo-section": (_field(r"^\[recorder\]", "[recordr]"), "unknown", "recordr"),
    "negative-lift": (
        _aerostat(FIELD_TOML.read_text(), **{**_LIFT, "net_lift_n": -136.5}),
        r"net_lift_n = -136.5; expected > 0",
        "net_lift_n",
    ),
    "zero-diameter": (
        _aerostat(FIELD_TOML.read_text(), **{**_LIFT, "diameter_m": 0}),
        r"diameter_m = 0.0; expected > 0",
        "diameter_m",
    ),
    "latitude": (
        _field(r"^base_lat_deg = [-0-9.]+", "base_lat_deg = 145.0", "site"),
        "<= 90",
        "site.base_lat_deg",
    ),
    "nan-value": (
        _field(r"^base_lat_deg = [-0-9.]+", "base_lat_deg = nan", "site"),
        "got nan",
        "site.base_lat_deg",
    ),
    "string-value": (
        _field(r"^base_lat_deg = [-0-9.]+", 'base_lat_deg = "north"', "site"),
        "must be a number",
        "site.base_lat_deg",
    ),
    "negative-period": (
        _field(r"^nominal_period_s = [0-9.]+", "nominal_period_s = -0.1", "devices.rover"),
        "nominal_period_s",
        "devices.rover.nominal_period_s",
    ),
    "unknown-device": (
        _field(r'^type = "novatel"', 'type = "trimble"', "devices.rover"),
        "unknown device type 'trimble'",
        "devices.rover.type",
    ),
    "unknown-reference-device": (
        _field(r'^type = "novatel"', 'type = "trimble"', "devices.base"),
        "unknown device type 'trimble'",
        "devices.base.type",
    ),
    "bad-url": (
        _field(r"^url = .*$", 'url = "ftp://example.org/x"', "devices.base"),
        "url",
        "devices.base.url",
    ),
}


@pytest.mark.parametrize("case", list(CONFIGS))
def test_bad_acquire_config(tmp_path, case):
    text, pattern, key = CONFIGS[case]
    path = tmp_path / "FIELD.toml"
    if text is not None:
        path.write_text(text)
    r = run_cli("acquire", "--config", path, "--no-status", "-o", tmp_path / "flight.mcap")
    check_outcome(r, Err(pattern, names=key.format(path=path)), path)
    assert not (tmp_path / "PWNED").exists() and not Path("PWNED").exists()
    assert list(tmp_path.iterdir()) == ([path] if text is not None else [])  # nothing written


def _fixture_copy(tmp_path: Path, edit=None) -> Path:
    """The gnss-demo fixture with its fixture.toml edited (streams linked, not copied)."""
    folder = tmp_path / "fixture"
    folder.mkdir()
    for f in GNSS_FIXTURE.iterdir():
        if f.name != "fixture.toml":
            (folder / f.name).symlink_to(f)
    text = (GNSS_FIXTURE / "fixture.toml").read_text()
    (folder / "fixture.toml").write_text(text if edit is None else edit(text))
    return folder


def _fx(pattern: str, new: str, section: str | None = None):
    return lambda text: _edit(text, pattern, new, section)


#: Fixtures for `datas replay`: name -> (edit of fixture.toml, pattern, what the line names).
FIXTURES = {
    "missing": (None, "not a fixture", "{folder}"),
    "no-fixture-toml": ("DELETE", "not a fixture", "{folder}"),
    "not-toml": (_fx(r"^format = ", "format = [[["), "cannot read", "fixture.toml"),
    "typo-device-key": (
        _fx(r"^baud =", "baudrate =", "devices.base"),
        "did you mean baud",
        "devices.base.baudrate",
    ),
    "typo-site-key": (
        _fx(r"^base_lat_deg =", "base_lat_dg =", "site"),
        "base_lat_dg",
        "fixture.toml",
    ),
    "latitude": (
        _fx(r"^base_lat_deg = [-0-9.]+", "base_lat_deg = 145.0", "site"),
        "expected -90 to 90",
        "base_lat_deg",
    ),
    "nan-value": (
        _fx(r"^base_lat_deg = [-0-9.]+", "base_lat_deg = nan", "site"),
        "expected -90 to 90",
        "base_lat_deg",
    ),
    "negative-lift": (
        lambda t: _aerostat(t, **{**_LIFT, "net_lift_n": -10}),
        r"net_lift_n = -10.0; expected > 0",
        "net_lift_n",
    ),
    "zero-diameter": (
        lambda t: _aerostat(t, **{**_LIFT, "diameter_m": 0}),
        r"diameter_m = 0.0; expected > 0",
        "diameter_m",
    ),
    "unknown-device": (
        _fx(r'^type = "novatel"', 'type = "trimble"', "devices.rover"),
        "unknown device type 'trimble'",
        "devices.rover.type",
    ),
    "missing-stream": (
        _fx(r'^stream = "rover.bin"', 'stream = "rover-missing.bin"', "devices.rover"),
        "cannot read",
        "rover-missing.bin",
    ),
    "flight-without-raw": ("FLIGHT", r"no /raw/<device> topic to replay", "{folder}"),
}


@pytest.mark.parametrize("case", list(FIXTURES))
def test_bad_replay_fixture(tmp_path, flights, case):
    edit, pattern, names = FIXTURES[case]
    if edit is None:
        folder = tmp_path / "no-such-fixture"
    elif edit == "FLIGHT":
        folder = flights["base"]
    elif edit == "DELETE":
        folder = _fixture_copy(tmp_path)
        (folder / "fixture.toml").unlink()
    else:
        folder = _fixture_copy(tmp_path, edit)
    r = run_cli("replay", folder, "-o", tmp_path / "out" / "replay.mcap", "--no-status")
    check_outcome(r, Err(pattern, names=names.format(folder=folder)), folder)


# --------------------------------------------------------------------------- real processes


def test_real_processes_print_one_line_and_no_traceback(flights, tmp_path):
    """The same promise with the real interpreter: exit status, stderr, no traceback."""
    env = {**os.environ, "PYTHONWARNINGS": "default"}
    cases = [  # (datas check on a bad file runs as a process in tests/test_cli.py)
        (["analyze", flights["nan-positions"], "--out", tmp_path / "r"], "no finite position", 1),
        (["sim", "--scheme", "euler", "-o", tmp_path / "s.mcap"], "invalid choice", 2),
    ]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "datas", *map(str, argv)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            cwd=tmp_path,
        )
        for argv, _, _ in cases
    ]
    for p, (argv, pattern, status) in zip(procs, cases, strict=True):
        out, err = p.communicate(timeout=300)
        lines = err.strip().splitlines()
        assert p.returncode == status, (argv, out, err)
        assert len(lines) == 1 and pattern in lines[0] and "Traceback" not in err, (argv, err)
    assert not (tmp_path / "s.mcap").exists() and not (tmp_path / "r").exists()


# --------------------------------------------------------------------------- security


def _calls(tree: ast.AST) -> list[tuple[str, ast.Call]]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            name = (
                f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
            )
            out.append((name, node))
    return out


def test_no_code_is_ever_executed_from_data():
    """No eval/exec/compile, no pickle or marshal loads, no shell=True, no yaml.load, and
    modules imported by name only from constants, anywhere in the package."""
    bad: list[str] = []
    for path in sorted((ROOT / "datas").rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        rel = path.relative_to(ROOT)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                names = [a.name for a in node.names] + [getattr(node, "module", None) or ""]
                if any(
                    n.split(".")[0] in ("pickle", "marshal", "shelve", "yaml", "dill")
                    for n in names
                ):
                    bad.append(f"{rel}:{node.lineno}: imports {names}")
        for name, call in _calls(tree):
            builtin = isinstance(call.func, ast.Name)
            if (builtin and name in ("eval", "exec", "compile", "__import__")) or (
                name == "loads" and _is_unsafe_loads(call)
            ):
                bad.append(f"{rel}:{call.lineno}: calls {name}")
            for kw in call.keywords:
                if kw.arg == "shell" and not (
                    isinstance(kw.value, ast.Constant) and kw.value.value is False
                ):
                    bad.append(f"{rel}:{call.lineno}: shell=")
            if name == "import_module" and call.args and not _constant_module(call.args[0]):
                bad.append(f"{rel}:{call.lineno}: import_module of a computed name")
    assert not bad, "\n".join(bad)


def _is_unsafe_loads(call: ast.Call) -> bool:
    f = call.func
    return (
        isinstance(f, ast.Attribute)
        and isinstance(f.value, ast.Name)
        and f.value.id
        in (
            "pickle",
            "marshal",
            "dill",
            "yaml",
        )
    )


def _constant_module(arg: ast.expr) -> bool:
    """A module name that is a constant, a name from a constant table (datas.cli's lazy
    commands, the packages' lazy exports), or an f-string of a constant package prefix."""
    if isinstance(arg, ast.Constant) or (isinstance(arg, ast.Name) and arg.id == "module"):
        return True
    return (
        isinstance(arg, ast.JoinedStr)
        and isinstance(arg.values[0], ast.Constant)
        and str(arg.values[0].value).startswith("datas.")
    )


def test_lazy_commands_import_only_the_package():
    from datas.cli import _LAZY_COMMANDS

    assert all(m.startswith("datas.") for m, _ in _LAZY_COMMANDS)


def test_configuration_strings_are_kept_as_text(tmp_path):
    """A value that reads like code stays a string; the config is TOML, parsed, never run."""
    from datas.recorder.config import load_config

    marker = tmp_path / "PWNED"
    code = f"__import__('os').system('touch {marker}')"
    path = tmp_path / "FIELD.toml"
    path.write_text(
        _field('name = "flight-10"', f'name = "{code}"').replace(
            'notes = "spherical', f'notes = "{{{{{code}}}}} spherical'
        )
    )
    cfg = load_config(path)
    assert cfg.flight.name == code and not marker.exists()
    r = run_cli("sim", "--effect", f"vertical_gusts:sigma_w={code}")
    assert r.status in (1, 2) and not marker.exists()


def _listening_inodes() -> set[str]:
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6", "/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            parts = line.split()
            state, inode = parts[3], parts[9]
            if table.endswith(("tcp", "tcp6")) and state != "0A":  # LISTEN
                continue
            out.add(inode)
    return out


def _own_socket_inodes() -> set[str]:
    out = set()
    for fd in Path("/proc/self/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            out.add(target[8:-1])
    return out


@pytest.mark.parametrize("command", ["check", "analyze", "recover", "view"])
def test_nothing_listens_on_a_port(flights, tmp_path, monkeypatch, command):
    """No bind/listen through Python sockets, and no listening socket left open by native
    code, while a command runs on a flight."""
    if command == "view":
        pytest.importorskip("rerun", reason="datas view needs the Rerun SDK")
    calls: list[tuple[str, object]] = []
    real_bind, real_listen = socket.socket.bind, socket.socket.listen

    def bind(self, address):
        if self.family in (socket.AF_INET, socket.AF_INET6):
            calls.append(("bind", address))
        return real_bind(self, address)

    def listen(self, *args):
        calls.append(("listen", args))
        return real_listen(self, *args)

    monkeypatch.setattr(socket.socket, "bind", bind)
    monkeypatch.setattr(socket.socket, "listen", listen)
    before = _listening_inodes() & _own_socket_inodes()
    r = run_cli(*_argv(command, flights["base"], tmp_path))
    assert r.status == 0, r
    after = _listening_inodes() & _own_socket_inodes()
    assert not calls, calls
    assert after <= before, "a listening socket was left open"


def _tree(folder: Path) -> set[Path]:
    return {p for p in folder.rglob("*")}


def test_analyze_writes_only_inside_its_out_folder(flights, tmp_path):
    """Even with a flight name that climbs out (``../../escape``) and several flights."""
    src = tmp_path / "in"
    src.mkdir()
    evil = src / "evil.mcap"
    _rewrite(
        flights["base"],
        evil,
        meta=lambda n, r: (
            {**r, "name": "../../escape/" + r.get("name", "")} if n == "datas.flight" else r
        ),
    )
    other = src / "other.mcap"
    shutil.copy(flights["base"], other)
    out = tmp_path / "deep" / "report"
    before = _tree(tmp_path)
    r = run_cli("analyze", evil, other, "--out", out)  # a report per flight, and one for both
    assert r.status == 0, r
    new = _tree(tmp_path) - before
    assert {out / "evil" / "report.html", out / "other" / "report.html", out / "report.html"} <= new
    outside = {p for p in new if out not in p.parents and p != out and p not in out.parents}
    assert new and not outside, sorted(outside)
    assert not (tmp_path.parent / "escape").exists()


@pytest.mark.parametrize(
    "command, made",
    [
        ("check", ["c.json"]),
        ("recover", ["r.mcap"]),
        ("view", ["v.rrd"]),
    ],
)
def test_other_outputs_go_where_pointed(flights, tmp_path, command, made):
    if command == "view":
        pytest.importorskip("rerun", reason="datas view needs the Rerun SDK")
    src = tmp_path / "in"
    src.mkdir()
    flight = src / "f.mcap"
    shutil.copy(flights["base"], flight)
    dest = tmp_path / "dest"
    dest.mkdir()
    argv = {
        "check": ["check", flight, "--json", dest / "c.json"],
        "recover": ["recover", flight, "-o", dest / "r.mcap"],
        "view": ["view", flight, "--save", dest / "v.rrd"],
    }[command]
    before = _tree(tmp_path)
    r = run_cli(*argv)
    assert r.status == 0, r
    assert _tree(tmp_path) - before == {dest / m for m in made}
