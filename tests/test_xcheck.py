"""xcheck: one exported archive in our master, libcosim and ecos; what they cannot run is
refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import helix_text, run_cli

from cosim import simulate
from cosim.interop.engines import recorded, run_libcosim

STOP = "10"


@pytest.fixture(scope="module")
def checked(fmu_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("xcheck")
    out = root / "x.json"
    # its own TMPDIR, empty again after: no ecos_ssp_* folder (ecos leaves them) stays
    done = run_cli("xcheck", "helix", "--stop", STOP, "--out", str(out), tmpdir=root / "tmp")
    return done, json.loads(out.read_text())


def test_the_engines_agree_on_the_plant_and_the_reference(checked):
    done, found = checked
    assert done.returncode == 0, done.stderr
    assert found["compared"][:7] == [f"plant.{v}" for v in ("x", "y", "z", "psi", "u", "w", "r")]
    assert all(c.startswith(("plant.", "reference.")) for c in found["compared"])
    assert set(found["differences"]) == {"cosim-libcosim", "cosim-ecos", "libcosim-ecos"}
    for rows in found["differences"].values():
        assert max(rows.values()) < 1e-9
    lines = done.stdout.splitlines()
    assert lines[-2].startswith("compared: the outputs of the plant and the reference from t1")
    assert lines[-1].endswith("within --tol 1e-09")


def test_xcheck_agrees_with_the_engines_own_comparison(checked, fmu_dir, tmp_path):
    """The figures xcheck reports for our master against libcosim are those of running the
    scenario (Jacobi) and libcosim directly, as tests/test_engines.py does."""
    _, found = checked
    path = tmp_path / "helix-jacobi.toml"
    path.write_text(helix_text().replace('algorithm = "gauss-seidel"', 'algorithm = "jacobi"'))
    ours = recorded(simulate(path, stop=float(STOP))[0])
    theirs = run_libcosim(path, stop=float(STOP))
    for column, value in found["differences"]["cosim-libcosim"].items():
        direct = np.max(np.abs(ours[column].to_numpy()[1:] - theirs[column].to_numpy()[1:]))
        assert value == pytest.approx(direct, abs=1e-13), column


def test_above_tol_exits_1(fmu_dir):
    done = run_cli("xcheck", "helix", "--stop", "1", "--tol", "1e-30")
    assert done.returncode == 1
    assert "above --tol 1e-30" in done.stdout.splitlines()[-1]
    assert "**over**" in done.stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("helix-thruster-loss",), "xcheck: scenario helix-thruster-loss has 1 events"),
        (("helix", "--fmu-dir", "FMU3"), "xcheck: reference (ReferenceTrajectory.fmu) is FMI 3.0"),
    ],
    ids=["events", "fmi3"],
)
def test_what_the_other_engines_cannot_run_is_refused(fmu_dir, fmu3_dir, args, needle):
    args = tuple(str(fmu3_dir) if a == "FMU3" else a for a in args)
    done = run_cli("xcheck", *args, "--stop", "1")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [f"cosim: error: {needle}" + _rest(needle)]


def _rest(needle: str) -> str:
    if needle.startswith("xcheck: scenario"):
        return ": libcosim and ecos run none of them"
    return ": libcosim runs FMI 1.0 and 2.0 FMUs only"
