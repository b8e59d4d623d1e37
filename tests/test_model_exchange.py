"""Model Exchange components: FMUs the master integrates itself (cosim.fmi.model_exchange).

Without connected inputs a Model Exchange component is FMPy's ``simulateME`` call for call,
so on the Modelica Reference FMUs (C, built with their CMake) the run must equal
``fmpy.simulate_fmu(..., fmi_type="ModelExchange")`` bit for bit: VanDerPol (stiff-ish, no
events) and BouncingBall (state events), FMI 2.0 and 3.0. With inputs (the foreign plant in
a closed loop) the accuracy is stated in docs/own-plant.md and checked in test_names.py.
"""

from __future__ import annotations

import json
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import run_cli
from fmpy import simulate_fmu

from cosim import api

HERE = Path(__file__).parent / "reference_fmus"
#: model -> (stop time, step) of its reference result
MODELS = {"VanDerPol": (20.0, 0.01), "BouncingBall": (3.0, 0.01), "Dahlquist": (10.0, 0.1)}


def _scenario(folder: Path, version: str, model: str, component: str = "") -> Path:
    fmu = folder / f"{model}.fmu"
    fmu.write_bytes((HERE / version / f"{model}.fmu").read_bytes())
    stop, step = MODELS[model]
    path = folder / f"{model}.toml"
    path.write_text(
        f'stop_time = {stop!r}\nstep_size = {step!r}\n[components.m]\nfmu = "{model}.fmu"\n'
        + (component or 'interface = "model-exchange"\n')
    )
    return path


def _fmpy(fmu: Path, model: str, **options) -> np.ndarray:
    stop, step = MODELS[model]
    return simulate_fmu(
        str(fmu),
        fmi_type="ModelExchange",
        stop_time=stop,
        output_interval=step,
        step_size=step,
        record_events=False,
        **options,
    )


@pytest.mark.parametrize("version", ("2.0", "3.0"))
@pytest.mark.parametrize("model", sorted(MODELS))
def test_without_inputs_a_model_exchange_fmu_equals_fmpy_bit_for_bit(version, model, tmp_path):
    out, warnings = api.run_to_csv(_scenario(tmp_path, version, model), tmp_path / "o.csv")
    ours = np.genfromtxt(out, delimiter=",", names=True)
    theirs = _fmpy(tmp_path / f"{model}.fmu", model)
    assert warnings == []
    assert len(ours) == len(theirs) == round(MODELS[model][0] / MODELS[model][1]) + 1
    assert np.array_equal(ours["time"], theirs["time"])
    compared = [n for n in theirs.dtype.names if n != "time"]
    assert compared and set(compared) <= set(ours.dtype.names)
    for name in compared:
        assert np.array_equal(ours[name], theirs[name].astype(float)), name
    sidecar = json.loads(out.with_suffix(".json").read_text())
    assert sidecar["fmus"]["m"]["interface"] == "model-exchange"
    assert sidecar["fmus"]["m"]["solver"] == {"method": "cvode", "relative_tolerance": 1e-5}


def test_the_relative_tolerance_is_the_scenarios_and_matches_fmpys(tmp_path):
    sc = _scenario(
        tmp_path,
        "2.0",
        "VanDerPol",
        'interface = "model-exchange"\nsolver = { method = "cvode", relative_tolerance = 1e-8 }\n',
    )
    out, _ = api.run_to_csv(sc, tmp_path / "o.csv")
    ours = np.genfromtxt(out, delimiter=",", names=True)
    theirs = _fmpy(tmp_path / "VanDerPol.fmu", "VanDerPol", relative_tolerance=1e-8)
    default = _fmpy(tmp_path / "VanDerPol.fmu", "VanDerPol")
    assert np.array_equal(ours["x0"], theirs["x0"])
    assert not np.array_equal(ours["x0"], default["x0"])  # the tolerance did change it


