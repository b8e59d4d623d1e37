"""SSP and OSP export; the archive run by our master, libcosim and ecos; unsafe archives."""

from __future__ import annotations

import tempfile
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import run_cli

from cosim import api, run_scenario, simulate
from cosim.base.archives import safe_extract
from cosim.base.errors import InputError
from cosim.config.ssp import load_ssp
from cosim.interop.engines import recorded, run_ecos_ssp, run_libcosim_file


@pytest.fixture(scope="module")
def exported(fmu_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("ssp")
    ssp, osp = folder / "helix.ssp", folder / "osp"
    for command, out in (("export-ssp", ssp), ("export-osp", osp)):
        done = run_cli(command, "helix", "--out", str(out))
        assert done.returncode == 0, done.stderr
    sc = load_ssp(ssp, api.catalog(), workdir=folder / "extracted")
    result, _ = simulate(replace(sc, algorithm="jacobi"))
    return ssp, osp, folder / "extracted", sc, recorded(result)


def test_archive_is_self_contained(exported):
    ssp, *_ = exported
    names = zipfile.ZipFile(ssp).namelist()
    assert "SystemStructure.ssd" in names
    for model in (
        "ReferenceTrajectory",
        "NeuroVelocityController",
        "AdaptiveSMC",
        "ThrusterAllocation",
        "AUVPlant",
    ):
        assert f"resources/{model}.fmu" in names


def test_the_system_structure_validates_against_the_ssp_schema(exported):
    from fmpy.ssp.ssd import read_ssd

    ssp, *_ = exported
    read_ssd(str(ssp), validate=True)  # raises naming the element if it does not
    # the recorded columns travel inside the one element of our annotation
    loaded = load_ssp(ssp, api.catalog())
    try:
        assert loaded.record[:2] == ("plant.x", "plant.y")
    finally:
        if loaded.extracted is not None:
            import shutil

            shutil.rmtree(loaded.extracted, ignore_errors=True)


def test_our_master_runs_the_archive_like_the_scenario(exported, tmp_path):
    ssp, *_ = exported
    done = run_cli(str(ssp), "--out", str(tmp_path / "from-ssp.csv"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    from_ssp = pd.read_csv(tmp_path / "from-ssp.csv")
    direct = run_scenario("helix")
    assert list(from_ssp.columns[:22]) == list(direct.columns[:22])
    assert np.array_equal(from_ssp[direct.columns].to_numpy(), direct.to_numpy())


@pytest.mark.slow
@pytest.mark.parametrize("which", ["ssd", "osp"])
def test_libcosim_runs_the_exported_structure(exported, which):
    _, osp, extracted, sc, ours = exported
    path = extracted / "SystemStructure.ssd" if which == "ssd" else osp / "OspSystemStructure.xml"
    theirs = run_libcosim_file(path, sc)
    cols = [c for c in ours.columns if c != "time"]
    assert np.abs(theirs[cols].to_numpy()[1:] - ours[cols].to_numpy()[1:]).max() < 1e-9


@pytest.mark.slow
def test_ecos_runs_the_exported_archive(exported):
    ssp, _, _, sc, ours = exported
    theirs = run_ecos_ssp(ssp, sc)
    unfed = [c for c in ours.columns if c.startswith(("plant.", "reference."))]
    assert np.abs(theirs[unfed].to_numpy() - ours[unfed].to_numpy()).max() < 1e-9


def _rewrite(ssp, out, old: bytes, new: bytes):
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(out, "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            dst.writestr(name, data.replace(old, new) if name.endswith(".ssd") else data)


def test_ssp_connection_to_a_missing_variable_is_bad_input(exported, tmp_path):
    ssp, *_ = exported
    bad = tmp_path / "bad.ssp"
    _rewrite(ssp, bad, b'endConnector="x_d"', b'endConnector="x_nope"')
    done = run_cli(str(bad), "--out", str(tmp_path / "x.csv"), cwd=tmp_path)
    assert done.returncode == 2 and "x_nope" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize("entry", ["../evil.txt", "/tmp/evil-abs.txt", "a/../../evil.txt"])
def test_zip_slip_entries_are_refused_before_anything_is_written(tmp_path, entry):
    archive = tmp_path / "slip.ssp"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("SystemStructure.ssd", "<x/>")
        zf.writestr(entry, "owned")
    target = tmp_path / "target"
    target.mkdir()
    done = run_cli(str(archive), "--out", str(tmp_path / "x.csv"), cwd=tmp_path)
    assert done.returncode == 2 and "refused" in done.stderr
    with pytest.raises(InputError, match="refused"):
        safe_extract(archive, target)
    assert list(target.iterdir()) == []
    assert not (tmp_path / "evil.txt").exists()


def test_corrupt_archive_is_bad_input(tmp_path):
    bad = tmp_path / "corrupt.ssp"
    bad.write_bytes(b"not a zip")
    done = run_cli(str(bad), cwd=tmp_path)
    assert done.returncode == 2 and "not a readable archive" in done.stderr


def test_fmu_without_a_linux_binary_is_bad_input(fmu_dir, tmp_path):
    windows_only = tmp_path / "AUVPlant.fmu"
    with (
        zipfile.ZipFile(fmu_dir / "AUVPlant.fmu") as src,
        zipfile.ZipFile(windows_only, "w") as dst,
    ):
        for name in src.namelist():
            if not name.startswith("binaries/linux64/"):
                dst.writestr(name, src.read(name))
    done = run_cli(
        "helix", "--plant", str(windows_only), "--out", str(tmp_path / "x.csv"), cwd=tmp_path
    )
    assert done.returncode == 2
    assert "no binary for linux64" in done.stderr and "win64" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_zip_slip_fmu_is_refused(fmu_dir, tmp_path):
    evil = tmp_path / "AUVPlant.fmu"
    with zipfile.ZipFile(fmu_dir / "AUVPlant.fmu") as src, zipfile.ZipFile(evil, "w") as dst:
        for name in src.namelist():
            dst.writestr(name, src.read(name))
        dst.writestr("../../escaped.txt", "owned")
    done = run_cli("helix", "--plant", str(evil), "--out", str(tmp_path / "x.csv"), cwd=tmp_path)
    assert done.returncode == 2 and "refused" in done.stderr
    # the master extracts under the temporary folder: ../../ from there is the root
    assert not Path("/escaped.txt").exists() and not (tmp_path.parent / "escaped.txt").exists()


@pytest.mark.parametrize(
    ("old", "new"),
    [(b'stopTime="60.0"', b'stopTime="abc"'), (b'baseStepSize="0.01"', b'stepSize="0.01"')],
)
def test_malformed_ssd_is_one_line_bad_input(exported, tmp_path, old, new):
    ssp, *_ = exported
    bad = tmp_path / "bad.ssp"
    _rewrite(ssp, bad, old, new)
    before = set(Path(tempfile.gettempdir()).glob("cosim-ssp-*"))
    done = run_cli(str(bad), cwd=tmp_path)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert set(Path(tempfile.gettempdir()).glob("cosim-ssp-*")) <= before  # nothing left


def test_export_without_built_fmus_says_build(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_FMU_DIR", str(tmp_path / "empty"))
    for command in ("export-ssp", "export-osp"):
        done = run_cli(command, "helix", "--out", str(tmp_path / f"x-{command}"))
        assert (
            done.returncode == 2
            and "python -m cosim build" in done.stderr
            and "COSIM_FMU_DIR" in done.stderr
        ), done.stderr


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        (
            b"<ssd:Elements>",
            b'<ssd:Elements><ssd:System name="inner" />',
            "nested system 'inner' is not supported",
        ),
        (
            b'<ssd:ParameterBinding source="resources/parameters/reference.ssv" />',
            b'<ssd:ParameterBinding prefix="reference." '
            b'source="resources/parameters/reference.ssv" />',
            "parameter binding prefix 'reference.' is not supported",
        ),
        (
            b'<ssd:ParameterBinding source="resources/parameters/reference.ssv" />',
            b'<ssd:ParameterBinding type="application/x-other" '
            b'source="resources/parameters/reference.ssv" />',
            "parameter binding of type 'application/x-other' is not supported",
        ),
        (
            b'type="application/x-fmu-sharedlibrary" source="resources/ReferenceTrajectory.fmu"',
            b'type="application/x-ssp-package" source="resources/ReferenceTrajectory.fmu"',
            "of type 'application/x-ssp-package' is not supported",
        ),
    ],
)
def test_what_load_ssp_does_not_support_is_refused_not_dropped(
    exported, tmp_path, old, new, needle
):
    from cosim import cli

    ssp, *_ = exported
    bad = tmp_path / "bad.ssp"
    _rewrite(ssp, bad, old, new)
    with pytest.raises(InputError, match=needle):
        load_ssp(bad, api.catalog(), workdir=tmp_path / "x")
    assert cli.main([str(bad), "--out", str(tmp_path / "x.csv")]) == 2
    assert not (tmp_path / "x.csv").exists()


def test_roles_and_metric_options_survive_the_archive(fmu_dir, tmp_path):
    """An exported survey keeps its components' roles (so --replace plant=... works on the
    archive) and its [metrics] windows (so its metrics are taken as the scenario's)."""
    from cosim import api, cli

    path = tmp_path / "survey.ssp"
    assert cli.main(["export-ssp", "survey", "--out", str(path)]) == 0
    sc = load_ssp(path, api.catalog(), workdir=tmp_path / "x")
    shipped = api.load("survey")
    assert [(c.name, c.role) for c in sc.components] == [
        (c.name, c.role) for c in shipped.components
    ]
    assert sc.metric_options == shipped.metric_options == {"after": 40.0}
    assert api.metric_options(path) == {"after": 40.0}
    swapped = api.prepare(path, replace={"plant": fmu_dir / "AUVPlantRealistic.fmu"})
    try:
        assert swapped.component("plant").fmu.name == "AUVPlantRealistic.fmu"
    finally:
        api.cleanup(swapped)
