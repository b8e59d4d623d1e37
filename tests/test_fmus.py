"""The built FMUs: validation, the interface contract, self-containment."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile

import pytest
from conftest import MODEL_IDS, PLANTS
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from auv_fmu.roles import ROLES
from cosim import cli
from cosim.fmi import contracts

#: The role each built FMU plays: the roles' own FMUs (auv_fmu.roles), and the plant
#: variants, which play the plant's.
ROLE = {**{role.model: role.name for role in ROLES}, **dict.fromkeys(PLANTS, "plant")}


def test_every_built_fmu_has_a_role():
    assert sorted(ROLE) == sorted(MODEL_IDS)


def _build_module():
    from auv_study import fmu_build

    return fmu_build


@pytest.mark.parametrize("model_id", MODEL_IDS)
def test_fmu_passes_fmpy_validate(fmu_dir, model_id):
    assert validate_fmu(str(fmu_dir / f"{model_id}.fmu")) == []


@pytest.mark.parametrize("model_id", MODEL_IDS)
def test_fmu_passes_fmutool_check(fmu_dir, model_id):
    done = subprocess.run(
        ["fmutool", "-input", str(fmu_dir / f"{model_id}.fmu"), "-check"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    log = done.stdout + done.stderr
    assert done.returncode == 0, log
    assert "seems to be compliant with FMI-2.0" in log
    assert "No semantic error" in log
    assert not [
        line
        for line in log.splitlines()
        if line.split("|")[0].strip() in ("WARNING", "ERROR", "CRITICAL")
    ], log


@pytest.mark.parametrize("model_id", MODEL_IDS)
def test_fmu_declares_state_units_and_a_default_experiment(fmu_dir, model_id):
    md = read_model_description(str(fmu_dir / f"{model_id}.fmu"))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert float(md.defaultExperiment.stopTime) == 60.0
    assert float(md.defaultExperiment.stepSize) == 0.01
    units = {u.name for u in md.unitDefinitions}
    assert {v.unit for v in md.modelVariables if v.type == "Real"} <= units
    for v in md.modelVariables:  # demanded thrusts may exceed 1: never bounded
        if v.name in ("T1", "T2", "T3", "T4"):
            assert v.min is None and v.max is None


@pytest.mark.parametrize("model_id", MODEL_IDS)
def test_fmu_matches_its_contract_entry(fmu_dir, model_id):
    """Every variable build.py recorded in contracts.json is in the FMU, with its causality,
    type, unit and start; the FMU has no other."""
    md = read_model_description(str(fmu_dir / f"{model_id}.fmu"))
    assert md.fmiVersion == "2.0"
    assert md.coSimulation.modelIdentifier == model_id
    assert md.coSimulation.needsExecutionTool is False
    declared = contracts.load(fmu_dir / "contracts.json").fmus[model_id]["variables"]
    variables = {v.name: v for v in md.modelVariables}
    assert sorted(variables) == sorted(v["name"] for v in declared)
    for row in declared:
        var = variables[row["name"]]
        assert (var.causality, var.type) == (row["causality"], row["type"]), row["name"]
        if var.type == "Real":
            assert var.unit == row["unit"], row["name"]
            assert f"[{var.unit}]" in var.description
            if var.causality != "output":
                assert float(var.start) == row["start"], row["name"]
        assert var.description, f"{model_id}.{var.name} has no description"


def test_every_fmu_bundles_uniquely_named_modules(fmu_dir):
    modules, packages = set(), set()
    for model_id in MODEL_IDS:
        with zipfile.ZipFile(fmu_dir / f"{model_id}.fmu") as archive:
            modules.add(archive.read("resources/slavemodule.txt").decode().strip())
            packages |= {
                n.split("/")[1]
                for n in archive.namelist()
                if n.startswith("resources/auv_") and n.count("/") >= 2
            }
            assert f"binaries/linux64/{model_id}.so" in archive.namelist()
    assert len(modules) == len(MODEL_IDS)
    assert len(packages) == len(MODEL_IDS)


def test_fmus_run_without_this_repository(fmu_dir, tmp_path):
    """With the repository's packages made unimportable, every FMU still simulates."""
    script = f"""
import sys
sys.modules['auv'] = None        # the repository's math package cannot be imported
sys.modules['cosim'] = None
from fmpy import simulate_fmu
for model_id in {list(MODEL_IDS)!r}:
    result = simulate_fmu(r'{fmu_dir}/' + model_id + '.fmu', stop_time=0.1, step_size=0.01,
                          output_interval=0.01)
    assert len(result) == 11, model_id
print('ok')
import os  # no interpreter teardown after pythonfmu FMUs (cosim.cli.exit_with, reliability.md)
sys.stdout.flush()
os._exit(0)
"""
    done = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().endswith("ok")


