"""Parameter sets: SSV files and --set, their precedence, bad input, and the SSP round trip."""

from __future__ import annotations

import json
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pandas as pd
import pytest
from conftest import SCENARIOS, helix_text, run_cli

from cosim import api
from cosim.base.errors import InputError
from cosim.campaigns.jobs import Job
from cosim.config.parameters import (
    SSV,
    from_assignments,
    parameters_of,
    parse_assignment,
    read_ssv,
    ssv_bytes,
)
from cosim.config.ssp import load_ssp

HELIX = SCENARIOS / "helix.toml"


def _ssv(path, values, name="set"):
    path.write_bytes(ssv_bytes(values, name))
    return path


def test_ssv_keeps_every_type_and_every_bit(tmp_path):
    values = {
        "a.real": 0.1 + 0.2,
        "a.tiny": 5e-324,
        "b.int": 7,
        "b.flag": False,
        "c.text": "broken_line",
        "c.neg": -1.5,
    }
    back = read_ssv(_ssv(tmp_path / "p.ssv", values))
    assert back.values == values
    assert [type(v) for v in back.values.values()] == [type(v) for v in values.values()]
    assert back.by_component == {
        "a": {"real": 0.30000000000000004, "tiny": 5e-324},
        "b": {"int": 7, "flag": False},
        "c": {"text": "broken_line", "neg": -1.5},
    }


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("velocity.k_v=0.5", 0.5),
        ("velocity.k_v=2", 2.0),
        ("plant.x0=-1e-3", -1e-3),
        ("velocity.neurodynamics=false", False),
        ("reference.path=helix", "helix"),
        ('reference.path="1.0"', "1.0"),
        (" velocity.k_v = 3 ", 3.0),
    ],
)
def test_set_values_are_read_as_toml(text, value):
    name, got = parse_assignment(text)
    assert name == text.split("=")[0].strip()
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("velocity.k_v", "component.parameter=value"),
        ("k_v=1", "component.parameter"),
        ("velocity.k_v=nan", "finite"),
        ("velocity.k_v=[1, 2]", "number, true/false or text"),
        ("velocity.=1", "component.parameter"),
    ],
)
def test_malformed_assignments_are_bad_input(text, needle):
    with pytest.raises(InputError, match=needle.replace("[", r"\[")):
        parse_assignment(text)


@pytest.fixture
def layered(tmp_path):
    """A helix copy setting velocity.k_v at the scenario, controller and controller-SSV
    levels, and two --parameters files."""
    text = helix_text()
    text = text.replace(
        '[components.velocity]\nfmu = "NeuroVelocityController"',
        '[components.velocity]\nfmu = "NeuroVelocityController"\nparameters = { k_v = 0.11 }',
    )
    text = text.replace(
        "[controllers.hybrid]\nvelocity = { neurodynamics = true }",
        '[controllers.hybrid]\nparameter_set = "controller.ssv"\n'
        "velocity = { neurodynamics = true, k_v = 0.22 }",
    )
    assert text.count("0.11") == 1 and text.count("0.22") == 1
    (tmp_path / "layered.toml").write_text(text)
    _ssv(tmp_path / "controller.ssv", {"velocity.k_v": 0.33})
    _ssv(tmp_path / "a.ssv", {"velocity.k_v": 0.44, "plant.x0": -0.25})
    _ssv(tmp_path / "b.ssv", {"velocity.k_v": 0.55})
    return tmp_path


def test_precedence_one_parameter_at_every_level(fmu_dir, layered):
    scenario = layered / "layered.toml"
    files = [read_ssv(layered / "a.ssv"), read_ssv(layered / "b.ssv")]
    cli = from_assignments(["velocity.k_v=0.66"])
    levels = [  # (what is given, value, set_by), lowest level first
        (dict(controller="backstepping"), 0.11, "scenario"),
        (dict(), 0.22, "controller hybrid"),
        (dict(ssv=True), 0.33, "controller hybrid: controller.ssv"),
        (dict(ssv=True, sets=files[:1]), 0.44, "--parameters a.ssv"),
        (dict(ssv=True, sets=files), 0.55, "--parameters b.ssv"),
        (dict(ssv=True, sets=[*files, cli]), 0.66, "--set"),
        (dict(ssv=True, sets=[*files, cli], sample=0.77), 0.77, "campaign"),
    ]
    for given, value, layer in levels:
        if not given.get("ssv") and "controller" not in given:
            path = layered / "no-ssv.toml"  # the controller table without its SSV
            path.write_text(scenario.read_text().replace('parameter_set = "controller.ssv"\n', ""))
        else:
            path = scenario
        job = Job(
            "x",
            path,
            given.get("controller", "hybrid"),
            None,
            tuple(given.get("sets", ())),
            {"velocity.k_v": given["sample"]} if "sample" in given else {},
            "campaign",
        )
        velocity = job.prepare().component("velocity")
        assert (velocity.parameters["k_v"], velocity.set_by("k_v")) == (value, layer)
    # below every level: the FMU's default, nothing set
    assert "k_v" not in api.prepare("helix").component("velocity").parameters


