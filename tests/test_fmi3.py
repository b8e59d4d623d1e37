"""FMI 3.0: the same wrappers built with pythonfmu3, run alone, mixed with FMI 2.0 and in
one process with their FMI 2.0 twins; what the master cannot run is one line, exit 2."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import MODEL_IDS, ROOT, SCENARIOS, helix_text, run_cli
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from cosim.interop.engines import run_ecos, run_libcosim


def _csv(done, path: Path) -> pd.DataFrame:
    assert done.returncode == 0, done.stderr
    return pd.read_csv(path)


def _run(tmp_path: Path, name: str, *args: str) -> pd.DataFrame:
    out = tmp_path / f"{name}.csv"
    return _csv(run_cli("run", *args, "--out", str(out)), out)


def _deviation(a: pd.DataFrame, b: pd.DataFrame) -> float:
    assert list(a.columns) == list(b.columns) and a.shape == b.shape
    return float(np.nanmax(np.abs(a.to_numpy() - b.to_numpy())))


def _rewritten(fmu: Path, out: Path, change) -> Path:
    """A copy of ``fmu`` whose model description is ``change(text)``."""
    with zipfile.ZipFile(fmu) as archive:
        entries = {n: archive.read(n) for n in archive.namelist()}
    entries["modelDescription.xml"] = change(entries["modelDescription.xml"].decode()).encode()
    with zipfile.ZipFile(out, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    return out


# ----------------------------------------------------------------------------- build --
def test_both_targets_build_every_fmu_from_the_same_rows(fmu_dir, fmu3_dir):
    for model_id in MODEL_IDS:
        two = read_model_description(str(fmu_dir / f"{model_id}.fmu"))
        three = read_model_description(str(fmu3_dir / f"{model_id}.fmu"))
        assert (two.fmiVersion, three.fmiVersion) == ("2.0", "3.0")
        assert three.coSimulation.modelIdentifier == model_id
        assert three.coSimulation.canGetAndSetFMUstate
        assert three.coSimulation.canSerializeFMUstate
        rows3 = {v.name: v for v in three.modelVariables}
        assert rows3.pop("time").causality == "independent"  # FMI 3.0's, after the rows
        assert list(rows3) == [v.name for v in two.modelVariables]
        for v in two.modelVariables:
            w = rows3[v.name]
            assert (w.valueReference, w.causality, w.variability) == (
                v.valueReference,
                v.causality,
                v.variability,
            )
            assert w.type == {"Real": "Float64"}.get(v.type, v.type)
            assert (w.unit, w.start, w.min, w.max) == (v.unit, v.start, v.min, v.max)
        units = {u.name for u in three.unitDefinitions}
        assert {v.unit for v in three.modelVariables if v.unit} <= units
    contract2 = json.loads((fmu_dir / "contracts.json").read_text())
    assert json.loads((fmu3_dir / "contracts.json").read_text()) == contract2


@pytest.mark.parametrize("model_id", MODEL_IDS)
def test_fmpy_validate_is_clean(fmu3_dir, model_id):
    assert validate_fmu(str(fmu3_dir / f"{model_id}.fmu")) == []


def test_cosim_check_honours_the_contracts(fmu3_dir):
    for role, model_id in (("plant", "AUVPlant"), ("velocity", "NeuroVelocityController")):
        done = run_cli("check", str(fmu3_dir / f"{model_id}.fmu"), "--role", role)
        assert done.returncode == 0, done.stderr
        assert "honours the" in done.stdout


# --------------------------------------------------------------------- equal runs --
@pytest.mark.parametrize("scenario", ["helix", "broken-line"])
@pytest.mark.parametrize("controller", ["hybrid", "backstepping"])
def test_fmi3_runs_equal_fmi2_runs(fmu_dir, fmu3_dir, tmp_path, scenario, controller):
    common = (scenario, "--controller", controller)
    two = _run(tmp_path, "two", *common)
    three = _run(tmp_path, "three", *common, "--fmu-dir", str(fmu3_dir))
    assert _deviation(two, three) == 0.0  # the issue asks 1e-12: they are the same
    assert float(three["x"].abs().max()) > 0.5  # the vehicle moved
    meta = json.loads((tmp_path / "three.json").read_text())
    assert {f["fmiVersion"] for f in meta["fmus"].values()} == {"3.0"}


def test_a_mixed_scenario_equals_the_fmi2_run(fmu_dir, fmu3_dir, tmp_path):
    two = _run(tmp_path, "two", "helix")
    mixed = _run(
        tmp_path,
        "mixed",
        "helix",
        *("--replace", f"plant={fmu3_dir / 'AUVPlant.fmu'}"),
        *("--replace", f"smc={fmu3_dir / 'AdaptiveSMC.fmu'}"),
    )
    assert _deviation(two, mixed) == 0.0
    meta = json.loads((tmp_path / "mixed.json").read_text())["fmus"]
    versions = {name: f["fmiVersion"] for name, f in meta.items()}
    assert versions == {
        "reference": "2.0",
        "velocity": "2.0",
        "smc": "3.0",
        "allocation": "2.0",
        "plant": "3.0",
    }


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["helix-current-step", "helix-thruster-loss"])
def test_events_act_on_fmi3_fmus_as_on_fmi2_ones(fmu_dir, fmu3_dir, tmp_path, scenario):
    """Events on a parameter and on an unconnected input (read back, then set)."""
    two = _run(tmp_path, "two", scenario)
    three = _run(tmp_path, "three", scenario, "--fmu-dir", str(fmu3_dir))
    assert _deviation(two, three) == 0.0
    applied = json.loads((tmp_path / "three.json").read_text())["events"]
    assert applied and all("applied_at" in e for e in applied)


def test_fmi3_integer_values_are_checked_against_their_type():
    """The master sets FMI 3.0 integers through C types that would wrap a value out of
    range (300 as a UInt8 is 44): such values are refused."""
    from fmpy.model_description import ModelVariable

    from cosim.base.errors import InputError
    from cosim.run.checks import coerce_value

    assert coerce_value(ModelVariable(name="n", type="UInt8"), 255, "n") == 255
    for kind, value in (("UInt8", 300), ("UInt8", -1), ("Int16", 40000), ("Int32", 2**31)):
        with pytest.raises(InputError, match=f"is an {kind}: give"):
            coerce_value(ModelVariable(name="n", type=kind), value, "n")


def _twin_scenario(folder: Path, fmu3_dir: Path) -> Path:
    """The helix with a second plant, the FMI 3.0 build of the same AUVPlant, fed the same
    thrust commands: both libraries and both Python modules live in one process."""
    (folder / "fmi3").mkdir(exist_ok=True)
    shutil.copy(fmu3_dir / "AUVPlant.fmu", folder / "fmi3" / "AUVPlant.fmu")
    text = helix_text() + (
        '\n[components.plant3]\nfmu = "fmi3/AUVPlant.fmu"\n'
        "parameters = { x0 = -0.5, y0 = 0.5, z0 = 0.0, psi0 = 0.0 }\n\n"
        '[[connections]]\nfrom = "allocation"\nto = "plant3"\n'
        'variables = ["T1", "T2", "T3", "T4"]\n'
    )
    path = folder / "twins.toml"
    path.write_text(text)
    return path


def test_fmi2_and_fmi3_builds_of_one_model_run_side_by_side(fmu_dir, fmu3_dir, tmp_path):
    table = _run(tmp_path, "twins", str(_twin_scenario(tmp_path, fmu3_dir)))
    for var in ("x", "y", "z", "psi", "u", "w", "r"):
        assert np.array_equal(table[f"plant.{var}"], table[f"plant3.{var}"]), var
    assert float(table["plant.x"].abs().max()) > 0.5


@pytest.mark.parametrize("fmi3_first", [False, True])
def test_a_foreign_fmi3_script_named_like_a_loaded_fmi2_one_is_refused(
    fmu_dir, fmu3_dir, tmp_path, fmi3_first
):
    """An FMI 3.0 FMU whose slave script has the module name of the FMI 2.0 AUVPlant's,
    with other code: pythonfmu3 would import the FMI 2.0 module (and its Fmi2Slave class);
    in the other order pythonfmu would run its script in the FMI 3.0 module."""
    with zipfile.ZipFile(fmu_dir / "AUVPlant.fmu") as archive:
        stem2 = archive.read("resources/slavemodule.txt").decode().strip()
    source, target = fmu3_dir / "AUVPlant.fmu", tmp_path / "fmi3" / "AUVPlant.fmu"
    target.parent.mkdir()
    with zipfile.ZipFile(source) as archive, zipfile.ZipFile(target, "w") as out:
        stem3 = archive.read("resources/slavemodule.txt").decode().strip()
        for name in archive.namelist():
            data = archive.read(name)
            if name == "resources/slavemodule.txt":
                data = stem2.encode()
            out.writestr(name.replace(f"resources/{stem3}.py", f"resources/{stem2}.py"), data)
    text = helix_text()
    if fmi3_first:  # the FMI 3.0 plant is instantiated first, then the FMI 2.0 one
        text = text.replace("[components.reference]", _plant3_table() + "[components.reference]")
    else:
        text += _plant3_table()
    text += '\n[[connections]]\nfrom = "allocation"\nto = "plant3"\nvariables = ["T1"]\n'
    (tmp_path / "clash.toml").write_text(text)
    done = run_cli("run", str(tmp_path / "clash.toml"), "--out", str(tmp_path / "o.csv"))
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert "slave script" in done.stderr and "pythonfmu3 imports it once" in done.stderr
    assert not (tmp_path / "o.csv").exists()


def _plant3_table() -> str:
    return '\n[components.plant3]\nfmu = "fmi3/AUVPlant.fmu"\n\n'


# ------------------------------------------------------------------ other commands --
def test_export_ssp_carries_fmi3_fmus_and_runs_them_back(fmu_dir, fmu3_dir, tmp_path):
    archive = tmp_path / "helix3.ssp"
    done = run_cli("export-ssp", "helix", "--fmu-dir", str(fmu3_dir), "--out", str(archive))
    assert done.returncode == 0, done.stderr
    with zipfile.ZipFile(archive) as ssp:
        with ssp.open("resources/AUVPlant.fmu") as inner, zipfile.ZipFile(inner) as fmu:
            assert b'fmiVersion="3.0"' in fmu.read("modelDescription.xml")
    back = _run(tmp_path, "back", str(archive), "--stop", "10")
    direct = _run(tmp_path, "direct", "helix", "--stop", "10")
    assert _deviation(back, direct) == 0.0


@pytest.mark.slow
def test_sweep_and_tune_accept_the_fmi3_builds(fmu_dir, fmu3_dir, tmp_path):
    campaign = SCENARIOS / "campaigns" / "helix-monte-carlo.toml"
    tables = {}
    for name, extra in (("two", []), ("three", ["--fmu-dir", str(fmu3_dir)])):
        out = tmp_path / name
        done = run_cli("sweep", str(campaign), "--out", str(out), "--runs", "3", *extra)
        assert done.returncode == 0, done.stderr
        tables[name] = pd.read_csv(out / "table.csv").drop(columns=["wall_time"])
    # the inputs' fingerprint covers the FMU files, which differ; every metric is the same
    assert (tables["three"].fingerprint != tables["two"].fingerprint).all()
    assert (
        tables["three"]
        .drop(columns="fingerprint")
        .equals(tables["two"].drop(columns="fingerprint"))
    )
    spec = tmp_path / "tune.toml"
    spec.write_text(
        'scenarios = ["helix"]\ncontrollers = ["hybrid"]\nstop_time = 2.0\ntrials = 2\n'
        'seed = 1\n[search]\n"velocity.k_v" = { uniform = [0.5, 2.0] }\n'
        '[objective]\nmetric = "final_position_error"\n'
    )
    done = run_cli(
        "tune", str(spec), "--out", str(tmp_path / "t"), "--quiet", "--fmu-dir", str(fmu3_dir)
    )
    assert done.returncode == 0, done.stderr
    assert len(pd.read_csv(tmp_path / "t" / "trials.csv")) == 2


def test_an_fmu_dir_that_is_not_there_is_one_line(fmu_dir, tmp_path):
    done = run_cli("run", "helix", "--fmu-dir", str(tmp_path / "none"))
    assert done.returncode == 2
    assert done.stderr.strip() == f"cosim: error: --fmu-dir {tmp_path / 'none'}: no such folder"


# ------------------------------------------------------------------ other engines --
@pytest.mark.slow
def test_ecos_runs_the_fmi3_builds_as_it_runs_the_fmi2_ones(fmu_dir, fmu3_dir, tmp_path):
    path = tmp_path / "helix.toml"
    path.write_text(helix_text())
    two = run_ecos(path, stop=10.0)
    scenario3 = tmp_path / "three" / "helix.toml"  # beside the FMI 3.0 builds
    scenario3.parent.mkdir()
    text = helix_text()
    for model_id in MODEL_IDS:
        if f'fmu = "{model_id}"' in text:
            shutil.copy(fmu3_dir / f"{model_id}.fmu", scenario3.parent)
            text = text.replace(f'fmu = "{model_id}"', f'fmu = "{model_id}.fmu"')
    scenario3.write_text(text)
    three = run_ecos(scenario3, stop=10.0)
    assert _deviation(two, three) == 0.0


@pytest.mark.parametrize("model_id", ["AUVPlant", "ReferenceTrajectory"])
def test_fmpy_simulate_fmu_runs_the_fmi3_builds_as_the_fmi2_ones(fmu_dir, fmu3_dir, model_id):
    """fmpy's own fixed-step loop, on one FMU alone (inputs held at their start values)."""
    start = {"T1": 0.6, "T2": 0.4, "T3": -0.3, "T4": -0.3} if model_id == "AUVPlant" else {}
    runs = [
        simulate_fmu(
            str(folder / f"{model_id}.fmu"),
            stop_time=5.0,
            step_size=0.01,
            output_interval=0.01,
            start_values=start,
            fmi_type="CoSimulation",
        )
        for folder in (fmu_dir, fmu3_dir)
    ]
    assert runs[0].dtype.names == runs[1].dtype.names and len(runs[0]) == 501
    for name in runs[0].dtype.names:
        assert np.array_equal(runs[0][name], runs[1][name]), name
    moved = runs[1][runs[1].dtype.names[1]]
    assert np.ptp(moved) > 0.1


