"""Real thrusters: the bounds B1-B4 of docs/real-thrusters.md on the realistic plant, the
anti-windup default, the shipped parameter set, the ±20 % campaigns and a reduced tune."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pandas as pd
import pytest
from conftest import SCENARIOS, run_cli, tune_ended

from auv_study.metrics import metrics
from cosim import api, run_scenario
from cosim.config.parameters import ParameterSet, read_ssv

PAPER_SCENARIOS = ("broken-line", "helix")
#: B3, B4: no windup (docs/real-thrusters.md), per axis u, w, r.
INTEGRAL_BOUND = (2.0, 2.0, 2.0)
ESTIMATE_BOUND = (240.0, 240.0, 72.0)
SHIPPED = SCENARIOS / "parameters" / "paper.ssv"


@pytest.fixture(scope="module")
def realistic(fmu_dir):
    """The hybrid's run of each scenario with the realistic plant swapped in (--plant)."""
    plant = fmu_dir / "AUVPlantRealistic.fmu"
    return {
        s: run_scenario(s, controller="hybrid", replace={"plant": plant})
        for s in (*PAPER_SCENARIOS, "survey")
    }


@pytest.mark.parametrize("scenario", PAPER_SCENARIOS)
def test_b1_the_hybrid_keeps_the_vehicle_within_a_metre_on_the_realistic_plant(realistic, scenario):
    assert metrics(realistic[scenario])["max_position_error_last"] <= 1.0


def test_b2_the_hybrid_keeps_the_survey_within_3_m_after_40_s(realistic):
    found = metrics(realistic["survey"], **api.metric_options("survey"))
    assert found["max_position_error_after"] <= 3.0
    assert found["fraction_over_limit"] > 0.0  # the thrusters do saturate on the way


@pytest.mark.parametrize("scenario", (*PAPER_SCENARIOS, "survey"))
def test_b3_b4_no_windup_on_the_realistic_plant(realistic, scenario):
    df = realistic[scenario]
    for axis, integral, estimate in zip("uwr", INTEGRAL_BOUND, ESTIMATE_BOUND):
        assert np.abs(df[f"e_int_{axis}"]).max() <= integral
        assert np.abs(df[f"tau_est_{axis}"]).max() <= estimate


def test_the_realistic_plant_limits_its_thrust_and_no_paper_scenario_lifts_the_limit(
    fmu_dir, realistic
):
    # the demand exceeds 1 at times, the plant clips it: the vehicle is slower than asked
    assert np.abs(realistic["survey"][["T1", "T2", "T3", "T4"]].to_numpy()).max() > 1.0
    names = _model_variables(fmu_dir / "AUVPlantRealistic.fmu")
    assert names["thrust_saturation"] == "true"
    assert names["m11"] == pytest.approx(1.3 * 80.0) and names["d33q"] == pytest.approx(72.0)
    assert names["current_speed"] == 0.1 and names["tau_thruster"] == 0.2
    for scenario in (*PAPER_SCENARIOS, "survey"):
        for controller in ("hybrid", "backstepping"):
            sc = api.prepare(scenario, controller=controller)
            assert "thrust_saturation" not in sc.component("plant").parameters


def test_plain_backstepping_with_the_literal_law_loses_the_survey_on_real_thrusters(fmu_dir):
    df = run_scenario(
        "survey", controller="backstepping", replace={"plant": fmu_dir / "AUVPlantRealistic.fmu"}
    )
    assert metrics(df, **api.metric_options("survey"))["max_position_error_after"] > 10.0
    assert (
        max(np.abs(df[f"e_int_{a}"]).max() / b for a, b in zip("uwr", INTEGRAL_BOUND)) > 1.0
    )  # it winds up


@pytest.mark.parametrize("scenario", PAPER_SCENARIOS)
def test_anti_windup_never_acts_where_the_demand_stays_within_1(fmu_dir, scenario):
    on = run_scenario(scenario, controller="hybrid")
    off = run_scenario(
        scenario,
        controller="hybrid",
        parameter_sets=(ParameterSet({"smc.anti_windup": False}, "test"),),
    )
    assert np.abs(on[["T1", "T2", "T3", "T4"]].to_numpy()).max() <= 1.0
    pd.testing.assert_frame_equal(on, off, check_exact=True)


