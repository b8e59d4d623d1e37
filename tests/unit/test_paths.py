"""Where the engine looks for built FMUs: the checkout's build/fmus from any working folder
(where the build writes them), COSIM_FMU_DIR over it."""

from __future__ import annotations

from conftest import ROOT

from auv_study import fmu_build
from cosim.config import paths


def test_a_checkout_finds_its_own_fmus_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.delenv("COSIM_FMU_DIR", raising=False)
    monkeypatch.chdir(tmp_path)
    assert paths.CHECKOUT == ROOT
    assert paths.fmu_dir() == ROOT / "build" / "fmus"
    assert fmu_build.default_out(2) == ROOT / "build" / "fmus"
    assert fmu_build.default_out(3) == ROOT / "build" / "fmus3"


def test_cosim_fmu_dir_is_where_the_engine_looks_and_the_build_writes(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_FMU_DIR", str(tmp_path / "mine"))
    assert paths.fmu_dir() == tmp_path / "mine" == fmu_build.default_out(2)