def test_libcosim_refuses_fmi3_fmus_before_loading_them(fmu3_dir, tmp_path):
    from cosim.base import errors

    with pytest.raises(errors.InputError, match="libcosim runs FMI 1.0 and 2.0 FMUs only"):
        run_libcosim("helix", replace={"plant": fmu3_dir / "AUVPlant.fmu"}, stop=1.0)


# --------------------------------------------------------------------- bad input --
_SCHEDULED = '<ScheduledExecution modelIdentifier="AUVPlant"/>'


def _only(element: str):
    def change(text: str) -> str:
        start = text.index("<CoSimulation")
        end = text.index("/>", start) + 2
        return text[:start] + element + text[end:]

    return change


def _variable(element: str):
    return lambda text: text.replace("</ModelVariables>", element + "</ModelVariables>")


BAD = {
    "scheduled": (_only(_SCHEDULED), "offers only Scheduled Execution"),
    "clock": (
        _variable(
            '<Clock name="tick" valueReference="900" causality="input" variability="discrete"/>'
        ),
        "declares clocks (tick): they need event mode",
    ),
    "clocked": (
        _variable(
            '<Clock name="tick" valueReference="900" causality="input" variability="discrete"/>'
            '<Float64 name="sampled" valueReference="901" causality="output" '
            'variability="discrete" clocks="900"/>'
        ),
        "declares clocks (tick, sampled)",
    ),
    "array": (
        _variable(
            '<Float64 name="gains" valueReference="900" causality="parameter" '
            'variability="fixed" start="1 2 3"><Dimension start="3"/></Float64>'
        ),
        "declares arrays (gains); the master exchanges scalars only",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_what_the_master_cannot_run_is_one_line_and_exit_2(fmu_dir, fmu3_dir, tmp_path, case):
    change, needle = BAD[case]
    bad = _rewritten(fmu3_dir / "AUVPlant.fmu", tmp_path / "bad.fmu", change)
    for args in (
        ("run", "helix", "--replace", f"plant={bad}", "--out", str(tmp_path / "o.csv")),
        ("check", str(bad), "--role", "plant", "--contract", str(fmu_dir / "contracts.json")),
    ):
        done = run_cli(*args)
        assert done.returncode == 2, (args, done.stderr)
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1, done.stderr
        assert "is FMI 3.0 but" in lines[0] and needle in lines[0], lines[0]
    assert not (tmp_path / "o.csv").exists()


def test_a_run_from_another_start_time_equals_fmi2_from_its_first_step(fmu_dir, fmu3_dir, tmp_path):
    """pythonfmu3 0.3.4 passes no start time to Python: the FMI 3.0 builds learn it from the
    first step, so at t0 the reference's outputs are those of t = 0 (docs/fmi3.md). With
    Gauss-Seidel the reference steps before anyone reads it again: from t1 on the runs are
    the same."""
    path = tmp_path / "late.toml"
    path.write_text(helix_text().replace("stop_time = 60.0", "start_time = 2.0\nstop_time = 12.0"))
    two = _run(tmp_path, "two", str(path))
    three = _run(tmp_path, "three", str(path), "--fmu-dir", str(fmu3_dir))
    assert two.time.iloc[0] == three.time.iloc[0] == 2.0
    assert _deviation(two.iloc[1:], three.iloc[1:]) == 0.0
    assert three.psi_d.iloc[0] == 0.0 and two.psi_d.iloc[0] == pytest.approx(1.0)


@pytest.mark.parametrize("version", ["2", "3"])
def test_a_step_asking_to_end_the_simulation_ends_the_run_normally(version, tmp_path):
    """FMI 3.0's ``terminateSimulation`` from the step to 0.05 (completed): the last row is
    0.05. FMI 2.0's ``fmi2Discard`` with ``fmi2Terminated`` from pythonfmu (the step not
    taken, its last successful time 0.04): the last row is 0.04. Exit 0, one line."""
    script = Path(__file__).parent / "probes" / "quitter.py"
    subprocess.run(
        [sys.executable, str(ROOT / "build.py"), "--script", str(script), "--model-id"]
        + ["Quitter", "--fmi-version", version, "--out", str(tmp_path)],
        check=True,
        capture_output=True,
    )
    path = tmp_path / "quit.toml"
    path.write_text(
        'name = "quit"\nstop_time = 1.0\nstep_size = 0.01\n'
        '[components.q]\nfmu = "Quitter.fmu"\nparameters = { quit_at = 0.05 }\n'
    )
    done = run_cli("run", str(path), "--out", str(tmp_path / "o.csv"), "--quiet")
    assert done.returncode == 0, done.stderr
    last = 0.05 if version == "3" else 0.04
    how = (
        "in its step to t = 0.05 (fmi3DoStep returned terminateSimulation = true)"
        if version == "3"
        else "without completing its step from t = 0.04 (fmi2DoStep returned fmi2Discard "
        "with fmi2Terminated)"
    )
    assert done.stderr.strip() == f"q asked to end the run {how}: the run ended there, normally"
    rows = pd.read_csv(tmp_path / "o.csv")
    assert rows.time.iloc[-1] == pytest.approx(last) and len(rows) == round(last / 0.01) + 1
    sidecar = json.loads((tmp_path / "o.json").read_text())
    assert sidecar["complete"] is True and sidecar["rows"] == len(rows)
    assert sidecar["ended_early"]["component"] == "q"
    assert sidecar["ended_early"]["time"] == pytest.approx(last)
    assert sidecar["ended_early"]["step_completed"] is (version == "3")
    assert not (tmp_path / "o.incomplete.csv").exists()


def test_of_two_fmus_asking_in_one_step_the_one_that_did_not_complete_it_counts(tmp_path):
    """q3 (FMI 3.0) completes its step to 0.05 and asks; q2 (FMI 2.0, after it) asks without
    taking the step: no component's 0.05 is recorded, the run ends at 0.04."""
    script = Path(__file__).parent / "probes" / "quitter.py"
    for version in ("2", "3"):
        subprocess.run(
            [sys.executable, str(ROOT / "build.py"), "--script", str(script), "--model-id"]
            + ["Quitter", "--fmi-version", version, "--out", str(tmp_path / version)],
            check=True,
            capture_output=True,
        )
    path = tmp_path / "both.toml"
    path.write_text(
        "stop_time = 1.0\nstep_size = 0.01\n"
        '[components.q3]\nfmu = "3/Quitter.fmu"\nparameters = { quit_at = 0.05 }\n'
        '[components.q2]\nfmu = "2/Quitter.fmu"\nparameters = { quit_at = 0.05 }\n'
    )
    done = run_cli("run", str(path), "--out", str(tmp_path / "o.csv"), "--quiet")
    assert done.returncode == 0, done.stderr
    assert done.stderr.startswith("q2 asked to end the run without completing its step from")
    assert pd.read_csv(tmp_path / "o.csv").time.iloc[-1] == pytest.approx(0.04)