def test_sidecar_records_every_value_and_who_set_it(fmu_dir, layered):
    out = layered / "r.csv"
    done = run_cli(
        str(layered / "layered.toml"),
        "--stop",
        "0.5",
        "--out",
        str(out),
        "--parameters",
        str(layered / "a.ssv"),
        "--set",
        "velocity.k_v=0.66",
        "--quiet",
        cwd=layered,
        tmpdir=layered / "tmp",
    )
    assert done.returncode == 0, done.stderr
    fmus = json.loads(out.with_suffix(".json").read_text())["fmus"]
    assert fmus["velocity"]["parameters"] == {"k_v": 0.66, "neurodynamics": True}
    assert fmus["velocity"]["set_by"] == {"k_v": "--set", "neurodynamics": "controller hybrid"}
    assert fmus["plant"]["parameters"]["x0"] == -0.25
    assert fmus["plant"]["set_by"]["x0"] == "--parameters a.ssv"
    assert fmus["plant"]["set_by"]["y0"] == "scenario"
    # and the value reached the FMU: x0 is the first recorded x
    assert pd.read_csv(out).x.iloc[0] == -0.25


@pytest.mark.parametrize(
    ("values", "needle"),
    [
        ({"nope.k_v": 1.0}, "no component 'nope'"),
        ({"velocity.k_vv": 1.0}, "has no such parameter"),
        ({"velocity.k_v": "fast"}, "is Real"),
        ({"velocity.neurodynamics": 1.0}, "is Boolean"),
    ],
)
@pytest.mark.parametrize("how", ["ssv", "set"])
def test_unknown_names_and_wrong_types_are_bad_input_before_the_run(
    fmu_dir, tmp_path, values, needle, how
):
    if how == "ssv":
        args = ["--parameters", str(_ssv(tmp_path / "p.ssv", values))]
    else:
        ((key, value),) = values.items()
        text = value if isinstance(value, str) else repr(value)
        args = ["--set", f"{key}={text}"]
    done = run_cli(
        "helix", "--out", str(tmp_path / "x.csv"), *args, cwd=tmp_path, tmpdir=tmp_path / "tmp"
    )
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and needle in done.stderr, done.stderr
    assert not list(tmp_path.glob("*.csv"))


@pytest.mark.parametrize(
    "command", ["compare", "sweep", "tune", "export-ssp", "export-osp", "compare-plants"]
)
def test_every_command_refuses_a_bad_set_before_running(fmu_dir, tmp_path, command):
    spec = {
        "sweep": ('scenario = "helix"\n[vary]\n"plant.x0" = { values = [0.0] }\n'),
        "tune": (
            'scenarios = ["helix"]\n[search]\n"velocity.k_v" = { uniform = [0.1, 1.0] }'
            '\n[objective]\nmetric = "final_position_error"\n'
        ),
    }
    if command in spec:
        (tmp_path / "spec.toml").write_text(spec[command])
        target = [str(tmp_path / "spec.toml")]
    else:
        target = ["helix"]
    extra = ["--plant", str(fmu_dir / "AUVPlant.fmu")] if command == "compare-plants" else []
    done = run_cli(
        command,
        *target,
        "--out",
        str(tmp_path / "o"),
        *extra,
        "--set",
        "velocity.k_vv=1",
        cwd=tmp_path,
        tmpdir=tmp_path / "tmp",
    )
    assert done.returncode == 2, done.stderr
    assert "k_vv" in done.stderr and len(done.stderr.strip().splitlines()) == 1
    left = (
        [p for p in (tmp_path / "o").rglob("*") if p.is_file()] if (tmp_path / "o").exists() else []
    )
    assert left == []


