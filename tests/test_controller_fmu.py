"""The controller as one FMU (AUVController): equal to the three-FMU chain it is made of,
in scenarios that replace the chain by it (cosim.config.replacing), in both FMI versions, and in
the other hosts (libcosim, ecos, a C host, FMPy's simulate_fmu)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT, SCENARIOS, run_cli
from fmpy import read_model_description, simulate_fmu

from cosim import api, run_scenario, simulate
from cosim.config import paths
from cosim.config import scenario as scenarios
from cosim.config.parameters import read_ssv
from cosim.interop.engines import recorded, run_ecos, run_libcosim

PAPER = ("helix", "broken-line")
CONTROLLERS = tuple(api.load("helix").controllers)
TIGHT = 1e-12


def _deviation(a: pd.DataFrame, b: pd.DataFrame) -> float:
    assert list(a.columns) == list(b.columns) and a.shape == b.shape
    return float(np.abs(a.to_numpy() - b.to_numpy()).max())


def _pair(name: str, **options) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The chain's run of scenario ``name`` and the one-FMU controller's."""
    return run_scenario(name, **options), run_scenario(f"{name}-controller", **options)


# ------------------------------------------------------------------ the FMU itself --
def test_its_parameters_are_the_chains_each_named_once(fmu_dir):
    md = {
        v.name: v for v in read_model_description(str(fmu_dir / "AUVController.fmu")).modelVariables
    }
    chain = {}
    for model_id in ("NeuroVelocityController", "AdaptiveSMC", "ThrusterAllocation"):
        for v in read_model_description(str(fmu_dir / f"{model_id}.fmu")).modelVariables:
            if v.causality == "parameter":
                assert chain.setdefault(v.name, (v.start, v.unit)) == (v.start, v.unit), v.name
    ours = {n: (v.start, v.unit) for n, v in md.items() if v.causality == "parameter"}
    assert ours == chain  # every parameter, its default and unit; K, R, Tm once
    outputs = [n for n, v in md.items() if v.causality == "output"]
    assert outputs[-7:] == ["T1", "T2", "T3", "T4", "tau_X_unmet", "tau_Z_unmet", "tau_N_unmet"]
    inputs = {n for n, v in md.items() if v.causality == "input"}
    assert inputs == {*"x y z psi u w r x_d y_d z_d psi_d u_d w_d r_d h1 h2 h3 h4".split()}
    assert all(v.unit for v in md.values() if v.type == "Real")


def test_the_scenario_has_three_components_in_the_chains_order():
    sc = api.load("helix-controller")
    assert [(c.name, c.role) for c in sc.components] == [
        ("reference", "reference"),
        ("control", "control"),
        ("plant", "plant"),
    ]
    assert sc.aliases == dict.fromkeys(("velocity", "smc", "allocation"), "control")
    assert [r.partition(".")[2] for r in sc.record] == [
        r.partition(".")[2] for r in api.load("helix").record
    ]


# ----------------------------------------------------------- equal to the chain --
def test_it_equals_the_chain_on_the_first_ten_seconds_of_the_helix(fmu_dir):
    chain, one = _pair("helix", stop=10.0)
    assert _deviation(chain, one) <= TIGHT


@pytest.mark.slow
@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("name", PAPER)
def test_it_equals_the_chain_under_gauss_seidel(name, controller, version, fmu_dir, fmu3_dir):
    with paths.fmu_dir_of(fmu_dir if version == 2 else fmu3_dir):
        chain, one = _pair(name, controller=controller)
    assert _deviation(chain, one) <= TIGHT


def test_the_chains_parameter_sets_address_it(fmu_dir):
    sets = [read_ssv(SCENARIOS / "parameters" / "rule-based.ssv")]
    chain, one = _pair("broken-line", stop=5.0, parameter_sets=sets)
    assert _deviation(chain, one) <= TIGHT
    assert _deviation(chain, run_scenario("broken-line", stop=5.0)) > 1e-6  # the set acts


