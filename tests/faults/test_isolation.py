"""Two builds of an FMU with different code in one process never run each other's code."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.api import prepare, simulate
from cosim.base.errors import InputError
from faults.helpers import ROOT, scenario_with

#: A ThrusterAllocation whose allocation part doubles its commands.
DOUBLED = """
from auv_fmu.allocation import COMMANDS, Allocation
from auv_fmu.parts import PartsSlave


class Doubled(Allocation):
    def compute_outputs(self, s):
        super().compute_outputs(s)
        s.put(COMMANDS, [2.0 * getattr(s, n) for n in COMMANDS])


class ThrusterAllocation(PartsSlave):
    \"\"\"The allocation, doubled.\"\"\"

    PARTS = (Doubled,)
"""


@pytest.fixture(scope="module")
def doubled(tmp_path_factory) -> Path:
    """ThrusterAllocation.fmu built from a script whose commands are doubled."""
    where = tmp_path_factory.mktemp("doubled")
    script = where / "thruster_allocation.py"
    script.write_text(DOUBLED)
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "build.py"),
            "--script",
            str(script),
            "--model-id",
            "ThrusterAllocation",
            "--out",
            str(where / "out"),
        ],
        check=True,
        capture_output=True,
    )
    return where / "out" / "ThrusterAllocation.fmu"


def _command(path: Path, name: str, where: Path) -> float:
    """T1 of a fresh instance of ``path`` for tau_X = 240 N (extracted below ``where``)."""
    md = read_model_description(str(path))
    unzipdir = extract(str(path), tempfile.mkdtemp(prefix="isolation-", dir=where))
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipdir,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setReal([vrs["tau_X"]], [240.0])
        slave.exitInitializationMode()
        return slave.getReal([vrs["T1"]])[0]
    finally:
        slave.terminate()
        slave.fmi2FreeInstance(slave.component)  # the extraction stays: its modules are loaded


def test_two_builds_with_different_code_each_run_their_own(fmu_dir, doubled, tmp_path):
    original = fmu_dir / "ThrusterAllocation.fmu"
    assert (
        read_model_description(str(original)).coSimulation.modelIdentifier
        == read_model_description(str(doubled)).coSimulation.modelIdentifier
    )
    assert _command(original, "a", tmp_path) == pytest.approx(1.0)
    assert _command(doubled, "b", tmp_path) == pytest.approx(2.0)
    assert _command(original, "c", tmp_path) == pytest.approx(1.0)  # and back


def test_the_master_runs_both_builds_in_one_process(fmu_dir, doubled, tmp_path):
    shutil.copy(doubled, tmp_path / "Doubled.fmu")
    sc = scenario_with(tmp_path, {'fmu = "ThrusterAllocation"': 'fmu = "Doubled.fmu"'})
    plain, _ = simulate("helix", stop=0.01)
    twice, _ = simulate(sc, stop=0.01)
    t1 = plain.columns.index("T1")
    assert twice.data[0, t1] == pytest.approx(2 * plain.data[0, t1], rel=1e-12)


def _colliding(doubled: Path, original: Path, where: Path) -> Path:
    """``doubled`` with its package renamed to the original's name, content still its own."""
    with zipfile.ZipFile(original) as zf:
        theirs = next(
            n.split("/")[1]
            for n in zf.namelist()
            if n.startswith("resources/auv_") and n.endswith("/__init__.py")
        )
    out = where / "Colliding.fmu"
    with zipfile.ZipFile(doubled) as src, zipfile.ZipFile(out, "w") as dst:
        ours = next(
            n.split("/")[1]
            for n in src.namelist()
            if n.startswith("resources/auv_") and n.endswith("/__init__.py")
        )
        for item in src.infolist():
            data = src.read(item)
            if item.filename.endswith(".py"):
                data = data.replace(ours.encode(), theirs.encode())
            if item.filename.endswith("/allocation.py"):
                data += b"\n# this build's own allocation module\n"
            dst.writestr(re.sub(ours, theirs, item.filename), data)
    return out


def test_a_module_name_clash_with_other_code_is_refused(fmu_dir, doubled, tmp_path):
    _colliding(doubled, fmu_dir / "ThrusterAllocation.fmu", tmp_path)
    sc = scenario_with(tmp_path, {'fmu = "ThrusterAllocation"': 'fmu = "Colliding.fmu"'})
    simulate("helix", stop=0.01)  # loads the original's package
    with pytest.raises(
        InputError,
        match=r"its Python module 'auv_thrusterallocation_\w+' "
        r"differs from the one already loaded",
    ):
        simulate(prepare(sc), stop=0.01)