def test_malformed_ssv_files_are_bad_input(fmu_dir, tmp_path):
    cases = {
        "missing.ssv": None,
        "notxml.ssv": b"<ssv:ParameterSet",
        "other.ssv": b"<x/>",
        "noname.ssv": ssv_bytes({"velocity.k_v": 1.0}, "s").replace(b' name="velocity.k_v"', b""),
        "badreal.ssv": ssv_bytes({"velocity.k_v": 1.0}, "s").replace(b'"1.0"', b'"fast"'),
        "flat.ssv": ssv_bytes({"k_v": 1.0}, "s"),
    }
    for name, data in cases.items():
        if data is not None:
            (tmp_path / name).write_bytes(data)
        done = run_cli("helix", "--parameters", str(tmp_path / name), cwd=tmp_path)
        assert done.returncode == 2, (name, done.stderr)
        assert name in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not (tmp_path / "results").exists()


def test_a_controller_ssv_outside_the_scenario_folder_is_bad_input(fmu_dir, tmp_path):
    (tmp_path / "sub").mkdir()
    text = helix_text().replace(
        "[controllers.hybrid]\n", '[controllers.hybrid]\nparameter_set = "../x.ssv"\n'
    )
    (tmp_path / "sub" / "s.toml").write_text(text)
    _ssv(tmp_path / "x.ssv", {"velocity.k_v": 1.0})
    done = run_cli(str(tmp_path / "sub" / "s.toml"), cwd=tmp_path)
    assert done.returncode == 2 and "outside the scenario's folder" in done.stderr


def test_export_ssp_carries_the_applied_set_and_runs_back_identically(fmu_dir, tmp_path):
    given = _ssv(tmp_path / "p.ssv", {"velocity.k_v": 0.7, "plant.x0": -0.3})
    args = ["--parameters", str(given), "--set", "smc.k_s_u=300"]
    ssp = tmp_path / "h.ssp"
    assert run_cli("export-ssp", "helix", "--out", str(ssp), *args, cwd=tmp_path).returncode == 0
    with zipfile.ZipFile(ssp) as archive:
        ssd = archive.read("SystemStructure.ssd").decode()
        assert 'source="resources/parameters/velocity.ssv"' in ssd
        velocity = archive.read("resources/parameters/velocity.ssv")
    # the component's file: plain names, typed as the FMU declares them
    assert parameters_of(ET.fromstring(velocity), "v") == {"neurodynamics": True, "k_v": 0.7}
    loaded = load_ssp(ssp, api.catalog())
    try:
        assert loaded.component("smc").parameters == {"k_s_u": 300.0}
        assert loaded.component("plant").parameters["x0"] == -0.3
    finally:
        api.cleanup(loaded)
    for name, source in (("direct.csv", ["helix", *args]), ("ssp.csv", [str(ssp)])):
        done = run_cli(
            *source,
            "--stop",
            "5",
            "--quiet",
            "--out",
            str(tmp_path / name),
            cwd=tmp_path,
            tmpdir=tmp_path / "tmp",
        )
        assert done.returncode == 0, done.stderr
    direct, back = pd.read_csv(tmp_path / "direct.csv"), pd.read_csv(tmp_path / "ssp.csv")
    assert np.array_equal(direct.to_numpy(), back[direct.columns].to_numpy())
    assert direct.x.iloc[0] == -0.3  # the set was applied, not only carried


def _rewrite(ssp, out, edit, drop: str):
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(out, "w") as dst:
        for name in src.namelist():
            if name.startswith(drop):
                continue
            data = src.read(name)
            dst.writestr(name, edit(data.decode()).encode() if name.endswith(".ssd") else data)


