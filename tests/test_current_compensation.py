"""The current compensation in the FMUs (controller hybrid-current): it holds the helix in a
current inside the envelope where the paper's law keeps an offset, costs nothing in still
water, and is the same in both FMI versions and in the one-FMU controller."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from auv_study.envelope import table
from auv_study.metrics import metrics
from cosim import run_scenario
from cosim.config import paths


def _error_last(df, seconds: float = 10.0) -> float:
    return metrics(df, last=seconds)["max_position_error_last"]


@pytest.fixture(scope="module")
def stepped(fmu_dir):
    """The helix after a 0.15 m/s current step at 20 s: the paper's law and the compensation."""
    return {c: run_scenario("helix-current", controller=c) for c in ("hybrid", "hybrid-current")}


def test_it_holds_the_helix_after_a_current_step(stepped):
    paper = metrics(stepped["hybrid"], event_time=20.0, within=0.1)
    ours = metrics(stepped["hybrid-current"], event_time=20.0, within=0.1)
    assert paper["max_position_error_last"] > 0.3  # the offset the paper's law keeps
    assert ours["max_position_error_last"] < 0.1
    assert ours["recovery_time"] < 20.0
    assert max(ours[f"peak_T{i}"] for i in range(1, 5)) <= 1.0
    v = stepped["hybrid-current"][["Vc_x_hat", "Vc_y_hat"]].to_numpy()
    assert np.abs(v[-1] - 0.15 / np.sqrt(2)).max() < 0.005  # towards north-east
    assert np.abs(v[stepped["hybrid-current"].time < 20.0]).max() < 0.005  # still water first
    assert (stepped["hybrid"][["Vc_x_hat", "Vc_y_hat"]] == 0.0).all().all()


def test_in_still_water_it_costs_nothing(fmu_dir):
    paper = run_scenario("helix", controller="hybrid")
    ours = run_scenario("helix", controller="hybrid-current")
    assert abs(_error_last(ours) - _error_last(paper)) < 0.005
    assert np.abs(ours[["Vc_x_hat", "Vc_y_hat"]].to_numpy()).max() < 0.005
    for c in ("T1", "T2", "T3", "T4"):
        assert abs(np.abs(ours[c]).max() - np.abs(paper[c]).max()) < 0.01


def test_both_fmi_versions_and_the_one_fmu_controller_carry_it(fmu_dir, fmu3_dir, tmp_path):
    two = run_scenario("helix-current", controller="hybrid-current", stop=30.0)
    with paths.fmu_dir_of(fmu3_dir):
        three = run_scenario("helix-current", controller="hybrid-current", stop=30.0)
    assert np.abs(two.to_numpy() - three.to_numpy()).max() <= 1e-12
    one = tmp_path / "one.toml"
    one.write_text(
        'base = "helix-current.toml"\nname = "helix-current-controller"\n'
        '[components.control]\nfmu = "AUVController"\nrole = "control"\n'
        'replaces = ["velocity", "smc", "allocation"]\n'
    )
    merged = run_scenario(one, controller="hybrid-current", stop=30.0)
    assert np.abs(two.to_numpy() - merged.to_numpy()).max() <= 1e-12
    assert np.abs(two["Vc_x_hat"]).max() > 0.05  # the estimate did act


def test_the_envelope_table_in_the_notes_is_computed():
    assert table() in (ROOT / "docs" / "paper-notes.md").read_text()
