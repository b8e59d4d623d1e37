"""Untrusted archives and paths: refused before anything is written, one line, exit 2."""

from __future__ import annotations

import stat
import zipfile

import pytest

from faults.helpers import cosim, helix_text, scenario_with


def _evil_fmu(fmu_dir, tmp_path, entry: zipfile.ZipInfo | str, data: bytes = b"x"):
    """AUVPlant.fmu with one more entry, placed in the scenario's folder."""
    evil = tmp_path / "Evil.fmu"
    with zipfile.ZipFile(fmu_dir / "AUVPlant.fmu") as src, zipfile.ZipFile(evil, "w") as dst:
        for item in src.infolist():
            dst.writestr(item, src.read(item))
        dst.writestr(entry, data)
    return evil


def _symlink(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


@pytest.mark.parametrize(
    "entry",
    [
        "../../escaped.txt",
        "/tmp/escaped-absolute.txt",
        "resources/../../escaped.txt",
        _symlink("resources/link"),
        "C:/escaped.txt",
    ],
    ids=["dotdot", "absolute", "nested-dotdot", "symlink", "drive"],
)
def test_an_fmu_with_an_entry_outside_its_folder_is_refused(fmu_dir, tmp_path, entry):
    _evil_fmu(fmu_dir, tmp_path, entry, b"/etc/passwd")
    sc = scenario_with(tmp_path, {'fmu = "AUVPlant"': 'fmu = "Evil.fmu"'})
    proc = cosim("run", str(sc), "--stop", "0.1", "--out", str(tmp_path / "out.csv"))
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "refused" in proc.stderr
    assert not list(tmp_path.parent.rglob("escaped*"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Evil.fmu", "faulty.toml"]


@pytest.mark.parametrize("fmu", ["../AUVPlant.fmu", "/usr/lib/AUVPlant.fmu"])
def test_a_scenario_cannot_point_outside_its_folder_and_the_build_folder(tmp_path, fmu):
    sc = scenario_with(tmp_path, {'fmu = "AUVPlant"': f'fmu = "{fmu}"'})
    proc = cosim("run", str(sc), "--stop", "0.1", "--out", str(tmp_path / "out.csv"))
    assert proc.returncode == 2
    assert "is outside the scenario's folder and the build folder" in proc.stderr


def test_a_campaign_cannot_point_outside_its_folder_and_the_scenarios(tmp_path):
    (tmp_path / "camp").mkdir()
    (tmp_path / "elsewhere.toml").write_text(helix_text())
    campaign = tmp_path / "camp" / "c.toml"
    campaign.write_text('scenario = "../elsewhere.toml"\nruns = 1\n')
    proc = cosim("sweep", str(campaign), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert "outside the campaign's folder and the scenario folders" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_a_scenario_file_is_data_never_code(tmp_path):
    sc = tmp_path / "code.toml"
    sc.write_text("name = \"__import__('os').system('touch pwned')\"\n")
    proc = cosim("run", str(sc), cwd=tmp_path)
    assert proc.returncode == 2 and not (tmp_path / "pwned").exists()
