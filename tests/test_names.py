"""Name maps (cosim.config.names): a plant named otherwise runs the paper scenarios unchanged.

The foreign plant (tests/foreign_plant: C, Modelica-style names ``eta[1]`` ... ``cmd[4]``,
Model Exchange) swaps into both paper scenarios with ``--plant FMU --names plant=MAP``; it
must keep the scenario's header and follow the project's own plant's path: within 1e-9 m
at the same scheme (RK4 at the macro step), within 1 mm with CVode at 1e-7, and within the
stated 6 mm with CVode at FMPy's default 1e-5 (measured 5.1 mm; docs/own-plant.md).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import run_cli
from fmpy import read_model_description

from cosim.base.errors import InputError
from cosim.config import names

MAP = Path(__file__).parent / "foreign_plant" / "names.toml"
VANDERPOL = Path(__file__).parent / "reference_fmus" / "2.0" / "VanDerPol.fmu"


# ---------------------------------------------------------------------------- unit --
def _vanderpol():
    return read_model_description(str(VANDERPOL))


def test_a_map_renames_its_targets_and_passes_the_rest_through():
    md = _vanderpol()
    seen = names.renamed(md, {"position": "x0", "speed": "x1"}, "m")
    assert [v.name for v in seen.modelVariables] == [
        "time",
        "position",
        "der(x0)",
        "speed",
        "der(x1)",
        "mu",
    ]
    assert [v.valueReference for v in seen.modelVariables] == [
        v.valueReference for v in md.modelVariables
    ]
    assert md.modelVariables[1].name == "x0"  # the FMU's own description is unchanged


def test_an_empty_target_hides_a_variable_of_that_name():
    seen = names.renamed(_vanderpol(), {"mu": ""}, "m")
    assert "mu" not in [v.name for v in seen.modelVariables]


@pytest.mark.parametrize(
    "mapping,message",
    [
        ({"x": "eta[1]"}, "names map x = 'eta[1]', but the FMU has no variable 'eta[1]'"),
        ({"x": "X0"}, "(did you mean 'x0'?)"),
        ({"a": "x0", "b": "x0"}, "names map both a and b to 'x0'"),
        ({"x1": "x0"}, "the FMU has a variable 'x1' too: map that one to another name"),
    ],
)
def test_a_map_that_cannot_be_is_refused_naming_why(mapping, message):
    with pytest.raises(InputError) as caught:
        names.renamed(_vanderpol(), mapping, "component m (FMU VanDerPol.fmu)")
    assert message in str(caught.value)
    assert str(caught.value).startswith("component m (FMU VanDerPol.fmu): ")


def test_a_swap_of_two_names_is_a_valid_map():
    seen = names.renamed(_vanderpol(), {"x1": "x0", "x0": "x1"}, "m")
    by_name = {v.name: v.valueReference for v in seen.modelVariables}
    assert by_name["x1"] == 1 and by_name["x0"] == 3


def test_a_map_of_absurd_size_is_refused():
    with pytest.raises(InputError, match="has 100001 entries, more than 100000"):
        names.checked({f"v{i}": f"w{i}" for i in range(100_001)}, "names")


@pytest.mark.parametrize(
    "text,message",
    [
        ("x = 1", "x must be the FMU's variable name as a string"),
        ("x = [1, 2]", "x must be the FMU's variable name as a string"),
        ("[plant]\nx = 'eta[1]'", "plant must be the FMU's variable name as a string"),
        ("x = ' eta'", "is not a variable name"),
        ("x = = 1", "is not TOML"),
    ],
)
def test_a_bad_names_file_is_refused(text, message):
    with pytest.raises(InputError, match="names"):
        names.parse(text, "--names plant: names.toml")
    with pytest.raises(InputError) as caught:
        names.parse(text, "w")
    assert message in str(caught.value)


# ------------------------------------------------------------ the foreign plant --
def _path_gap(ours: Path, theirs: Path) -> float:
    a, b = pd.read_csv(ours), pd.read_csv(theirs)
    assert list(a.columns) == list(b.columns) and len(a) == len(b)
    return float(np.sqrt((a.x - b.x) ** 2 + (a.y - b.y) ** 2 + (a.z - b.z) ** 2).max())


@pytest.fixture(scope="module")
def own_runs(fmu_dir, tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("own")
    out = {}
    for name in ("helix", "broken-line"):
        done = run_cli("run", name, "--out", str(folder / f"{name}.csv"), "--quiet")
        assert done.returncode == 0, done.stderr
        out[name] = folder / f"{name}.csv"
    return out


def _solver_scenario(folder: Path, base: str, fmu: Path, solver: str) -> Path:
    """A scenario on ``base`` whose plant is ``fmu`` with the map and ``solver``."""
    root = Path(__file__).parents[1] / "scenarios"
    for name in (f"{base}.toml", "_paper.toml"):
        shutil.copy(root / name, folder / name)
    shutil.copy(fmu, folder / "AUV4DOF.fmu")
    shutil.copy(MAP, folder / "names.toml")
    path = folder / f"{base}-foreign.toml"
    path.write_text(
        f'base = "{base}.toml"\n[components.plant]\nfmu = "AUV4DOF.fmu"\n'
        f'names = "names.toml"\nsolver = {solver}\n'
    )
    return path


@pytest.mark.parametrize("base", ("helix", "broken-line"))
def test_the_foreign_plant_swaps_in_with_its_map_and_keeps_the_header(
    base, foreign_plants, own_runs, tmp_path
):
    out = tmp_path / "foreign.csv"
    done = run_cli(
        "run", base, "--plant", str(foreign_plants["me2"]), "--names", f"plant={MAP}",
        "--out", str(out), "--quiet",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "has no parameter" not in done.stderr  # every parameter the scenario sets is mapped
    assert _path_gap(out, own_runs[base]) < 6e-3  # CVode at 1e-5: 5.1 mm on the helix
    sidecar = json.loads(out.with_suffix(".json").read_text())
    plant = sidecar["fmus"]["plant"]
    assert plant["interface"] == "model-exchange" and plant["names"]["x"] == "eta[1]"
    assert plant["names_from"] == str(MAP.resolve())


@pytest.mark.parametrize(
    "solver,bound",
    [
        ('{ method = "rk4" }', 1e-9),  # the own plant's scheme: equal to rounding
        ('{ method = "cvode", relative_tolerance = 1e-7 }', 1e-3),  # 0.29 mm measured
    ],
)
def test_the_foreign_plant_tracks_as_the_own_plant_does(
    solver, bound, foreign_plants, own_runs, tmp_path
):
    path = _solver_scenario(tmp_path, "helix", foreign_plants["me2"], solver)
    out = tmp_path / "foreign.csv"
    done = run_cli("run", str(path), "--out", str(out), "--quiet")
    assert done.returncode == 0, done.stderr
    assert _path_gap(out, own_runs["helix"]) < bound


def test_fmi3_and_co_simulation_builds_of_the_foreign_plant_swap_in_too(
    foreign_plants, own_runs, tmp_path
):
    gaps = {}
    for key in ("me3", "both2"):
        out = tmp_path / f"{key}.csv"
        done = run_cli(
            "run", "helix", "--plant", str(foreign_plants[key]), "--names", f"plant={MAP}",
            "--out", str(out), "--quiet",
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        gaps[key] = _path_gap(out, own_runs["helix"])
        interface = json.loads(out.with_suffix(".json").read_text())["fmus"]["plant"]["interface"]
        assert interface == ("model-exchange" if key == "me3" else "co-simulation")
    assert gaps["me3"] < 6e-3
    assert gaps["both2"] < 1e-3  # the framework's forward Euler at 0.1 ms


def test_without_its_map_the_foreign_plant_is_refused_naming_what_is_missing(
    foreign_plants, tmp_path
):
    done = run_cli(
        "run", "helix", "--plant", str(foreign_plants["me2"]), "--out", str(tmp_path / "o.csv")
    )
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "x" in done.stderr and not (tmp_path / "o.csv").exists()


def test_check_with_a_map_says_what_is_still_missing(foreign_plants, fmu_dir, tmp_path):
    plain = run_cli("check", str(foreign_plants["me2"]), "--role", "plant")
    assert plain.returncode == 1 and "missing input T1 (Real)" in plain.stdout
    partial = tmp_path / "partial.toml"
    partial.write_text(MAP.read_text().replace('x = "eta[1]"\n', ""))
    done = run_cli("check", str(foreign_plants["me2"]), "--role", "plant", "--names", str(partial))
    assert done.returncode == 1
    assert done.stdout.splitlines()[0] == "AUV4DOF.fmu: missing output x (Real)"
    assert "optional: no input h1 (Real): left unconnected" in done.stdout
    whole = run_cli("check", str(foreign_plants["me2"]), "--role", "plant", "--names", str(MAP))
    assert whole.returncode == 0, whole.stdout
    assert whole.stdout.strip().endswith("honours the AUVPlant contract (plant)")


def test_a_later_replace_drops_the_map_of_the_fmu_it_replaces(foreign_plants, fmu_dir, tmp_path):
    """A scenario whose plant is the foreign one (with its map), run with the own plant."""
    path = _solver_scenario(tmp_path, "helix", foreign_plants["me2"], "{}")
    out = tmp_path / "own.csv"
    done = run_cli(
        "run", str(path), "--replace", f"plant={fmu_dir / 'AUVPlant.fmu'}", "--stop", "1",
        "--out", str(out), "--quiet",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "names" not in json.loads(out.with_suffix(".json").read_text())["fmus"]["plant"]


@pytest.mark.parametrize(
    "args,message",
    [
        (("--names", "plant"), "--names 'plant': give NAME=FILE"),
        (("--names", "rudder=MAP"), "--names rudder: no component plays the role"),
        (("--names", "plant=/nonexistent/map.toml"), "not found"),
    ],
)
def test_bad_names_options_are_one_line_and_exit_2(args, message, foreign_plants, tmp_path):
    args = tuple(a.replace("MAP", str(MAP)) for a in args)
    done = run_cli("run", "helix", "--plant", str(foreign_plants["me2"]), *args)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert message in done.stderr


def test_an_exported_archive_runs_back_with_the_same_header_and_values(foreign_plants, tmp_path):
    path = _solver_scenario(tmp_path, "helix", foreign_plants["me2"], '{ method = "rk4" }')
    archive = tmp_path / "foreign.ssp"
    assert run_cli("export-ssp", str(path), "--out", str(archive)).returncode == 0
    for source, out in ((path, tmp_path / "toml.csv"), (archive, tmp_path / "ssp.csv")):
        done = run_cli("run", str(source), "--stop", "5", "--out", str(out), "--quiet")
        assert done.returncode == 0, done.stderr
    assert (tmp_path / "toml.csv").read_bytes() == (tmp_path / "ssp.csv").read_bytes()
    import zipfile

    with zipfile.ZipFile(archive) as opened:
        ssd = opened.read("SystemStructure.ssd").decode()
        ssv = opened.read("resources/parameters/plant.ssv").decode()
    # other SSP tools see the FMU's own names; ours finds the map in its annotation
    assert 'startElement="plant" startConnector="eta[1]"' in ssd
    assert 'endElement="plant" endConnector="cmd[1]"' in ssd
    assert '<cosim:Name component="plant" name="x" variable="eta[1]"' in ssd
    assert 'implementation="ModelExchange"' not in ssd  # it only offers that: not asked
    assert 'cosim:Solver component="plant" method="rk4"' in ssd
    assert 'name="eta_start[1]"' in ssv and 'name="x0"' not in ssv


def test_export_osp_writes_the_fmus_own_names_and_warns_of_model_exchange(foreign_plants, tmp_path):
    out = tmp_path / "osp"
    done = run_cli(
        "export-osp", "helix", "--replace", f"plant={foreign_plants['me2']}", "--names",
        f"plant={MAP}", "--out", str(out),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "runs as Model Exchange here: libcosim runs co-simulation FMUs only" in done.stderr
    xml = (out / "OspSystemStructure.xml").read_text()
    assert '<Variable simulator="plant" name="eta[1]"' in xml
    assert '<InitialValue variable="eta_start[1]">' in xml


def test_a_campaign_takes_a_map_and_a_changed_map_is_a_changed_run(foreign_plants, tmp_path):
    shutil.copy(MAP, tmp_path / "plant-names.toml")
    shutil.copy(foreign_plants["me2"], tmp_path / "AUV4DOF.fmu")
    campaign = tmp_path / "c.toml"
    campaign.write_text(
        'scenario = "helix"\nstop_time = 2.0\nreplace = { plant = "AUV4DOF.fmu" }\n'
        'names = { plant = "plant-names.toml" }\n[vary]\n"plant.x0" = { values = [-0.5, -0.4] }\n'
    )
    out = tmp_path / "sweep"
    done = run_cli("sweep", str(campaign), "--out", str(out), "--quiet")
    assert done.returncode == 0, done.stderr
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and all(r.get("error") in (None, "") for r in rows)
    again = run_cli("sweep", str(campaign), "--out", str(out), "--quiet")
    assert again.returncode == 0, again.stderr  # nothing changed: resumed, nothing rerun
    (tmp_path / "plant-names.toml").write_text(
        MAP.read_text().replace('u0 = "nu_start[1]"', 'u0 = ""')
    )
    changed = run_cli("sweep", str(campaign), "--out", str(out), "--quiet")
    assert changed.returncode == 2 and "how plant runs changed" in changed.stderr


def test_compare_plants_gives_each_plant_its_own_map(foreign_plants, fmu_dir, tmp_path):
    done = run_cli(
        "compare-plants", "helix", "--plant", str(fmu_dir / "AUVPlant.fmu"), "--plant",
        str(foreign_plants["me2"]), "--names", f"AUV4DOF={MAP}", "--stop", "5",
        "--out", str(tmp_path / "cmp"), "--quiet",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    metrics = json.loads((tmp_path / "cmp" / "metrics.json").read_text())
    own, foreign = metrics["AUVPlant"], metrics["AUV4DOF"]
    assert abs(own["final_position_error"] - foreign["final_position_error"]) < 6e-3
    bad = run_cli(
        "compare-plants", "helix", "--plant", str(fmu_dir / "AUVPlant.fmu"), "--names",
        f"Other={MAP}", "--out", str(tmp_path / "cmp2"),
    )  # fmt: skip
    assert bad.returncode == 2 and "no --plant FMU is called Other.fmu" in bad.stderr


@pytest.mark.slow
def test_libcosim_and_ecos_run_the_mapped_foreign_plant_as_the_master_does(foreign_plants):
    """The co-simulation build under its map, in the other engines: the same numbers."""
    from cosim import api
    from cosim.interop.engines import recorded, run_ecos, run_libcosim

    options = {"replace": {"plant": foreign_plants["both2"]}, "names": {"plant": MAP}, "stop": 10.0}
    ours = recorded(api.simulate("helix", algorithm="jacobi", **options)[0])
    columns = [c for c in ours.columns if c != "time"]
    lib = run_libcosim("helix", **options)
    assert lib.shape == ours.shape and "plant.x" in lib.columns
    assert np.abs(lib[columns].to_numpy()[1:] - ours[columns].to_numpy()[1:]).max() < 1e-9
    eco = run_ecos("helix", **options)
    unfed = [c for c in ours.columns if c.startswith(("plant.", "reference."))]
    assert np.abs(eco[unfed].to_numpy() - ours[unfed].to_numpy()).max() < 1e-9
    with pytest.raises(InputError, match="libcosim runs co-simulation FMUs only"):
        run_libcosim("helix", **{**options, "replace": {"plant": foreign_plants["me2"]}})


def test_an_event_on_a_mapped_input_acts_on_the_model_exchange_plant(
    foreign_plants, fmu_dir, tmp_path
):
    """``plant.X_ext`` (the FMU's ``tau_ext[1]``) set to 30 N at t = 10 s: an event in the
    FMU's event mode. At the own plant's scheme the paths agree to rounding."""
    path = _solver_scenario(tmp_path, "helix", foreign_plants["me2"], '{ method = "rk4" }')
    event = ("--event", "at=10,target=plant.X_ext,set=30", "--stop", "30", "--quiet")
    own, theirs = tmp_path / "own.csv", tmp_path / "theirs.csv"
    assert run_cli("run", "helix", *event, "--out", str(own)).returncode == 0
    done = run_cli("run", str(path), *event, "--out", str(theirs))
    assert done.returncode == 0, done.stderr
    assert _path_gap(own, theirs) < 1e-9
    quiet = pd.read_csv(tmp_path / "own.csv")
    calm_run = run_cli("run", "helix", "--stop", "30", "--quiet", "--out", str(tmp_path / "q.csv"))
    assert calm_run.returncode == 0
    calm = pd.read_csv(tmp_path / "q.csv")
    assert np.abs(calm.x - quiet.x).max() > 1e-3  # the push did move the vehicle
    sidecar = json.loads(theirs.with_suffix(".json").read_text())
    assert sidecar["events"][0]["applied_at"] == 10.0


def test_a_map_and_a_solver_travel_inside_a_dask_parcel(foreign_plants, tmp_path):
    """The worker gets the map inside the scenario: the names file is not needed there."""
    from cosim.campaigns.jobs import Job
    from cosim.campaigns.remote import Packer, unpack
    from cosim.run.master import Master

    path = _solver_scenario(tmp_path, "helix", foreign_plants["me2"], '{ method = "rk4" }')
    blobs: dict[str, bytes] = {}
    parcel = Packer(blobs.__setitem__).pack(Job("r", path, stop_time=2.0))
    (tmp_path / "names.toml").unlink()
    shipped = unpack(parcel, blobs, tmp_path / "worker")  # type: ignore[arg-type]
    plant = next(c for c in shipped.components if c.name == "plant")
    assert plant.names["x"] == "eta[1]" and plant.solver.method == "rk4"
    master = Master(shipped)
    result = master.run().to_dataframe()
    assert list(result.columns[:8]) == ["time", "x", "y", "z", "psi", "u", "w", "r"]
    assert result["x"].iloc[0] == -0.5 and len(result) == 201


# ------------------------------------------------- attacks (issue 26's review) --
def test_a_deeply_nested_names_file_is_one_line_and_exit_2(foreign_plants, tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 200_000 + "]" * 200_000)
    for args in (
        ("run", "helix", "--plant", str(foreign_plants["me2"]), "--names", f"plant={deep}"),
        ("check", str(foreign_plants["me2"]), "--role", "plant", "--names", str(deep)),
    ):
        done = run_cli(
            *args,
            "--out" if args[0] == "run" else "--role",
            *((str(tmp_path / "o.csv"),) if args[0] == "run" else ("plant",)),
        )
        assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
        assert "nested too deeply" in done.stderr


@pytest.mark.parametrize("key", ["u,v", "time", 'say "x"', "a\x85b"])
def test_a_name_that_would_break_the_csv_header_is_refused(key):
    with pytest.raises(InputError, match="cannot name a column"):
        names.checked({key: "nu[1]"}, "names")
    assert names.checked({"q": "A[1,2]"}, "names") == {"q": "A[1,2]"}  # the FMU's may


def test_a_scenarios_names_file_must_be_below_its_folder(foreign_plants, tmp_path):
    folder = tmp_path / "sc"
    folder.mkdir()
    path = _solver_scenario(folder, "helix", foreign_plants["me2"], "{}")
    shutil.copy(MAP, tmp_path / "outside.toml")
    path.write_text(path.read_text().replace('names = "names.toml"', 'names = "../outside.toml"'))
    done = run_cli("run", str(path), "--out", str(tmp_path / "o.csv"))
    assert done.returncode == 2 and "is outside the scenario's folder" in done.stderr


def test_an_export_never_replaces_the_names_file_it_reads(foreign_plants, tmp_path):
    for command, target in (("export-ssp", "map.ssp"), ("export-osp", "OspSystemStructure.xml")):
        folder = tmp_path / command
        folder.mkdir()
        mapping = folder / target
        shutil.copy(MAP, mapping)
        out = mapping if command == "export-ssp" else folder
        done = run_cli(
            command, "helix", "--replace", f"plant={foreign_plants['me2']}",
            "--names", f"plant={mapping}", "--out", str(out),
        )  # fmt: skip
        assert done.returncode == 2, done.stderr
        assert "writing it would replace the names file" in done.stderr
        assert mapping.read_text() == MAP.read_text()


def test_a_child_scenario_may_change_the_solver_method(foreign_plants, tmp_path):
    path = _solver_scenario(
        tmp_path, "helix", foreign_plants["me2"], '{ method = "rk4", step = 0.005 }'
    )
    child = tmp_path / "child.toml"
    child.write_text(f'base = "{path.name}"\n[components.plant]\nsolver = {{ method = "cvode" }}\n')
    out = tmp_path / "o.csv"
    done = run_cli("run", str(child), "--stop", "1", "--out", str(out), "--quiet")
    assert done.returncode == 0, done.stderr
    solver = json.loads(out.with_suffix(".json").read_text())["fmus"]["plant"]["solver"]
    assert solver == {"method": "cvode", "relative_tolerance": 1e-5}


def test_a_solver_on_a_co_simulation_component_is_named_unused(tmp_path):
    root = Path(__file__).parents[1] / "scenarios"
    for name in ("helix.toml", "_paper.toml"):
        shutil.copy(root / name, tmp_path / name)
    path = tmp_path / "s.toml"
    path.write_text('base = "helix.toml"\n[components.smc]\nsolver = { method = "rk4" }\n')
    done = run_cli("run", str(path), "--stop", "0.1", "--out", str(tmp_path / "o.csv"))
    assert done.returncode == 0, done.stderr
    assert "warning: the solver of smc is not used: it runs as co-simulation" in done.stderr