def test_set_addresses_the_old_names_and_a_clash_is_one_line(fmu_dir, tmp_path):
    out = tmp_path / "o.csv"
    done = run_cli(
        "run", "helix-controller", "--stop", "0.5", "--out", str(out),
        "--set", "smc.k_s_u=120", "--set", "velocity.k_v=0.8", "--quiet",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["fmus"]["control"]["parameters"]["k_s_u"] == 120.0
    assert meta["fmus"]["control"]["parameters"]["k_v"] == 0.8
    done = run_cli(
        "run", "helix-controller", "--stop", "0.5", "--out", str(tmp_path / "p.csv"),
        "--set", "smc.K=0.9", "--set", "allocation.K=1.1",
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1
    assert "K is given twice: smc.K = 0.9 and allocation.K = 1.1" in done.stderr


def test_the_fmi3_build_swaps_in_as_control(fmu_dir, fmu3_dir, tmp_path):
    one = run_scenario("helix-controller", stop=2.0)
    three = run_scenario(
        "helix-controller", stop=2.0, replace={"control": fmu3_dir / "AUVController.fmu"}
    )
    assert _deviation(one, three) <= TIGHT


def test_replacing_a_part_of_it_names_the_whole(fmu_dir, tmp_path):
    done = run_cli(
        "run", "helix-controller", "--replace", f"velocity={fmu_dir}/NeuroVelocityController.fmu",
        "--out", str(tmp_path / "o.csv"),
    )  # fmt: skip
    assert done.returncode == 2
    assert "'velocity' is part of 'control' here, which replaces it" in done.stderr


# ------------------------------------------------------------------ other hosts --
def test_fmpy_simulates_it_open_loop_from_an_input_table(fmu_dir, tmp_path):
    """FMPy's simulate_fmu on a recorded table against our master on the same table."""
    closed = run_scenario("helix-controller", stop=3.0)
    names = "x y z psi u w r x_d y_d z_d psi_d".split()
    table = closed[["time", *names]].copy()
    table["u_d"], table["w_d"], table["r_d"] = 0.5, 0.2, 0.5  # the helix's body speeds
    csv = tmp_path / "in.csv"
    table.to_csv(csv, index=False)
    scenario = tmp_path / "open.toml"
    scenario.write_text(
        'stop_time = 3.0\nstep_size = 0.01\nrecord = ["control.*"]\n'
        '[components.control]\nfmu = "AUVController"\n'
        '[[inputs]]\nfile = "in.csv"\nto = "control"\n'
    )
    ours = run_scenario(scenario)
    signals = np.genfromtxt(csv, delimiter=",", names=True)
    theirs = simulate_fmu(
        str(fmu_dir / "AUVController.fmu"),
        stop_time=3.0,
        step_size=0.01,
        output_interval=0.01,
        input=signals,
        output=["T1", "T2", "T3", "T4", "u_c", "tau_N"],
    )
    assert len(theirs) == len(ours) == 301
    for name in ("T1", "T2", "T3", "T4", "u_c", "tau_N"):
        assert np.abs(theirs[name] - ours[name].to_numpy()).max() <= TIGHT, name
    assert np.abs(ours["T1"]).max() > 0.01  # it commands something


def test_ssp_export_carries_it(fmu_dir, tmp_path):
    archive = tmp_path / "h.ssp"
    done = run_cli("export-ssp", "helix-controller", "--out", str(archive))
    assert done.returncode == 0, done.stderr
    back = run_scenario(archive, stop=2.0)
    assert _deviation(back, run_scenario("helix-controller", stop=2.0)) <= TIGHT
    osp = tmp_path / "osp"
    done = run_cli("export-osp", "helix-controller", "--out", str(osp))
    assert done.returncode == 0, done.stderr
    assert (osp / "AUVController.fmu").is_file()
    assert "AUVController" in (osp / "OspSystemStructure.xml").read_text()


def test_the_drop_in_example_runs_as_written(fmu_dir, tmp_path):
    text = (ROOT / "docs" / "drop-in.md").read_text()
    code = text.split("<!-- drop-in-example:start -->\n```python\n")[1].split("```")[0]
    assert len([line for line in code.splitlines() if line.strip()]) == 10
    code = code.replace('"build/fmus/AUVController.fmu"', repr(str(fmu_dir / "AUVController.fmu")))
    code += "import os, sys\nsys.stdout.flush()\nos._exit(0)  # as the page says: no teardown\n"
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert f"It prints `{done.stdout.strip()}`" in text  # what the page says, and no warning


def test_a_scenario_shipped_with_it_is_listed():
    assert {"helix-controller", "broken-line-controller"} <= set(scenarios.available(api.catalog()))
    assert all((SCENARIOS / f"{n}-controller.toml").is_file() for n in PAPER)
    assert (
        Path(scenarios.resolve("helix-controller", api.catalog())).name == "helix-controller.toml"
    )


@pytest.fixture(scope="module")
def jacobi(fmu_dir, tmp_path_factory):
    """The three-component helix under Jacobi (the other engines' coupling), and our run."""
    path = tmp_path_factory.mktemp("controller-engines") / "helix-controller-jacobi.toml"
    path.write_text(
        'base = "helix-controller.toml"\nname = "helix-controller-jacobi"\nalgorithm = "jacobi"\n'
    )
    result, _ = simulate(path)
    return path, recorded(result)


@pytest.mark.slow
def test_libcosim_runs_it_as_our_master_does(jacobi):
    path, ours = jacobi
    theirs = run_libcosim(path)
    assert theirs.shape == ours.shape and set(theirs.columns) == set(ours.columns)
    cols = [c for c in ours.columns if c != "time"]
    assert np.abs(theirs[cols].to_numpy()[1:] - ours[cols].to_numpy()[1:]).max() < 1e-9


@pytest.mark.slow
def test_ecos_runs_it_as_our_master_does(jacobi):
    path, ours = jacobi
    theirs = run_ecos(path)
    assert theirs.shape == ours.shape
    unfed = [c for c in ours.columns if c.startswith(("plant.", "reference."))]
    assert np.abs(theirs[unfed].to_numpy() - ours[unfed].to_numpy()).max() < 1e-9


def test_jacobi_differs_from_the_chain_by_design(fmu_dir):
    """The chain has two more steps of delay under Jacobi: the runs differ."""
    chain, one = _pair("helix", stop=5.0, algorithm="jacobi")
    assert _deviation(chain, one) > 1e-3