def test_anti_windup_is_the_smc_fmu_default_and_backstepping_sets_the_literal_law(fmu_dir):
    assert _model_variables(fmu_dir / "AdaptiveSMC.fmu")["anti_windup"] == "true"
    for scenario in PAPER_SCENARIOS:
        sc = api.prepare(scenario, controller="backstepping")
        assert sc.component("smc").parameters["anti_windup"] is False
        assert "anti_windup" not in api.prepare(scenario).component("smc").parameters


def test_the_shipped_parameter_set_is_what_the_paper_scenarios_use(fmu_dir):
    shipped = read_ssv(SHIPPED).by_component
    for component, model in (("velocity", "NeuroVelocityController"), ("smc", "AdaptiveSMC")):
        defaults = _model_variables(fmu_dir / f"{model}.fmu")
        for name, value in shipped[component].items():  # the XML holds 15 digits
            assert defaults[name] == pytest.approx(value, rel=1e-14), f"{component}.{name}"
    for scenario in PAPER_SCENARIOS:  # and no scenario or controller overrides them
        for controller in ("hybrid", "backstepping"):
            sc = api.prepare(scenario, controller=controller)
            for component, values in shipped.items():
                assert not set(values) & set(sc.component(component).parameters)


def test_the_shipped_set_reruns_the_paper_scenarios_unchanged(fmu_dir):
    default = run_scenario("helix", controller="hybrid", stop=5.0)
    shipped = run_scenario(
        "helix", controller="hybrid", stop=5.0, parameter_sets=(read_ssv(SHIPPED),)
    )
    pd.testing.assert_frame_equal(default, shipped, check_exact=True)


def test_the_rule_based_file_is_the_rule_based_math():
    from auv.parameters import KinematicGains
    from auv.smc import SMCParameters

    values = read_ssv(SCENARIOS / "parameters" / "rule-based.ssv").by_component
    gains, smc = KinematicGains.rule_based(), SMCParameters.rule_based()
    assert values["velocity"] == {k: getattr(gains, k) for k in values["velocity"]}
    for i, axis in enumerate("uwr"):
        assert values["smc"][f"lambda_{axis}"] == smc.lam[i]
        assert values["smc"][f"k_s_{axis}"] == smc.k_s[i]
        assert values["smc"][f"gamma_{axis}"] == smc.gamma[i]


def test_the_rule_based_set_is_still_available_and_differs(fmu_dir):
    rule = run_scenario(
        "helix",
        controller="hybrid",
        stop=5.0,
        parameter_sets=(read_ssv(SCENARIOS / "parameters" / "rule-based.ssv"),),
    )
    assert np.abs(rule[["T1", "T2"]].to_numpy()).max() > 1.0  # what issue 11 set out to fix


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ("helix", "broken-line", "survey"))
def test_the_bounds_hold_under_20_percent_mass_and_drag(fmu_dir, tmp_path, scenario):
    out = tmp_path / "out"
    done = run_cli(
        "sweep",
        str(SCENARIOS / "campaigns" / f"realistic-{scenario}.toml"),
        "--out",
        str(out),
        "--workers",
        "2",
        tmpdir=tmp_path / "tmp",
    )
    assert done.returncode == 0, done.stdout + done.stderr
    table = pd.read_csv(out / "table.csv")
    assert len(table) == 8 and table["passed"].all()


@pytest.mark.slow
def test_a_reduced_paper_tune_runs_every_scenario_and_writes_a_set(fmu_dir, tmp_path):
    out = tmp_path / "tune"
    done = run_cli(
        "tune",
        str(SCENARIOS / "tunes" / "paper.toml"),
        "--trials",
        "2",
        "--out",
        str(out),
        "--workers",
        "2",
        tmpdir=tmp_path / "tmp",
    )
    tune_ended(done, out, feasible=False)  # two trials of seed 2014 meet not all eight bounds
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trials"] == 2 and len(summary["constraints"]) == 8
    assert set(read_ssv(out / "best.ssv").values) == set(read_ssv(SHIPPED).values)


def _model_variables(fmu) -> dict[str, str]:
    """Start values of an FMU's variables by name (text as in the model description)."""
    with zipfile.ZipFile(fmu) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
    out = {}
    for var in root.iter("ScalarVariable"):
        typed = next(iter(var))
        out[var.get("name")] = typed.get("start")
    return {k: (float(v) if _number(v) else v) for k, v in out.items()}


def _number(text) -> bool:
    try:
        float(text)
    except (TypeError, ValueError):
        return False
    return True
