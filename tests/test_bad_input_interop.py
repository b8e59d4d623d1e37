"""Bad input to the interop features (exports, --replace, role contracts, plugins, scenario
bases, SSP archives, run timeouts), each attack kept as a test: one line and exit 2, before
anything is written."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import pytest
from conftest import SCENARIOS, run_cli

from cosim import api
from cosim.base.errors import InputError
from cosim.config import scenario as scenarios


def _bad(done, *needles: str) -> str:
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    assert "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------------------ export --
def test_an_export_refuses_two_fmus_of_one_file_name(fmu_dir, tmp_path):
    alias = tmp_path / "alias"
    alias.mkdir()
    shutil.copy(fmu_dir / "AUVPlantRealistic.fmu", alias / "AdaptiveSMC.fmu")
    for command, out in (("export-ssp", tmp_path / "d.ssp"), ("export-osp", tmp_path / "o")):
        done = run_cli(
            command, "helix", "--replace", f"plant={alias / 'AdaptiveSMC.fmu'}", "--out", str(out)
        )
        _bad(done, "have the same file name")
        assert not out.exists()


def test_an_export_checks_the_wiring_as_a_run_does(fmu_dir, tmp_path):
    for command, out in (("export-ssp", tmp_path / "b.ssp"), ("export-osp", tmp_path / "o")):
        done = run_cli(
            command, "helix", "--replace", f"plant={fmu_dir / 'AdaptiveSMC.fmu'}", "--out", str(out)
        )
        _bad(done, "has no Real output 'x'")
        assert not out.exists()


def test_a_replacement_given_twice_is_refused(fmu_dir, tmp_path):
    real = fmu_dir / "AUVPlantRealistic.fmu"
    for args in (
        ["--plant", str(real), "--replace", f"plant={real}"],
        ["--replace", f"plant={real}", "--replace", f"plant={real}"],
    ):
        done = run_cli("helix", "--stop", "0.1", *args, "--out", str(tmp_path / "x.csv"))
        _bad(done, "--replace plant is given twice")
        assert not (tmp_path / "x.csv").exists()


def test_a_campaign_whose_replacement_does_not_fit_fails_before_any_run(fmu_dir, tmp_path):
    campaign = tmp_path / "c.toml"
    campaign.write_text(
        f'scenario = "{SCENARIOS / "helix.toml"}"\nstop_time = 0.1\n'
        'replace = { plant = "AdaptiveSMC" }\n'
        '[vary]\n"velocity.k_v" = { values = [0.5] }\n'
    )
    done = run_cli("sweep", str(campaign), "--out", str(tmp_path / "o"))
    _bad(done, "has no Real output 'x'")
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- contracts --
@pytest.mark.parametrize(
    "document",
    [
        {"format": "cosim-contracts/1", "fmus": {}},
        {"format": "cosim-contracts/1", "roles": {}},
        {"format": "cosim-contracts/1", "fmus": {}, "roles": []},
        {"format": "cosim-contracts/1", "fmus": {}, "roles": {"plant": 5}},
        {
            "format": "cosim-contracts/1",
            "fmus": {},
            "roles": {"plant": {"model": 7, "required": {}}},
        },
        {"format": "cosim-contracts/1", "fmus": {}, "roles": {"plant": {"model": "A"}}},
        {
            "format": "cosim-contracts/1",
            "fmus": {},
            "roles": {"plant": {"model": "A", "required": {"x": "output"}}},
        },
        {
            "format": "cosim-contracts/1",
            "fmus": {},
            "roles": {"plant": {"model": "A", "required": {"x": [1, 2]}}},
        },
        {
            "format": "cosim-contracts/1",
            "fmus": {},
            "roles": {"plant": {"model": "A", "required": {}, "optional": 3}},
        },
    ],
)
def test_a_contract_file_of_the_wrong_shape_is_one_line(fmu_dir, tmp_path, document):
    contract = tmp_path / "c.json"
    contract.write_text(json.dumps(document))
    done = run_cli(
        "check", str(fmu_dir / "AUVPlant.fmu"), "--role", "plant", "--contract", str(contract)
    )
    _bad(done, str(contract))


# ----------------------------------------------------------------------------- plugins --
@pytest.mark.parametrize(
    ("source", "target", "needle"),
    [
        (
            "def register(registry):\n    raise RuntimeError('boom')\n",
            "badplug:register",
            "failed to register: RuntimeError: boom",
        ),
        (
            "def register(registry):\n    pass\nregister2 = 3\n",
            "badplug:register2",
            "is not a function",
        ),
        ("def register(:\n", "badplug:register", "cannot be loaded: SyntaxError"),
        ("raise ValueError('at import')\n", "badplug:register", "cannot be loaded: ValueError"),
        ("", ":register", "cannot be loaded"),
        (
            "from cosim.base.plugins import Command\n"
            "def register(registry):\n"
            "    registry.add_command(Command('run', '', '', lambda p: None, lambda a: 0))\n",
            "badplug:register",
            "command 'run' is registered already",
        ),
        ("", "auv_study.plugin:register,auv_study.plugin:register", "registered already"),
    ],
)
def test_a_broken_plugin_is_one_line(tmp_path, monkeypatch, source, target, needle):
    (tmp_path / "badplug.py").write_text(source)
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    monkeypatch.setenv("COSIM_PLUGINS", target)
    _bad(run_cli("list", process=True, cwd=tmp_path), needle)


# ------------------------------------------------------------------------------ bases --
def test_bases_in_a_cycle_are_named_as_one(tmp_path):
    (tmp_path / "a.toml").write_text('base = "b.toml"\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\n')
    with pytest.raises(InputError, match=r"in a cycle: a\.toml -> b\.toml -> a\.toml"):
        api.load(tmp_path / "a.toml")


def test_an_unaskable_scenario_folder_is_skipped_not_a_traceback(fmu_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_SCENARIO_DIR", "/tmp/" + "a" * 300)  # ENAMETOOLONG
    listed = run_cli("list")
    assert listed.returncode == 0 and "helix " in listed.stdout, listed.stderr
    done = run_cli("helix", "--stop", "0.05", "--out", str(tmp_path / "h.csv"))
    assert done.returncode == 0, done.stderr


def test_a_folder_named_like_a_scenario_is_not_listed(tmp_path, monkeypatch):
    (tmp_path / "adir.toml").mkdir()
    monkeypatch.setenv("COSIM_SCENARIO_DIR", str(tmp_path))
    assert "adir" not in scenarios.available(api.catalog())


# -------------------------------------------------------------------------------- SSP --
def _rewrite(src: Path, dst: Path, old: bytes, new: bytes) -> None:
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w") as b:
        for name in a.namelist():
            data = a.read(name)
            if name.endswith(".ssd"):
                assert old in data, old
                data = data.replace(old, new, 1)
            b.writestr(name, data)


@pytest.fixture(scope="module")
def archive(fmu_dir, tmp_path_factory):
    path = tmp_path_factory.mktemp("ssp12") / "h.ssp"
    assert run_cli("export-ssp", "helix", "--out", str(path)).returncode == 0
    return path


def test_two_components_of_one_name_in_an_ssd_are_refused(archive, tmp_path):
    bad = tmp_path / "two.ssp"
    _rewrite(archive, bad, b'<ssd:Component name="velocity"', b'<ssd:Component name="reference"')
    _bad(run_cli(str(bad), "--out", str(tmp_path / "x.csv")), "two components are called")


def test_a_connection_geometry_is_not_a_transformation(archive, tmp_path):
    ok = tmp_path / "geometry.ssp"
    _rewrite(
        archive,
        ok,
        b'endConnector="x_d" />',
        b'endConnector="x_d"><ssd:ConnectionGeometry pointsX="0" pointsY="0" /></ssd:Connection>',
    )
    done = run_cli(str(ok), "--stop", "0.05", "--out", str(tmp_path / "g.csv"))
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("value", ["0", "-1", "nan", '"soon"'])
def test_a_bad_run_timeout_is_one_line(fmu_dir, tmp_path, value):
    campaign = tmp_path / "c.toml"
    campaign.write_text(
        f'scenario = "{SCENARIOS / "helix.toml"}"\nstop_time = 0.1\n'
        f"run_timeout = {value}\n"
        '[vary]\n"velocity.k_v" = { values = [0.5] }\n'
    )
    _bad(run_cli("sweep", str(campaign), "--out", str(tmp_path / "o")), "run_timeout")
    assert not (tmp_path / "o").exists()


def test_a_bad_run_timeout_option_is_one_line(fmu_dir, tmp_path):
    campaign = tmp_path / "c.toml"
    campaign.write_text(
        f'scenario = "{SCENARIOS / "helix.toml"}"\nstop_time = 0.1\n'
        '[vary]\n"velocity.k_v" = { values = [0.5] }\n'
    )
    done = run_cli("sweep", str(campaign), "--out", str(tmp_path / "o"), "--run-timeout", "0")
    _bad(done, "--run-timeout must be positive")
