"""converge: the observed order of the co-simulation in its communication step, and the
Richardson estimate of the error at h, checked against a finer run."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_cli

from cosim.api import simulate
from cosim.config.options import RunOptions
from cosim.tools import converge

PLANT = ("x", "y", "z", "psi", "u", "w", "r")


@pytest.fixture(scope="module")
def helix(fmu_dir):
    return converge.measure("helix", options=RunOptions(stop=10.0))


def test_the_observed_order_is_one(helix):
    by_name = {s.name: s for s in converge.signals(helix)}
    for name in PLANT:
        assert by_name[name].order == pytest.approx(1.0, abs=0.05), name
    assert np.median(converge.orders(helix)) == pytest.approx(1.0, abs=0.02)
    # the reference is a function of time alone: the same at every h, to round-off
    assert np.isnan(by_name["x_d"].order) and by_name["x_d"].d_h < 1e-12


def test_richardson_predicts_a_run_eight_times_finer(helix, fmu_dir):
    """With order p the run at h/8 differs from the run at h by (1 - 2**-3p) times the
    estimated error at h: measured, not assumed."""
    coarse, _ = simulate("helix", stop=10.0)
    fine, _ = simulate("helix", stop=10.0, step=0.01 / 8)
    by_name = {s.name: s for s in converge.signals(helix)}
    for name in ("x", "y", "psi", "u"):
        j = coarse.columns.index(name)
        actual = np.max(np.abs(coarse.data[:, j] - fine.data[::8, j]))
        s = by_name[name]
        predicted = s.error_h * (1.0 - 2.0 ** (-3 * s.order))
        assert actual == pytest.approx(predicted, rel=0.05), name


def test_gauss_seidel_and_jacobi_differ_by_the_coupling_lead(helix):
    by_name = {s.name: s for s in converge.signals(helix)}
    for name in PLANT:
        assert by_name[name].coupling > by_name[name].d_h > 0  # same order, other constant


def test_the_command_writes_table_json_plot_and_judges_tol(fmu_dir, tmp_path):
    args = ("converge", "helix", "--stop", "5", "--signals", "x,y,z,psi", "--quiet")
    met = run_cli(*args, "--tol", "0.05", "--out", str(tmp_path / "a"))
    assert met.returncode == 0, met.stderr
    assert met.stdout.splitlines()[0].startswith("| signal | unit | d(h, h/2) |")
    assert met.stdout.splitlines()[-1].endswith("meets --tol 0.05")
    found = json.loads((tmp_path / "a" / "converge.json").read_text())
    assert found["step_size"] == 0.01 and found["judged"] == ["x", "y", "z", "psi"]
    assert (tmp_path / "a" / "converge.png").stat().st_size > 10_000
    missed = run_cli(*args, "--tol", "1e-6", "--out", str(tmp_path / "b"))
    assert missed.returncode == 1
    assert "4 signals above --tol 1e-06 (x, y, z, psi)" in missed.stdout.splitlines()[-1]


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (("--signals", "nope"), "--signals: 'nope' is not a recorded signal of helix"),
        (("--tol", "-1"), "--tol must be positive, not -1.0"),
        (("--step", "0.03"), "is not a whole number of steps of 0.03"),
    ],
)
def test_bad_converge_input_is_one_line(fmu_dir, tmp_path, extra, needle):
    done = run_cli("converge", "helix", "--stop", "1", "--quiet", *extra, "--out", str(tmp_path))
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and needle in done.stderr, done.stderr
    assert not (tmp_path / "converge.json").exists()


def test_a_signal_that_does_not_converge_never_meets_tol():
    rows = [
        dict(name="a", unit="m", d_h=1e-3, d_h2=5e-4, order=1.0, error_h=2e-3, coupling=0.0),
        dict(name="b", unit="m", d_h=1e-3, d_h2=2e-3, order=-1.0, error_h=1e-3, coupling=0.0),
    ]
    found = {"scenario": "s", "step_size": 0.01, "algorithm": "gauss-seidel",
             "other_algorithm": "jacobi", "signals": rows}  # fmt: skip
    assert converge.meets(found, 0.01, ["a"]) and not converge.meets(found, 0.01)
    line = converge.verdict(found, 0.01)
    assert "not converging at this h: b" in line and line.endswith("(b)")
    table = converge.table(found, 0.01, ["a"]).splitlines()
    assert table[2].endswith("| yes |") and table[3].endswith("|  |")
