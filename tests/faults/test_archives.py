"""Untrusted archives and paths: refused before anything is written, one line, exit 2."""

from __future__ import annotations

import stat
import zipfile

import pytest

from cosim import api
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
    checked = cosim("check", str(tmp_path / "Evil.fmu"), "--role", "plant")  # as run does
    assert checked.returncode == 2, checked.stdout
    assert checked.stderr.count("\n") == 1 and "points outside the archive" in checked.stderr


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


def test_an_archive_too_large_to_extract_is_refused_before_writing(fmu_dir, tmp_path, monkeypatch):
    """A small FMU of a huge entry (the cap lowered here: a real 2 GiB bomb takes long to
    make) is refused by its declared sizes, before anything is written."""
    from cosim.base import archives

    monkeypatch.setattr(archives, "MAX_BYTES", 100_000)
    target = tmp_path / "x"
    target.mkdir()
    with pytest.raises(archives.ResourceError, match="would extract to .* GiB, more than"):
        archives.safe_extract(fmu_dir / "AUVPlant.fmu", target)
    assert list(target.iterdir()) == []


def test_an_fmu_with_a_corrupt_entry_is_one_line(fmu_dir, tmp_path):
    import zipfile

    bad = tmp_path / "Corrupt.fmu"
    with zipfile.ZipFile(fmu_dir / "AUVPlant.fmu") as src, zipfile.ZipFile(bad, "w") as dst:
        for info in src.infolist():
            dst.writestr(info, src.read(info))
    data = bytearray(bad.read_bytes())
    with zipfile.ZipFile(bad) as zf:  # flip a byte inside the binary's stored data
        info = next(i for i in zf.infolist() if i.filename.endswith(".so"))
        offset = info.header_offset + 30 + len(info.filename) + len(info.extra) + 100
    data[offset] ^= 0xFF
    bad.write_bytes(bytes(data))
    done = cosim(
        "helix", "--replace", f"plant={bad}", "--stop", "0.1", "--out", str(tmp_path / "x.csv")
    )
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert "is corrupt" in line and "Traceback" not in done.stderr


def test_a_base_that_links_out_of_its_folder_is_refused(tmp_path):
    from cosim.base.errors import InputError

    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "secret.toml").write_text("stop_time = 1.0\n")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "base.toml").symlink_to(outside / "secret.toml")
    (mine / "s.toml").write_text('base = "base.toml"\n')
    with pytest.raises(InputError, match="is a link out of its folder"):
        api.load(mine / "s.toml")


def _with_description(fmu_dir, tmp_path, extra_variables: int):
    """AUVPlant.fmu whose model description declares ``extra_variables`` more outputs."""
    wide = tmp_path / "Wide.fmu"
    extra = "".join(
        f'<ScalarVariable name="extra{i}" valueReference="{10_000 + i}" causality="local" '
        'variability="continuous"><Real/></ScalarVariable>'
        for i in range(extra_variables)
    )
    with zipfile.ZipFile(fmu_dir / "AUVPlant.fmu") as src, zipfile.ZipFile(wide, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b"</ModelVariables>", extra.encode() + b"</ModelVariables>")
            dst.writestr(item, data)
    return wide


def test_an_fmu_of_too_many_variables_is_refused_before_it_runs(fmu_dir, tmp_path):
    from cosim.fmi.fmu_files import MAX_VARIABLES

    wide = _with_description(fmu_dir, tmp_path, MAX_VARIABLES)  # 34 of its own on top
    done = cosim(
        "helix", "--replace", f"plant={wide}", "--stop", "0.1", "--out", str(tmp_path / "x.csv")
    )
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert f"variables, more than {MAX_VARIABLES}; refused" in line
    assert not (tmp_path / "x.csv").exists()


def test_an_fmu_of_a_huge_model_description_is_refused_unread(fmu_dir, tmp_path, monkeypatch):
    """The cap lowered here (a 64 MiB description takes long to write): its declared size
    is checked before it is parsed."""
    from cosim.fmi import fmu_files

    monkeypatch.setattr(fmu_files, "MAX_DESCRIPTION_BYTES", 50_000)
    wide = _with_description(fmu_dir, tmp_path, 1000)
    with pytest.raises(fmu_files.ResourceError, match="modelDescription.xml of .* MiB"):
        fmu_files.model_description(wide)
    assert fmu_files.model_description(fmu_dir / "AUVPlant.fmu").modelIdentifier == "AUVPlant"