def test_ssp_loader_reads_inline_and_system_level_sets(fmu_dir, tmp_path):
    ssp = tmp_path / "h.ssp"
    assert run_cli("export-ssp", "helix", "--out", str(ssp), cwd=tmp_path).returncode == 0
    binding = '<ssd:ParameterBinding source="resources/parameters/plant.ssv" />'
    inline = (
        "<ssd:ParameterBinding><ssd:ParameterValues>"
        f'<ssv:ParameterSet xmlns:ssv="{SSV}" version="1.0" name="s"><ssv:Parameters>'
        '<ssv:Parameter name="x0"><ssv:Real value="-0.125" /></ssv:Parameter>'
        '<ssv:Parameter name="thrust_saturation"><ssv:Boolean value="true" />'
        "</ssv:Parameter></ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>"
        "</ssd:ParameterBinding>"
    )
    system = inline.replace('"x0"', '"plant.y0"').replace('"thrust_saturation"', '"velocity.k_v"')
    system = system.replace('<ssv:Boolean value="true" />', '<ssv:Real value="0.9" />')

    def edit(text):
        assert text.count(binding) == 1
        text = text.replace(binding, inline)
        return text.replace(
            "<ssd:Connections>",
            f"<ssd:ParameterBindings>{system}</ssd:ParameterBindings><ssd:Connections>",
            1,
        )

    _rewrite(ssp, tmp_path / "edited.ssp", edit, "resources/parameters/plant.ssv")
    sc = load_ssp(tmp_path / "edited.ssp", api.catalog())
    try:
        assert sc.component("plant").parameters == {
            "x0": -0.125,
            "thrust_saturation": True,
            "y0": -0.125,
        }
        assert sc.component("velocity").parameters["k_v"] == 0.9
    finally:
        api.cleanup(sc)
    # a binding whose source is not in the archive is bad input
    _rewrite(ssp, tmp_path / "missing.ssp", lambda t: t, "resources/parameters/")
    with pytest.raises(InputError, match="not a file in the archive"):
        load_ssp(tmp_path / "missing.ssp", api.catalog())


def test_compare_checks_every_controller_before_running_any(fmu_dir, tmp_path):
    text = helix_text().replace(
        "[controllers.backstepping]\n", '[controllers.backstepping]\nparameter_set = "b.ssv"\n'
    )
    (tmp_path / "s.toml").write_text(text)
    _ssv(tmp_path / "b.ssv", {"velocity.k_vv": 1.0})
    done = run_cli(
        "compare",
        str(tmp_path / "s.toml"),
        "--controllers",
        "hybrid,backstepping",
        "--stop",
        "1",
        "--out",
        str(tmp_path / "o"),
        cwd=tmp_path,
        tmpdir=tmp_path / "tmp",
    )
    assert done.returncode == 2 and "k_vv" in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_exports_of_a_broken_fmu_are_one_line(fmu_dir, tmp_path):
    (tmp_path / "Broken.fmu").write_bytes(b"not a zip")
    text = helix_text().replace('fmu = "AUVPlant"', 'fmu = "Broken.fmu"')
    (tmp_path / "s.toml").write_text(text)
    for command, out in (("export-ssp", "x.ssp"), ("export-osp", "osp")):
        done = run_cli(
            command,
            str(tmp_path / "s.toml"),
            "--out",
            str(tmp_path / out),
            cwd=tmp_path,
            tmpdir=tmp_path / "tmp",
        )
        assert done.returncode == 2 and "Broken.fmu" in done.stderr, done.stderr
        assert len(done.stderr.strip().splitlines()) == 1
        assert not (tmp_path / out).exists()


def test_commands_on_an_ssp_archive_leave_no_extraction_behind(fmu_dir, tmp_path):
    ssp = tmp_path / "h.ssp"
    assert run_cli("export-ssp", "helix", "--out", str(ssp), cwd=tmp_path).returncode == 0
    (tmp_path / "c.toml").write_text(
        'scenario = "h.ssp"\nstop_time = 0.5\n[vary]\n"plant.x0" = { values = [0.0] }\n'
    )
    for args in (
        ["sweep", str(tmp_path / "c.toml"), "--out", str(tmp_path / "sw")],
        ["export-ssp", str(ssp), "--out", str(tmp_path / "again.ssp")],
        ["export-osp", str(ssp), "--out", str(tmp_path / "osp")],
        ["export-ssp", str(ssp), "--set", "nope.x=1", "--out", str(tmp_path / "n")],
    ):
        done = run_cli(*args, cwd=tmp_path, tmpdir=tmp_path / "tmp")  # asserts tmp is empty
        assert done.returncode == (2 if "nope.x=1" in args else 0), done.stderr


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--set", "velocity.k_v=1" + "0" * 400], "too large"),
        (["--set", "reference.path=a\x01b"], "control character"),
        (["--set", "velocity.k\nv=1"], "control character"),
        (["--stop", "1e-12"], "less than one step"),
    ],
)
def test_absurd_values_are_one_line(fmu_dir, tmp_path, args, needle):
    done = run_cli(
        "helix", "--out", str(tmp_path / "x.csv"), *args, cwd=tmp_path, tmpdir=tmp_path / "tmp"
    )
    assert done.returncode == 2 and needle in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr
    assert not list(tmp_path.glob("*.csv"))


