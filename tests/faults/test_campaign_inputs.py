"""Sizes checked before work, tracebacks that are one line, nothing silently accepted, no
file content echoed (issue 13, families 3, 5, 6 and 7)."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pandas as pd
import pytest
from conftest import helix_text, run_cli

from cosim.run import folders
from faults.helpers import limited_address_space


def _bad(done, *needles: str) -> str:
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    assert "Traceback" not in done.stderr
    (line,) = done.stderr.strip().splitlines()
    for needle in needles:
        assert needle in line, line
    return line


@pytest.fixture
def short(tmp_path):
    (tmp_path / "h.toml").write_text(helix_text().replace("stop_time = 60.0", "stop_time = 0.1"))
    return tmp_path


def _campaign(folder, body: str):
    path = folder / "c.toml"
    path.write_text('scenario = "h.toml"\n' + body)
    return path


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        (
            'runs = 10000000\n[vary]\n"plant.x0" = { uniform = [-1, 0] }\n',
            "has 10000000 runs, more than 100000: give --max-runs 10000000",
        ),
        ('[vary]\n"plant.x0" = { range = [0, 1, 1e9] }\n', "has 1000000000 runs"),
        ('[vary]\n"plant.x0" = { uniform = [-1e308, 1.7e308] }\n', "spans more than a float"),
        (
            '[vary]\n"plant.x0" = { values = [0.0] }\n[criteria]\nrms_position_eror_after = '
            "{ max = 1.0 }\n",
            "unknown metric 'rms_position_eror_after'",
        ),
    ],
)
def test_campaigns_too_big_or_wrong_are_refused_at_once(fmu_dir, short, body, needle):
    _bad(run_cli("sweep", str(_campaign(short, body)), "--out", str(short / "o")), needle)
    assert not (short / "o").exists()  # refused before any run


def test_toml_nested_without_end_is_one_line(fmu_dir, tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 600 + "]" * 600 + "\n")
    _bad(run_cli("run", str(deep)), "nested too deeply")


@pytest.mark.slow
@pytest.mark.parametrize(
    "line",
    ["42", '{"run_id": "abc"}', '{"run_id": 7, "passed": true}', "[" * 5000],
    ids=["number", "no-passed", "bad-run-id", "deep"],
)
def test_a_runs_log_with_foreign_lines_reruns_those_runs(fmu_dir, short, line):
    spec = _campaign(short, 'runs = 2\n[vary]\n"plant.x0" = { uniform = [-1, 0] }\n')
    out = folders.claim(short / "o", "sweep")  # a sweep's own folder, its log edited
    (out / "runs.jsonl").write_text(line + "\n")
    done = run_cli("sweep", str(spec), "--out", str(out))
    assert done.returncode == 0, done.stderr
    rows = [json.loads(x) for x in (out / "runs.jsonl").read_text().splitlines()[1:]]
    assert len(rows) == 2 and all(r["passed"] for r in rows)


def test_a_runs_log_that_is_a_folder_is_one_line(fmu_dir, short):
    spec = _campaign(short, '[vary]\n"plant.x0" = { values = [0.0] }\n')
    (folders.claim(short / "o", "sweep") / "runs.jsonl").mkdir()  # in a sweep's own folder
    _bad(run_cli("sweep", str(spec), "--out", str(short / "o")), "runs.jsonl is not a file")


@pytest.mark.parametrize("kind", ["secret", "device"])
def test_a_reference_table_never_echoes_its_content_nor_reads_a_device(fmu_dir, tmp_path, kind):
    table = tmp_path / "t.csv"
    table.write_text("root:SECRET-TOKEN-1234:0:0\n")
    target = str(table) if kind == "secret" else "/dev/zero"
    scenario = tmp_path / "t.toml"
    scenario.write_text(
        helix_text().replace('path = "helix"', f'path = "table", table_file = "{target}"')
    )
    done = subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(scenario), "--stop", "0.1"]
        + ["--out", str(tmp_path / "o.csv")],
        capture_output=True, text=True, timeout=300, preexec_fn=limited_address_space,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert "SECRET-TOKEN" not in line
    if kind == "secret":
        assert "is not a CSV of numbers" in line or "lacks columns time" in line
    else:
        assert "is not a regular file" in line


def test_compare_names_a_bad_controller_once_and_runs_nothing(fmu_dir, tmp_path):
    line = _bad(
        run_cli(
            "compare",
            "helix",
            "--controllers",
            "hybrid,nosuch",
            "--out",
            str(tmp_path / "cmp"),
            "--stop",
            "0.1",
        ),
        "unknown controller 'nosuch'",
    )
    assert line.count("scenario helix") == 1 and not (tmp_path / "cmp").exists()


def test_a_plant_by_bare_name_is_looked_up_in_the_build_folder(fmu_dir, tmp_path):
    done = run_cli(
        "helix", "--plant", "AUVPlantCurrent", "--stop", "0.05", "--out", str(tmp_path / "c.csv")
    )
    assert done.returncode == 0, done.stderr
    sidecar = json.loads((tmp_path / "c.json").read_text())
    assert sidecar["fmus"]["plant"]["modelIdentifier"] == "AUVPlantCurrent"


def test_a_report_without_built_fmus_says_build_them(fmu_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_FMU_DIR", str(tmp_path / "none"))
    _bad(
        run_cli("report", "--out", str(tmp_path / "r")),
        "not found: build them (python -m cosim build",
    )
    assert not (tmp_path / "r").exists()


def test_a_run_whose_csv_would_be_huge_is_refused_before_its_first_step(fmu_dir, tmp_path):
    line = _bad(
        run_cli("helix", "--step", "1e-6", "--out", str(tmp_path / "big.csv")),
        "of 50 columns would be about 55.9 GiB, more than 10 GiB",
        "--max-output 55.9",
    )
    assert "60000001 rows" in line
    assert not list(tmp_path.iterdir())
    small = run_cli(
        "helix", "--stop", "1.0", "--max-output", "0.00001", "--out", str(tmp_path / "s.csv")
    )
    _bad(small, "more than 1e-05 GiB")


def _table_scenario(folder: Path, value: str) -> Path:
    """The helix on a reference table: x_d = 0.4 t, named by ``table_file = value``."""
    folder.mkdir(parents=True, exist_ok=True)
    t = [0.5 * i for i in range(41)]
    rows = [f"{s},{0.4 * s},0,0,0,0.4,0,0" for s in t]
    (folder / "line.csv").write_text("time,x_d,y_d,z_d,psi_d,u_d,w_d,r_d\n" + "\n".join(rows))
    scenario = folder / "t.toml"
    scenario.write_text(
        helix_text().replace('path = "helix"', f'path = "table", table_file = {value}')
    )
    return scenario


def test_a_file_parameter_below_the_scenarios_folder_is_read_from_there(fmu_dir, tmp_path):
    scenario = _table_scenario(tmp_path / "case", '{ file = "line.csv" }')
    elsewhere = tmp_path / "elsewhere"  # the working folder does not matter
    elsewhere.mkdir()
    out = tmp_path / "t.csv"
    done = run_cli("run", str(scenario), "--stop", "10", "--out", str(out), cwd=elsewhere)
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(out)
    at = table[table.time.between(4.99, 5.01)]
    assert at["x_d"].iloc[0] == pytest.approx(2.0, abs=0.4 * 0.01 * 1.01)  # within a step


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ('{ file = "../outside.csv" }', "is outside the scenario's folder"),
        ('{ file = "/etc/hostname" }', "is outside the scenario's folder"),
        ('{ file = "link.csv" }', "is outside the scenario's folder"),
        ('{ file = "absent.csv" }', "not found in the scenario's folder"),
        ("{ file = 3 }", "must be a non-empty string"),
    ],
    ids=["parent", "absolute", "link-out", "absent", "not-text"],
)
def test_a_file_parameter_out_of_the_scenarios_folder_is_refused(fmu_dir, tmp_path, value, message):
    (tmp_path / "outside.csv").write_text("time\n")
    scenario = _table_scenario(tmp_path / "case", value)
    (tmp_path / "case" / "link.csv").symlink_to(tmp_path / "outside.csv")
    line = _bad(run_cli("run", str(scenario), "--stop", "1", "--out", str(tmp_path / "t.csv")))
    assert message in line and "reference.parameters.table_file" in line
    assert not (tmp_path / "t.csv").exists()


def test_a_file_parameter_of_a_base_is_read_from_the_bases_folder(fmu_dir, tmp_path, monkeypatch):
    base = _table_scenario(tmp_path / "other", '{ file = "line.csv" }')
    base.rename(base.with_name("_line-base.toml"))
    monkeypatch.setenv("COSIM_SCENARIO_DIR", str(tmp_path / "other"))
    child = tmp_path / "case" / "child.toml"
    child.parent.mkdir()
    child.write_text('base = "_line-base.toml"\nname = "child"\n')
    (child.parent / "line.csv").write_text("time,x_d\n0,0\n")  # not this one
    out = tmp_path / "t.csv"
    done = run_cli("run", str(child), "--stop", "10", "--out", str(out))
    assert done.returncode == 0, done.stderr
    at = pd.read_csv(out).set_index("time").loc[5.0]
    assert at["x_d"] == pytest.approx(2.0, abs=0.4 * 0.01 * 1.01)


def test_an_ssp_archive_carries_the_files_its_parameters_name(fmu_dir, tmp_path):
    """The table goes into the archive (resources/files/, by content) and the archive runs
    where the table is gone, like the scenario did."""
    scenario = _table_scenario(tmp_path / "case", '{ file = "line.csv" }')
    ssp = tmp_path / "t.ssp"
    assert run_cli("export-ssp", str(scenario), "--out", str(ssp)).returncode == 0
    direct = tmp_path / "direct.csv"
    assert run_cli("run", str(scenario), "--stop", "5", "--out", str(direct)).returncode == 0
    (tmp_path / "case" / "line.csv").unlink()
    archived = tmp_path / "archived.csv"
    done = run_cli("run", str(ssp), "--stop", "5", "--out", str(archived))
    assert done.returncode == 0, done.stderr
    assert pd.read_csv(archived).equals(pd.read_csv(direct))
    names = zipfile.ZipFile(ssp).namelist()
    assert any(n.startswith("resources/files/") and n.endswith("-line.csv") for n in names)
    assert (
        str(tmp_path)
        not in zipfile.ZipFile(ssp).read("resources/parameters/reference.ssv").decode()
    )