def test_bouncing_ball_events_are_found_and_each_bounce_restarts_the_solver(tmp_path):
    """The ball bounces (h crosses 0, v changes sign) in both FMI versions alike."""
    runs = []
    for version in ("2.0", "3.0"):
        folder = tmp_path / version
        folder.mkdir()
        out, _ = api.run_to_csv(_scenario(folder, version, "BouncingBall"), folder / "o.csv")
        runs.append(np.genfromtxt(out, delimiter=",", names=True))
    for run in runs:
        bounces = np.flatnonzero((run["v"][:-1] < 0) & (run["v"][1:] > 0))
        assert len(bounces) >= 3
        assert run["h"].min() > -1e-3  # the state event is located, not stepped over
    assert np.array_equal(runs[0]["h"], runs[1]["h"])


@pytest.mark.parametrize("method,bound", [("rk4", 1e-9), ("euler", 2e-2)])
def test_a_fixed_step_method_integrates_to_its_order(method, bound, tmp_path):
    """Dahlquist (x' = -k x, k = 1, x(0) = 1) at 0.1 s: RK4's error ~1e-7, Euler's ~2e-2,
    against the exact exp(-t)."""
    sc = _scenario(
        tmp_path,
        "2.0",
        "Dahlquist",
        f'interface = "model-exchange"\nsolver = {{ method = "{method}", step = 0.01 }}\n',
    )
    out, _ = api.run_to_csv(sc, tmp_path / "o.csv")
    run = np.genfromtxt(out, delimiter=",", names=True)
    error = np.abs(run["x"] - np.exp(-run["time"])).max()
    assert error < bound
    assert error > bound / 1e3  # and it is that method: not exact
    sidecar = json.loads(out.with_suffix(".json").read_text())
    assert sidecar["fmus"]["m"]["solver"] == {"method": method, "step": 0.01}


def test_an_fmu_offering_both_runs_as_co_simulation_unless_told(tmp_path):
    sc = _scenario(tmp_path, "2.0", "VanDerPol", "\n")
    out, _ = api.run_to_csv(sc, tmp_path / "o.csv")
    assert json.loads(out.with_suffix(".json").read_text())["fmus"]["m"]["interface"] == (
        "co-simulation"
    )


_CO_SIMULATION = re.compile(r"<CoSimulation\b[^>]*/>|<CoSimulation\b.*?</CoSimulation>", re.S)