def test_instantiating_an_fmu_again_and_again_keeps_its_module_alive(fmu_dir, tmp_path):
    """pythonfmu 0.7 drops a reference to the wrapper module's globals per instance; the
    base class adds one back (auv_fmu.slave._keep_module_alive). Without it the realistic plant,
    whose module defines no function of its own, lost its globals and the garbage collector
    crashed the process."""
    script = f"""
import gc, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
path = r'{fmu_dir}/AUVPlantRealistic.fmu'
md, where = read_model_description(path), extract(path)
counts = []
for i in range(30):
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=where, instanceName=f'p{{i}}',
                    modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    fmu.reset()
    fmu.freeInstance()
    gc.collect()
    module = next(m for n, m in sys.modules.items() if n.startswith('auv_plant_realistic_'))
    counts.append(sys.getrefcount(vars(module)))
assert counts == sorted(counts), counts
print('ok', counts[0], counts[-1])
import os  # no interpreter teardown after pythonfmu FMUs (cosim.cli.exit_with, reliability.md)
sys.stdout.flush()
os._exit(0)
"""
    done = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("ok")


def test_interface_doc_and_roles_table_are_generated_from_the_contract(fmu_dir):
    from conftest import ROOT

    build = _build_module()
    document = build.contract()
    assert json.loads((fmu_dir / "contracts.json").read_text()) == json.loads(
        json.dumps(document)
    ), "contracts.json differs from the Var rows"
    assert (ROOT / "docs" / "interface.md").read_text() == build.interface_markdown(document), (
        "docs/interface.md is stale: run python build.py --interface docs/interface.md"
    )
    assert build.roles_table(document) in (ROOT / "docs" / "contract.md").read_text(), (
        "docs/contract.md's roles table is stale: run python build.py --interface docs/interface.md"
    )
    assert build.controller_table(document) in (ROOT / "docs" / "drop-in.md").read_text(), (
        "docs/drop-in.md's table is stale: run python build.py --interface docs/interface.md"
    )


@pytest.mark.parametrize("model_id", MODEL_IDS)
def test_check_says_every_fmu_honours_its_role(fmu_dir, model_id, capsys):
    code = cli.main(["check", str(fmu_dir / f"{model_id}.fmu"), "--role", ROLE[model_id]])
    out = capsys.readouterr().out
    assert code == 0, out
    model = contracts.load().role(ROLE[model_id]).model
    assert out.strip().endswith(f"honours the {model} contract ({ROLE[model_id]})")


def test_check_names_every_missing_or_mistyped_variable(fmu_dir, capsys):
    assert cli.main(["check", str(fmu_dir / "ThrusterAllocation.fmu"), "--role", "plant"]) == 1
    out = capsys.readouterr().out
    assert "T1 is output, expected input" in out
    for name in ("x0", "m11", "d33q", "thrust_saturation"):
        assert f"missing parameter {name}" in out
    assert "missing output psi (Real)" in out
    assert "K is" not in out  # K, R, Tm are there with the right causality and type
    assert "optional: no input X_ext (Real): left unconnected" in out
    assert cli.main(["check", str(fmu_dir / "nothing.fmu"), "--role", "plant"]) == 2
    assert "not found" in capsys.readouterr().err
    assert cli.main(["check", str(fmu_dir / "AUVPlant.fmu"), "--role", "pilot"]) == 2
    assert "unknown role 'pilot'" in capsys.readouterr().err


def test_an_fmu_lacking_only_optional_inputs_honours_the_role(fmu_dir):
    role = contracts.load().role("plant")
    lenient = contracts.RoleContract(
        "plant", role.model, role.required, {**role.optional, "current_u": ("input", "Real")}
    )
    found, optional = contracts.problems(fmu_dir / "AUVPlant.fmu", lenient)
    assert found == []
    assert optional == ["no input current_u (Real): left unconnected"]


def test_check_without_a_contract_file_says_how_to_make_one(tmp_path, monkeypatch, capsys, fmu_dir):
    monkeypatch.setenv("COSIM_FMU_DIR", str(tmp_path))
    assert cli.main(["check", str(fmu_dir / "AUVPlant.fmu"), "--role", "plant"]) == 2
    assert (
        "contracts.json not found: build the FMUs (python -m cosim build)"
        in capsys.readouterr().err
    )
