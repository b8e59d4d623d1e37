"""Bad input on the command line: one line on stderr, exit status 2, no traceback, no CSV.

Every test runs ``python -m cosim`` as a subprocess in its own temporary working directory,
so a CSV written by mistake (``--out`` or the default ``results/``) would be found there.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest
from conftest import SCENARIOS, helix_text, run_cli

from auv_study.columns import HEADER_PREFIX

HELIX = SCENARIOS / "helix.toml"
HEADER = [*HEADER_PREFIX, "e_int_u", "e_int_w", "e_int_r", "tau_est_u", "tau_est_w", "tau_est_r"]
SMC = 'fmu = "AdaptiveSMC"'


def _no_results(where: Path) -> None:
    assert not list(where.rglob("*.csv")), list(where.rglob("*.csv"))
    assert not (where / "results").exists()


def _one_line(stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    return lines[0]


def _bad_input(proc, where: Path, *needles: str) -> str:
    """Check exit status 2, one stderr line containing every needle, and no CSV."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    line = _one_line(proc.stderr)
    for needle in needles:
        assert needle in line, line
    _no_results(where)
    return line


def _helix_variant(where: Path, old: str, new: str, name: str = "variant") -> Path:
    """A copy of scenarios/helix.toml in ``where`` with ``old`` (found once) replaced."""
    text = helix_text()
    assert text.count(old) == 1, old
    path = where / f"{name}.toml"
    path.write_text(text.replace(old, new))
    return path


# -- 1. unknown scenario ----------------------------------------------------------------------
@pytest.mark.parametrize("reference", ["nosuch", "nosuch.toml", "sub/nosuch"])
def test_unknown_scenario_is_named(tmp_path, reference):
    _bad_input(run_cli(reference, cwd=tmp_path), tmp_path, "nosuch")


# -- 2. malformed TOML ------------------------------------------------------------------------
def test_malformed_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "unterminated\nstop_time = 1.0\n')
    _bad_input(run_cli(str(path), cwd=tmp_path), tmp_path, "broken.toml", "TOML")


# -- 3. unknown keys --------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("stop_time = 60.0", "stop_time = 60.0\nbogus_top = 1", "bogus_top"),
        (SMC, f"{SMC}\nbogus_component = 1", "bogus_component"),
        ('from = "smc"', 'from = "smc"\nbogus_connection = 1', "bogus_connection"),
        ("stop_time = 60.0", "stop_time = 60.0\nmetrics = { after = 5.0, windows = 2 }", "windows"),
    ],
    ids=["top-level", "component", "connection", "metrics"],
)
def test_unknown_key_is_named(tmp_path, fmu_dir, old, new, key):
    path = _helix_variant(tmp_path, old, new)
    _bad_input(run_cli(str(path), cwd=tmp_path), tmp_path, repr(key))


@pytest.mark.parametrize(
    ("value", "key"),
    [
        ('after = "late"', "metrics.after"),
        ("last = -5.0", "metrics.last must be positive"),
        ("tol = 0.0", "metrics.tol must be positive"),
        ("last = nan", "metrics.last"),
    ],
)
def test_a_metrics_window_must_be_a_usable_number(tmp_path, fmu_dir, value, key):
    path = _helix_variant(
        tmp_path, "stop_time = 60.0", f"stop_time = 60.0\nmetrics = {{ {value} }}"
    )
    _bad_input(
        run_cli("compare", str(path), "--out", str(tmp_path / "c"), cwd=tmp_path), tmp_path, key
    )


# -- 4. missing FMU ---------------------------------------------------------------------------
def _missing_fmu(tmp_path: Path, case: str, monkeypatch) -> tuple:
    if case == "unknown-fmu":
        path = _helix_variant(tmp_path, SMC, 'fmu = "DoesNotExist"')
        return run_cli(str(path), cwd=tmp_path), "DoesNotExist.fmu"
    empty = tmp_path / "no-fmus-here"
    empty.mkdir()
    monkeypatch.setenv("COSIM_FMU_DIR", str(empty))
    return run_cli("helix", cwd=tmp_path), str(empty)


@pytest.mark.parametrize("case", ["unknown-fmu", "empty-fmu-dir"])
def test_missing_fmu_says_run_build(tmp_path, fmu_dir, monkeypatch, case):
    proc, needle = _missing_fmu(tmp_path, case, monkeypatch)
    _bad_input(proc, tmp_path, needle, "not found", "python -m cosim build")


