"""No output replaces an input or a result it did not write (issue 25, item 3): suffix rules
for ``run`` and ``export-ssp``, folders that ``sweep``, ``tune`` and ``report`` own, the
sweep's lock, and output paths that an FMU changing the working folder cannot move."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import SCENARIOS, run_cli

from cosim.base.errors import InputError
from cosim.run import folders
from faults.helpers import scenario_with


def one_line_2(done) -> str:
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    assert "Traceback" not in done.stderr
    (line,) = done.stderr.strip().splitlines()
    return line


# --- run and export-ssp: suffixes ----------------------------------------------------------


@pytest.mark.parametrize("name", ["r.toml", "r.fmu", "r.ssp", "r.ssv", "r.JSON"])
def test_run_refuses_an_output_of_another_kind(fmu_dir, tmp_path, name):
    (tmp_path / name).write_text("mine")
    line = one_line_2(run_cli("helix", "--stop", "0.05", "--out", str(tmp_path / name)))
    assert "is not a run's result; give a .csv or .parquet name" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]
    assert (tmp_path / name).read_text() == "mine"


@pytest.mark.parametrize(
    "out, fmt, message",
    [
        ("r.csv", "parquet", "--format parquet: the output"),
        ("r.dat", "parquet", "names a .dat file"),
        ("r.parquet", "csv", "--format csv: the output"),
        ("a.incomplete.csv", None, "is the name of a failed run's partial result"),
        ("a.incomplete.parquet", None, "is the name of a failed run's partial result"),
    ],
)
def test_run_refuses_a_suffix_that_does_not_fit(fmu_dir, tmp_path, out, fmt, message):
    extra = ["--format", fmt] if fmt else []
    line = one_line_2(run_cli("helix", "--stop", "0.05", "--out", str(tmp_path / out), *extra))
    assert message in line
    assert not list(tmp_path.iterdir())


def test_run_never_writes_over_a_parameter_set_it_reads(fmu_dir, tmp_path):
    """A set named without its .ssv suffix (the suffix rule does not see it)."""
    params = tmp_path / "params"
    params.write_bytes((SCENARIOS / "parameters" / "rule-based.ssv").read_bytes())
    before = params.read_bytes()
    line = one_line_2(
        run_cli("helix", "--stop", "0.05", "--parameters", str(params), "--out", str(params))
    )
    assert f"would replace the parameter set {params}, which this run reads" in line
    assert params.read_bytes() == before


@pytest.mark.parametrize("out, fmt", [("runs.v2/", "parquet"), ("x.json/", None)])
def test_a_folder_named_with_a_dot_is_a_folder(fmu_dir, tmp_path, out, fmt):
    extra = ["--format", fmt] if fmt else []
    named = f"{tmp_path / out}/"  # a Path drops the trailing slash
    done = run_cli("helix", "--stop", "0.05", "--quiet", "--out", named, *extra)
    assert done.returncode == 0, done.stderr
    suffix = ".parquet" if fmt else ".csv"
    assert (tmp_path / out / f"helix-hybrid{suffix}").is_file()


def test_suffixes_are_compared_regardless_of_case(fmu_dir, tmp_path):
    out = tmp_path / "a.CSV"
    done = run_cli("helix", "--stop", "0.05", "--quiet", "--format", "csv", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert out.read_text().startswith("time,")


def test_a_name_without_a_suffix_is_a_csv_as_before(fmu_dir, tmp_path):
    done = run_cli("helix", "--stop", "0.05", "--quiet", "--out", str(tmp_path / "plain"))
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "plain").read_text().startswith("time,x,y,z,psi")


@pytest.mark.parametrize("name", ["h.csv", "h.json", "h"])
def test_export_ssp_requires_a_ssp_name(fmu_dir, tmp_path, name):
    (tmp_path / name).write_text("an earlier result")
    line = one_line_2(run_cli("export-ssp", "helix", "--out", str(tmp_path / name)))
    assert "give a .ssp name" in line
    assert (tmp_path / name).read_text() == "an earlier result"
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_an_fmu_that_changes_the_working_folder_cannot_move_the_output(faulty_plant, tmp_path):
    shutil.copy(faulty_plant, tmp_path / "FaultyPlant.fmu")
    sc = scenario_with(
        tmp_path,
        {
            'fmu = "AUVPlant"': 'fmu = "FaultyPlant.fmu"',
            "psi0 = 0.0 }": 'psi0 = 0.0, fault = "chdir", fault_time = 0.5 }',
        },
    )
    (tmp_path / "ev").mkdir()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    done = run_cli(
        "run", str(sc), "--stop", "1", "--quiet", "--out", "ev/r.csv",
        cwd=tmp_path, process=True, env={"TMPDIR": str(elsewhere)},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "ev/r.csv"
    assert f"an FMU changed the working folder to {elsewhere}; changed back" in done.stderr
    assert (tmp_path / "ev" / "r.csv").is_file() and (tmp_path / "ev" / "r.json").is_file()
    assert not list(elsewhere.rglob("*.csv")), "the output moved with the working folder"


# --- sweep, tune and report: owned folders ---------------------------------------------------


def _campaign(tmp_path: Path) -> Path:
    path = tmp_path / "c.toml"
    path.write_text(
        f'scenario = "{SCENARIOS / "helix.toml"}"\nstop_time = 0.2\n[vary]\n'
        '"smc.k_s_u" = { values = [1.0] }\n'
    )
    return path


def test_sweep_refuses_a_folder_of_a_users_files(fmu_dir, tmp_path):
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "notes.txt").write_text("mine")
    line = one_line_2(run_cli("sweep", str(_campaign(tmp_path)), "--out", str(tmp_path / "o")))
    assert "holds files that are not a sweep's" in line
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["notes.txt"]


def test_sweep_and_tune_refuse_each_others_folders(fmu_dir, tmp_path):
    tuned = tmp_path / "tuned"
    tuned.mkdir()
    (tuned / "tune.db").write_bytes(b"an earlier tune")  # the layout of earlier versions
    (tuned / "summary.json").write_text("{}")
    line = one_line_2(run_cli("sweep", str(_campaign(tmp_path)), "--out", str(tuned)))
    assert "is a tune's folder, not a sweep's" in line
    assert (tuned / "summary.json").read_text() == "{}"
    swept = tmp_path / "swept"
    assert run_cli("sweep", str(_campaign(tmp_path)), "--out", str(swept)).returncode == 0
    assert json.loads((swept / folders.MANIFEST).read_text())["kind"] == "sweep"
    before = (swept / "summary.json").read_bytes()
    spec = SCENARIOS / "tunes" / "helix-gains.toml"
    line = one_line_2(run_cli("tune", str(spec), "--out", str(swept), "--trials", "1"))
    assert "is a sweep's folder, not a tune's" in line
    assert (swept / "summary.json").read_bytes() == before


def test_a_sweep_resumes_into_a_folder_an_earlier_version_wrote(fmu_dir, tmp_path):
    out = tmp_path / "o"
    assert run_cli("sweep", str(_campaign(tmp_path)), "--out", str(out)).returncode == 0
    (out / folders.MANIFEST).unlink()  # as earlier versions left it
    done = run_cli("sweep", str(_campaign(tmp_path)), "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "1 finished runs kept" in done.stderr
    assert (out / folders.MANIFEST).is_file()


def test_two_sweeps_of_one_folder_at_once_are_refused(fmu_dir, tmp_path):
    out = folders.claim(tmp_path / "o", "sweep")
    with folders.locked(out, "sweep"):
        line = one_line_2(run_cli("sweep", str(_campaign(tmp_path)), "--out", str(out)))
    assert line.endswith(f"{out} is in use by another sweep")
    assert not (out / "runs.jsonl").exists()


def test_report_refuses_a_folder_of_results_and_touches_no_sibling(fmu_dir, tmp_path):
    out = tmp_path / "results"
    out.mkdir()
    (out / "helix-hybrid.csv").write_text("a user's result")
    (tmp_path / ".results-old").mkdir()
    (tmp_path / ".results-old" / "keep.txt").write_text("a sibling")
    line = one_line_2(run_cli("report", "--out", str(out), "--quiet"))
    assert "holds files that are not a report's" in line
    assert (out / "helix-hybrid.csv").read_text() == "a user's result"
    assert (tmp_path / ".results-old" / "keep.txt").read_text() == "a sibling"


def test_a_report_replaces_only_its_own_names(tmp_path):
    from auv_study import report

    out = tmp_path / "report"
    out.mkdir()
    (out / "index.html").write_text("<title>auv-cosim report</title> an earlier one")
    (out / "helix").mkdir()
    (out / "helix" / "old.csv").write_text("an earlier run")
    (out / "mine.txt").write_text("a user's note")
    claimed = folders.claim(out, "report", report._earlier_report)
    staging = claimed / ".report-x"
    (staging / "helix").mkdir(parents=True)
    (staging / "helix" / "new.csv").write_text("this run")
    (staging / "index.html").write_text("the new page")
    report._move_into(staging, claimed)
    assert (out / "index.html").read_text() == "the new page"
    assert sorted(p.name for p in (out / "helix").iterdir()) == ["new.csv"]
    assert (out / "mine.txt").read_text() == "a user's note"
    assert sorted(p.name for p in staging.iterdir()) == []


def test_a_report_replaces_a_file_of_a_name_it_writes_as_a_folder(tmp_path):
    from auv_study import report

    out = folders.claim(tmp_path / "report", "report", report._earlier_report)
    (out / "helix").write_text("a file where the report writes its helix folder")
    staging = out / ".report-x"
    (staging / "helix").mkdir(parents=True)
    (staging / "helix" / "run.csv").write_text("this run")
    report._move_into(staging, out)
    assert (out / "helix" / "run.csv").read_text() == "this run"


def test_a_manifest_that_is_a_fifo_or_a_device_is_never_read(fmu_dir, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    os.mkfifo(out / folders.MANIFEST)  # opened without waiting: not a manifest
    line = one_line_2(run_cli("sweep", str(_campaign(tmp_path)), "--out", str(out)))
    assert "holds files that are not a sweep's" in line
    (out / folders.MANIFEST).unlink()
    (out / folders.MANIFEST).symlink_to("/dev/zero")
    assert folders.kind_of(out) is None


def test_claim_of_a_file_an_empty_folder_and_a_foreign_manifest(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="is a file, not a folder"):
        folders.claim(tmp_path / "f", "sweep")
    assert folders.claim(tmp_path / "empty", "sweep") == tmp_path / "empty"
    assert folders.kind_of(tmp_path / "empty") == "sweep"
    with pytest.raises(InputError, match="is a sweep's folder, not a report's"):
        folders.claim(tmp_path / "empty", "report")


def test_a_report_stopped_by_a_signal_names_only_files_that_exist(fmu_dir, tmp_path):
    out = tmp_path / "report"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim", "report", "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "TMPDIR": str(tmp_path)},
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not list(out.glob(".report-*/*/*.csv*")) and not list(out.glob(".report-*/*/.*.tmp")):
        assert time.monotonic() < deadline and proc.poll() is None, "no run started"
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err
    (line,) = err.strip().splitlines()
    assert line == "cosim: report interrupted: nothing of it is written"
    for named in re.findall(r"(/\S+)", line):
        assert Path(named.rstrip(")")).exists(), named
    assert not out.exists()  # made by this report, which wrote nothing: removed again
