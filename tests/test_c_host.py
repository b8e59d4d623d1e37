"""The controller FMUs in a non-Python host: a small C program (tests/c_host/fmi2_host.c)
runs NeuroVelocityController, and the whole controller AUVController, for 100 steps on
inputs recorded with our fmpy master and must reproduce its recorded outputs. The host
preloads the interpreter's libpython, which pythonfmu's binary needs but does not link
(docs/drop-in.md)."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT
from fmpy import extract, read_model_description

from cosim import run_scenario

INPUTS = ["x", "y", "z", "psi", "u", "w", "r", "x_d", "y_d", "z_d", "psi_d", "u_d", "w_d", "r_d"]
#: model, the scenario recording its inputs and outputs, the outputs compared
HOSTED = (
    ("NeuroVelocityController", "helix", ["u_c", "w_c", "r_c", "u_c_dot", "w_c_dot", "r_c_dot"]),
    ("AUVController", "helix-controller", ["T1", "T2", "T3", "T4", "u_c", "r_c", "tau_N"]),
)
PLANT_SIDE = INPUTS[:7]


def libpython() -> Path:
    path = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    assert path.is_file(), f"{path}: this interpreter has no shared libpython"
    return path


@pytest.mark.parametrize(("model_id", "scenario", "outputs"), HOSTED, ids=[h[0] for h in HOSTED])
def test_c_host_reproduces_the_controller_outputs(model_id, scenario, outputs, fmu_dir, tmp_path):
    exe = tmp_path / "fmi2_host"
    subprocess.run(
        ["gcc", "-O2", "-o", str(exe), str(ROOT / "tests/c_host/fmi2_host.c"), "-ldl"], check=True
    )
    df = run_scenario(scenario, stop=1.0)  # 100 steps, Gauss-Seidel
    fmu = fmu_dir / f"{model_id}.fmu"
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(fmu), str(tmp_path / "unzipped"))
    # GS: at step k the controller sees the plant at t_{k-1} and the reference at t_k
    lines = [" ".join(repr(float(df[c].iloc[0])) for c in INPUTS)]
    for k in range(1, len(df)):
        lines.append(
            " ".join(repr(float(df[c].iloc[k - 1 if c in PLANT_SIDE else k])) for c in INPUTS)
        )
    env = {**os.environ, "LD_PRELOAD": str(libpython()), "PYTHONHOME": sys.base_prefix}
    env.pop("PYTHONPATH", None)
    done = subprocess.run(
        [
            str(exe),
            str(Path(unzip).resolve()),
            model_id,
            md.guid,
            "0.01",
            str(len(INPUTS)),
            str(len(outputs)),
            ",".join(str(vr[n]) for n in INPUTS),
            ",".join(str(vr[n]) for n in outputs),
        ],
        input="\n".join(lines) + "\n",
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    got = np.array([[float(v) for v in line.split(",")] for line in done.stdout.split()])
    assert got.shape == (101, len(outputs))
    expected = df[outputs].to_numpy()
    assert np.abs(got - expected).max() < 1e-12