@pytest.mark.parametrize(
    ("element", "needle"),
    [
        ('<ssv:Real value="0_5" />', "not a valid Real"),
        ('<ssv:Real value="1e400" />', "finite"),
        ('<ssv:Integer value="1' + "0" * 400 + '" />', "not a valid Integer"),
        ('<ssv:Boolean value="yes" />', "not a valid Boolean"),
    ],
)
def test_ssv_values_must_be_of_their_xml_type(fmu_dir, tmp_path, element, needle):
    path = tmp_path / "p.ssv"
    path.write_text(
        f'<ssv:ParameterSet xmlns:ssv="{SSV}" version="1.0" name="p">'
        '<ssv:Parameters><ssv:Parameter name="velocity.k_v">'
        f"{element}</ssv:Parameter></ssv:Parameters></ssv:ParameterSet>"
    )
    with pytest.raises(InputError, match=needle):
        read_ssv(path)


def test_ssv_entries_outside_its_namespace_are_refused(tmp_path):
    path = tmp_path / "p.ssv"
    path.write_text(
        f'<ssv:ParameterSet xmlns:ssv="{SSV}" version="1.0" name="p">'
        '<Parameters><Parameter name="nope.zzz"><Real value="1" /></Parameter>'
        "</Parameters></ssv:ParameterSet>"
    )
    with pytest.raises(InputError, match="not in the ssv namespace"):
        read_ssv(path)


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ('baseStepSize="0.01"', 'baseStepSize="0"', "baseStepSize must be positive"),
        ('baseStepSize="0.01"', 'baseStepSize="-0.01"', "baseStepSize must be positive"),
        ('baseStepSize="0.01"', 'baseStepSize="inf"', "baseStepSize must be finite"),
        ('algorithm="gauss-seidel"', 'algorithm="bogus"', "algorithm 'bogus'"),
        ('<cosim:Record variable="plant.x" />', "<cosim:Record />", "record entry ''"),
        (
            '<cosim:Record variable="plant.x" />',
            '<cosim:Record variable="nope.x" />',
            "record entry 'nope.x'",
        ),
    ],
)
def test_malformed_ssp_experiments_are_bad_input(fmu_dir, tmp_path, old, new, needle):
    ssp = tmp_path / "h.ssp"
    assert run_cli("export-ssp", "helix", "--out", str(ssp), cwd=tmp_path).returncode == 0
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(tmp_path / "bad.ssp", "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            if name.endswith(".ssd"):
                assert data.count(old.encode()) == 1, old
                data = data.replace(old.encode(), new.encode())
            dst.writestr(name, data)
    done = run_cli(
        str(tmp_path / "bad.ssp"),
        "--out",
        str(tmp_path / "x.csv"),
        cwd=tmp_path,
        tmpdir=tmp_path / "tmp",
    )
    assert done.returncode == 2 and needle in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_export_ssp_to_a_folder_name_is_bad_input(fmu_dir, tmp_path):
    for out in (".", str(tmp_path)):
        done = run_cli("export-ssp", "helix", "--out", out, cwd=tmp_path)
        assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_scenario_text_xml_cannot_carry_is_refused(fmu_dir, tmp_path):
    text = helix_text().replace('description = "Section 5.2:', 'description = "\\u001b5.2:')
    (tmp_path / "s.toml").write_text(text)
    done = run_cli(
        "export-ssp", str(tmp_path / "s.toml"), "--out", str(tmp_path / "s.ssp"), cwd=tmp_path
    )
    assert done.returncode == 2 and "control character" in done.stderr, done.stderr
    assert not (tmp_path / "s.ssp").exists()


def test_an_ssp_master_annotation_without_algorithm_means_gauss_seidel(fmu_dir, tmp_path):
    ssp = tmp_path / "h.ssp"
    assert run_cli("export-ssp", "helix", "--out", str(ssp), cwd=tmp_path).returncode == 0
    bare = tmp_path / "bare.ssp"
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(bare, "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            if name.endswith(".ssd"):
                data = data.replace(b'algorithm="gauss-seidel" ', b"")
                assert b"algorithm=" not in data
            dst.writestr(name, data)
    sc = load_ssp(bare, api.catalog())
    try:
        assert sc.algorithm == "gauss-seidel"
    finally:
        api.cleanup(sc)