def _me_only(source: Path, out: Path, replacement: str = "") -> Path:
    """``source`` with its <CoSimulation> element replaced in its model description."""
    with zipfile.ZipFile(source) as archive:
        entries = {n: archive.read(n) for n in archive.namelist()}
    text = entries["modelDescription.xml"].decode()
    entries["modelDescription.xml"] = _CO_SIMULATION.sub(replacement, text, count=1).encode()
    with zipfile.ZipFile(out, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    return out


@pytest.mark.parametrize("version", ("2.0", "3.0"))
def test_an_fmu_offering_only_model_exchange_runs_as_such(version, tmp_path):
    _me_only(HERE / version / "VanDerPol.fmu", tmp_path / "VanDerPol.fmu")
    path = tmp_path / "v.toml"
    path.write_text('stop_time = 2.0\nstep_size = 0.01\n[components.m]\nfmu = "VanDerPol.fmu"\n')
    out, _ = api.run_to_csv(path, tmp_path / "o.csv")
    ours = np.genfromtxt(out, delimiter=",", names=True)
    theirs = simulate_fmu(
        str(tmp_path / "VanDerPol.fmu"), stop_time=2.0, output_interval=0.01, step_size=0.01
    )
    assert np.array_equal(ours["x0"], theirs["x0"])


BAD_SOLVERS = {
    'solver = { method = "dopri" }': "solver.method must be one of 'cvode', 'euler', 'rk4'",
    'solver = { method = "cvode", step = 0.1 }': "unknown key 'step' for method 'cvode'",
    'solver = { method = "rk4", relative_tolerance = 1e-6 }': "unknown key 'relative_tolerance'",
    "solver = { relative_tolerance = 0 }": "relative_tolerance must be a number in (0, 1)",
    'solver = { relative_tolerance = "tight" }': "relative_tolerance must be a number in (0, 1)",
    'solver = { method = "euler", step = -1 }': "step must be a positive number of seconds",
    'solver = { method = "euler", step = 0.003 }': "solver step 0.003 does not divide",
    'solver = { method = "rk4", step = 1e-12 }': "makes 2e+13 fixed steps, more than 1e+09",
    'solver = "cvode"': "solver must be a table",
    'interface = "scheduled-execution"': "interface must be one of",
}


@pytest.mark.parametrize("line", sorted(BAD_SOLVERS))
def test_a_bad_interface_or_solver_is_one_line_and_exit_2(line, tmp_path):
    sc = _scenario(tmp_path, "2.0", "VanDerPol", f'interface = "model-exchange"\n{line}\n')
    if line.startswith("interface"):
        sc.write_text(sc.read_text().replace('interface = "model-exchange"\n', ""))
    done = run_cli("run", str(sc), "--out", str(tmp_path / "o.csv"))
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and BAD_SOLVERS[line] in done.stderr, done.stderr
    assert not (tmp_path / "o.csv").exists()


def test_asking_for_an_interface_the_fmu_lacks_is_one_line_and_exit_2(tmp_path):
    _me_only(HERE / "2.0" / "VanDerPol.fmu", tmp_path / "VanDerPol.fmu")
    path = tmp_path / "v.toml"
    path.write_text(
        'stop_time = 2.0\nstep_size = 0.01\n[components.m]\nfmu = "VanDerPol.fmu"\n'
        'interface = "co-simulation"\n'
    )
    done = run_cli("run", str(path), "--out", str(tmp_path / "o.csv"))
    assert done.returncode == 2
    assert "offers no co-simulation interface (it offers: model-exchange)" in done.stderr
    assert done.stderr.count("\n") == 1


def test_a_library_without_the_model_exchange_functions_is_one_line_and_exit_2(fmu_dir, tmp_path):
    """A pythonfmu FMU whose description claims Model Exchange: its library has none of it."""
    bad = _me_only(
        fmu_dir / "AUVPlant.fmu",
        tmp_path / "bad.fmu",
        '<ModelExchange modelIdentifier="AUVPlant"/>',
    )
    done = run_cli("run", "helix", "--replace", f"plant={bad}", "--out", str(tmp_path / "o.csv"))
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1
    assert "its library cannot serve its model-exchange interface: it lacks fmi2" in done.stderr
    assert not (tmp_path / "o.csv").exists()


def test_a_model_that_cannot_be_integrated_fails_in_one_line_with_exit_1(foreign_plants, tmp_path):
    """A plant of zero surge inertia: its derivative is infinite, CVode gives up."""
    done = run_cli(
        "run",
        "helix",
        "--plant",
        str(foreign_plants["me2"]),
        "--names",
        f"plant={Path(__file__).parent / 'foreign_plant' / 'names.toml'}",
        "--set",
        "plant.m11=0",
        "--stop",
        "2",
        "--out",
        str(tmp_path / "o.csv"),
        process=True,
    )
    assert done.returncode == 1, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert lines[0].startswith("cosim: error: plant: CVode failed (flag -4): At t = 0")
    assert done.stdout == ""
    assert not (tmp_path / "o.csv").exists()


@pytest.mark.parametrize("version", ("2.0", "3.0"))
def test_input_tables_drive_a_model_exchange_fmu_as_fmpy_does(version, tmp_path):
    """Feedthrough (every type, discrete and continuous inputs, an event in the table) as
    Model Exchange: equal to FMPy's simulate_fmu(..., fmi_type="ModelExchange", input=...)."""
    from test_reference_fmus import _feedthrough_table, _fmpy_input, scenario

    table = _feedthrough_table(version, tmp_path)
    sc = scenario(
        tmp_path,
        version,
        "Feedthrough",
        'interface = "model-exchange"\n\n[[inputs]]\nfile = "in.csv"\nto = "m"\n',
    )
    out, _ = api.run_to_csv(sc, tmp_path / "o.parquet")
    ours = pq.read_table(out).to_pandas()
    fmu = tmp_path / "Feedthrough.fmu"
    theirs = simulate_fmu(
        str(fmu),
        fmi_type="ModelExchange",
        stop_time=2.0,
        output_interval=0.1,
        step_size=0.1,
        record_events=False,
        input=_fmpy_input(table, fmu, version),
    )
    assert len(ours) == len(theirs) == 21
    for name in ours.columns:
        np.testing.assert_array_equal(ours[name].to_numpy(), theirs[name], err_msg=name)


def test_a_table_driven_foreign_plant_equals_fmpy_through_its_names_map(foreign_plants, tmp_path):
    """The C plant (seven states) driven by a table of the scenario's names T1 ... T4, with
    a jump at t = 2: FMPy, driven by the same table under the FMU's names, bit for bit."""
    shutil.copy(foreign_plants["me2"], tmp_path / "AUV4DOF.fmu")
    shutil.copy(Path(__file__).parent / "foreign_plant" / "names.toml", tmp_path)
    (tmp_path / "cmd.csv").write_text(
        "time,T1,T2,T3,T4\n0.0,0.2,0.2,0.0,0.0\n2.0,0.6,0.1,0.3,0.3\n"
        "2.0,-0.4,0.5,0.3,0.3\n5.0,0.0,0.0,-0.2,-0.2\n"
    )
    path = tmp_path / "tab.toml"
    path.write_text(
        'stop_time = 6.0\nstep_size = 0.1\n[components.plant]\nfmu = "AUV4DOF.fmu"\n'
        'names = "names.toml"\nparameters = { x0 = 1.0, psi0 = 0.3 }\n'
        '[[inputs]]\nfile = "cmd.csv"\nto = "plant"\n'
    )
    out, _ = api.run_to_csv(path, tmp_path / "o.csv")
    ours = np.genfromtxt(out, delimiter=",", names=True)
    rows = np.genfromtxt(tmp_path / "cmd.csv", delimiter=",", names=True)
    signals = np.zeros(
        len(rows), dtype=[("time", float)] + [(f"cmd[{i}]", float) for i in (1, 2, 3, 4)]
    )
    signals["time"] = rows["time"]
    for i in (1, 2, 3, 4):
        signals[f"cmd[{i}]"] = rows[f"T{i}"]
    theirs = simulate_fmu(
        str(tmp_path / "AUV4DOF.fmu"),
        fmi_type="ModelExchange",
        stop_time=6.0,
        output_interval=0.1,
        step_size=0.1,
        record_events=False,
        input=signals,
        start_values={"eta_start[1]": 1.0, "eta_start[4]": 0.3},
    )
    pairs = {"x": "eta[1]", "y": "eta[2]", "z": "eta[3]", "psi": "eta[4]"}
    pairs |= {"u": "nu[1]", "w": "nu[2]", "r": "nu[3]"}
    assert len(ours) == len(theirs) == 61
    for ours_name, theirs_name in pairs.items():
        assert np.array_equal(ours[ours_name], theirs[theirs_name]), ours_name
    assert np.ptp(ours["psi"]) > 0.1  # it did move, and turn


@pytest.mark.parametrize("version", ("2.0", "3.0"))
def test_stair_ends_the_run_in_its_event_update_where_fmpy_ends_it(version, tmp_path):
    """Stair as Model Exchange: time events every second, and at t = 9 its discrete-state
    update asks to end. FMPy's simulateME stops before recording t = 9: so does the run."""
    shutil.copy(HERE / version / "Stair.fmu", tmp_path / "Stair.fmu")
    path = tmp_path / "s.toml"
    path.write_text(
        'stop_time = 10.0\nstep_size = 0.2\n[components.m]\nfmu = "Stair.fmu"\n'
        'interface = "model-exchange"\n'
    )
    out, warnings = api.run_to_csv(path, tmp_path / "o.csv")
    ours = np.genfromtxt(out, delimiter=",", names=True)
    theirs = simulate_fmu(
        str(tmp_path / "Stair.fmu"),
        fmi_type="ModelExchange",
        stop_time=10.0,
        output_interval=0.2,
        step_size=0.2,
        record_events=False,
    )
    assert len(ours) == len(theirs) == 45
    assert np.array_equal(ours["time"], theirs["time"])
    assert np.array_equal(ours["counter"], theirs["counter"]) and ours["counter"][-1] == 9
    assert (
        len(warnings) == 1 and "m asked to end the run without completing its step" in (warnings[0])
    )
    assert json.loads(out.with_suffix(".json").read_text())["ended_early"]["time"] == 8.8


def test_a_model_too_large_to_integrate_is_refused_before_anything_is_made(tmp_path):
    """An FMU declaring two billion event indicators (its own XML says so): one line."""
    fmu = _me_only(HERE / "2.0" / "VanDerPol.fmu", tmp_path / "VanDerPol.fmu")
    with zipfile.ZipFile(fmu) as archive:
        entries = {n: archive.read(n) for n in archive.namelist()}
    entries["modelDescription.xml"] = (
        entries["modelDescription.xml"]
        .decode()
        .replace('numberOfEventIndicators="0"', 'numberOfEventIndicators="2000000000"')
        .encode()
    )
    with zipfile.ZipFile(fmu, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    path = tmp_path / "v.toml"
    path.write_text('stop_time = 2.0\nstep_size = 0.01\n[components.m]\nfmu = "VanDerPol.fmu"\n')
    done = run_cli("run", str(path), "--out", str(tmp_path / "o.csv"))
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "its 2 continuous states and 2000000000 event indicators needs" in done.stderr
    assert not (tmp_path / "o.csv").exists()


def _needs_completed_step(tmp_path: Path) -> Path:
    """VanDerPol (FMI 2.0, Model Exchange only) that asks for completedIntegratorStep."""
    fmu = _me_only(HERE / "2.0" / "VanDerPol.fmu", tmp_path / "VanDerPol.fmu")
    with zipfile.ZipFile(fmu) as archive:
        entries = {n: archive.read(n) for n in archive.namelist()}
    text = entries["modelDescription.xml"].decode()
    entries["modelDescription.xml"] = text.replace(
        '<ModelExchange\n    modelIdentifier="VanDerPol"',
        '<ModelExchange\n    modelIdentifier="VanDerPol"\n    needsCompletedIntegratorStep="true"',
    ).encode()
    assert b'needsCompletedIntegratorStep="true"' in entries["modelDescription.xml"]
    with zipfile.ZipFile(fmu, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    return fmu


def test_a_fixed_step_method_completes_every_integrator_step(monkeypatch, tmp_path):
    """rk4 at 1 ms over ten 0.1 s steps: 1,000 integrator steps, 1,000 calls."""
    from fmpy.fmi2 import FMU2Model

    _needs_completed_step(tmp_path)
    calls = []
    original = FMU2Model.completedIntegratorStep

    def counted(self, *args, **kwargs):
        calls.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(FMU2Model, "completedIntegratorStep", counted)
    path = tmp_path / "v.toml"
    path.write_text(
        'stop_time = 1.0\nstep_size = 0.1\n[components.m]\nfmu = "VanDerPol.fmu"\n'
        'solver = { method = "rk4", step = 0.001 }\n'
    )
    api.run_to_csv(path, tmp_path / "o.csv")
    assert len(calls) == 1000


def test_an_fmu_asking_to_end_after_an_events_set_ends_the_run_normally(
    monkeypatch, foreign_plants, tmp_path
):
    """The discrete-state update after an event's set says terminateSimulation: the run
    ends there, exit 0, as when a step asks."""
    from fmpy.fmi2 import FMU2Model

    shutil.copy(foreign_plants["me2"], tmp_path / "AUV4DOF.fmu")
    original, seen = FMU2Model.newDiscreteStates, []

    def ending(self):
        seen.append(1)
        needed, _end, *rest = original(self)
        return (needed, len(seen) > 1, *rest)  # the initial update passes, the next ends

    monkeypatch.setattr(FMU2Model, "newDiscreteStates", ending)
    path = tmp_path / "v.toml"
    path.write_text(
        'stop_time = 2.0\nstep_size = 0.1\n[components.plant]\nfmu = "AUV4DOF.fmu"\n'
        '[[events]]\nname = "push"\nat = 1.0\ntarget = "plant.tau_ext[1]"\nset = 30.0\n'
    )
    done = run_cli("run", str(path), "--out", str(tmp_path / "o.csv"))
    assert done.returncode == 0, done.stderr
    assert "plant asked to end the run" in done.stderr
    rows = np.genfromtxt(tmp_path / "o.csv", delimiter=",", names=True)
    assert rows["time"][-1] == pytest.approx(1.0)