# -- 5. wiring names a variable the FMU lacks -------------------------------------------------
@pytest.mark.parametrize(
    ("old", "new"),
    [
        ('variables = ["tau_X", "tau_Z", "tau_N"]', 'variables = ["tau_X", "tau_Z", "x_nope"]'),
        (
            'variables = ["T1", "T2", "T3", "T4"]',
            'variables = ["T1", "T2", "T3", "T4"]\nto_variables = ["T1", "T2", "T3", "x_nope"]',
        ),
        ('"plant.x",', '"plant.x_nope",'),
    ],
    ids=["output", "input", "record"],
)
def test_unknown_variable_is_named(tmp_path, fmu_dir, old, new):
    path = _helix_variant(tmp_path, old, new)
    _bad_input(run_cli(str(path), "--stop", "1", cwd=tmp_path), tmp_path, "x_nope")


# -- 6. step and stop options -----------------------------------------------------------------
@pytest.mark.parametrize(
    ("options", "needle"),
    [
        (["--step", "0"], "--step"),
        (["--step", "-0.01"], "--step"),
        (["--step", "nan"], "--step"),
        (["--step", "inf"], "--step"),
        (["--stop", "nan"], "--stop"),
        (["--stop", "inf"], "--stop"),
        (["--stop", "0"], "stop_time"),
        (["--stop", "-1"], "stop_time"),
        (["--step", "0.01", "--stop", "1.005"], "whole number of steps"),
        (["--step", "abc"], "--step"),
        (["--stop", "abc"], "--stop"),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else "-",
)
def test_bad_step_or_stop(tmp_path, fmu_dir, options, needle):
    _bad_input(run_cli("helix", *options, cwd=tmp_path), tmp_path, needle)


# -- 7. parameters ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        (SMC, f"{SMC}\nparameters = {{ nonexistent = 1.0 }}", "nonexistent"),
        (
            "[controllers.hybrid]\nvelocity = { neurodynamics = true }",
            "[controllers.hybrid]\nvelocity = { neurodynamics = 3.0 }",
            "neurodynamics",
        ),  # Boolean
        ("x0 = -0.5", "x0 = true", "x0"),  # Real
        ("x0 = -0.5", 'x0 = "far"', "x0"),  # Real
        ('path = "helix"', "path = 3.0", "path"),  # String
    ],
    ids=["unknown", "boolean", "real-bool", "real-string", "string"],
)
def test_bad_parameter_is_named(tmp_path, fmu_dir, old, new, needle):
    path = _helix_variant(tmp_path, old, new)
    _bad_input(run_cli(str(path), "--stop", "1", cwd=tmp_path), tmp_path, needle)


# -- 8. reserved names ------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["list", "run", "sweep"])
def test_command_is_not_a_scenario(tmp_path, name):
    _bad_input(run_cli("run", name, cwd=tmp_path), tmp_path, repr(name))


# -- 9. divergence ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def diverged(fmu_dir, tmp_path_factory):
    """helix with huge sliding gains, run for 1 s to ``div.csv``: it blows up within steps."""
    where = tmp_path_factory.mktemp("diverge")
    gains = "parameters = { k_s_u = 1e12, k_s_w = 1e12, k_s_r = 1e12 }"
    path = _helix_variant(where, SMC, f"{SMC}\n{gains}", name="diverge")
    return where, run_cli(str(path), "--stop", "1", "--out", "div.csv", cwd=where)


def test_divergence_keeps_partial_result(diverged):
    where, proc = diverged
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    line = _one_line(proc.stderr)
    match = re.search(r"diverged at t = (.+?): (\S+) = ", line)
    assert match, line
    assert "div.incomplete.csv" in line
    assert not (where / "div.csv").exists()
    assert not (where / "div.json").exists()
    partial = where / "div.incomplete.csv"
    assert partial.is_file()
    rows = partial.read_text().splitlines()
    assert rows[0].startswith("time,x,y,z,psi")
    assert match.group(2) in rows[0].split(",")
    assert 1 < len(rows) - 1 < 101  # stopped before the 1 s stop time
    last = [float(v) for v in rows[-1].split(",")]
    assert not all(map(math.isfinite, last))  # the non-finite row is kept
    meta = json.loads((where / "div.incomplete.json").read_text())
    assert meta["complete"] is False


# -- positive controls ------------------------------------------------------------------------
def test_helix_one_second(tmp_path, fmu_dir):
    proc = run_cli("helix", "--stop", "1", "--out", "out.csv", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    printed = proc.stdout.strip().splitlines()[-1]
    assert (tmp_path / printed).resolve() == (tmp_path / "out.csv").resolve()
    rows = (tmp_path / "out.csv").read_text().splitlines()
    assert len(rows) == 1 + 101
    columns = rows[0].split(",")
    assert columns[: len(HEADER)] == HEADER
    units = json.loads((tmp_path / "out.json").read_text())["units"]
    assert set(columns) <= set(units)


def test_list(tmp_path):
    proc = run_cli("list", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    names = {line.split()[0] for line in proc.stdout.splitlines() if line.strip()}
    assert {"helix", "broken-line"} <= names
    assert "invalid" not in proc.stdout


def test_version(tmp_path):
    proc = run_cli("--version", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "auv-cosim" in proc.stdout
