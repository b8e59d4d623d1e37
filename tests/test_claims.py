"""The paper's claims, chattering, q_c_dot differencing and robustness, measured from CSVs.

``python -m cosim compare`` runs both scenarios (as CI must); the claims table in
docs/paper-claims.md must be exactly what these runs give, marks included.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT, run_cli

from auv.parameters import K_V
from auv_study import claims
from auv_study.metrics import metrics
from cosim import run_scenario
from cosim.config.parameters import read_ssv

CONTROLLERS = {
    "broken-line": "backstepping,hybrid,switching,backstepping-differenced",
    "helix": "backstepping,hybrid,switching",
}


@pytest.fixture(scope="module")
def measured(fmu_dir, tmp_path_factory):
    """metrics[scenario][controller] and the tables, from ``compare`` runs."""
    out = tmp_path_factory.mktemp("claims")
    found, tables = {}, {}
    for scenario, ctrls in CONTROLLERS.items():
        done = run_cli("compare", scenario, "--controllers", ctrls, "--out", str(out / scenario))
        assert done.returncode == 0, done.stderr
        for ctrl in ctrls.split(","):
            df = pd.read_csv(out / scenario / f"{scenario}-{ctrl}.csv")
            tables[(scenario, ctrl)] = df
            found.setdefault(scenario, {})[ctrl] = metrics(df)
    return found, tables


def test_claims_table_in_the_docs_is_what_we_measure(measured):
    found, _ = measured
    rows = claims.evaluate(found)
    doc = (ROOT / "docs" / "paper-claims.md").read_text()
    assert claims.table_in(doc) == claims.markdown(rows), (
        "docs/paper-claims.md is stale: python -m auv_study.claims --write docs/paper-claims.md"
    )


def test_the_marked_claims_hold(measured):
    found, _ = measured
    marks = {r["id"]: r for r in claims.evaluate(found)}
    for row in marks.values():
        if row["mark"] == claims.DIRECTION:  # the effect is there: hybrid at most half
            assert row["hybrid"] <= 0.5 * row["backstepping"], row["id"]
    # the marks the docs explain
    assert marks["C1"]["mark"] == claims.REPRODUCED and marks["C1"]["hybrid"] < 2.0
    assert marks["C2"]["mark"] == claims.DIRECTION
    assert marks["C5a"]["mark"] == marks["C5b"]["mark"] == claims.REPRODUCED
    assert marks["C3"]["mark"] == marks["C4"]["mark"] == claims.NOT_REPRODUCED


def test_no_heave_jump_is_possible_on_the_helix(measured):
    """Why C3 is not reproduced: the depth error is zero at t = 0, so w_c(0) = w_d."""
    _, tables = measured
    for ctrl in ("backstepping", "hybrid"):
        df = tables[("helix", ctrl)]
        assert df.z.iloc[0] == df.z_d.iloc[0] == 0.0
        assert df.w_c.iloc[0] == pytest.approx(0.2, abs=1e-12)


def test_hybrid_starts_without_a_speed_jump(measured):
    """The neurons start at rest: at t = 0 the hybrid commands exactly the reference speed."""
    _, tables = measured
    df = tables[("broken-line", "hybrid")]
    assert df.u_c.iloc[0] == pytest.approx(0.3 * np.sqrt(2), abs=1e-12)
    assert tables[("broken-line", "backstepping")].u_c.iloc[0] == pytest.approx(
        0.3 * np.sqrt(2) - K_V * 3.0, abs=1e-12
    )


@pytest.mark.parametrize("scenario", ["broken-line", "helix"])
def test_adaptive_term_chatters_ten_times_less_than_the_switching_law(measured, scenario):
    found, _ = measured
    adaptive = found[scenario]["hybrid"]["chattering_index"]
    switching = found[scenario]["switching"]["chattering_index"]
    assert switching >= 10 * adaptive


def test_differencing_q_c_makes_the_corner_spike_an_order_of_magnitude_larger(measured):
    found, _ = measured
    analytic = found["broken-line"]["backstepping"]["peak_T1_window"]
    differenced = found["broken-line"]["backstepping-differenced"]["peak_T1_window"]
    assert differenced > 10 * analytic


@pytest.mark.slow
def test_saturation_winds_up_and_anti_windup_cures_it(fmu_dir):
    """With the rule-based set, whose demand exceeds the limit 2-6x, the literal law winds
    up on clipped thrusters; the shipped set's hybrid stays close to it even so."""
    from auv_study.metrics import tracking_summary

    rule = (read_ssv(ROOT / "scenarios" / "parameters" / "rule-based.ssv"),)
    final = {}
    for ctrl in ("hybrid-saturated", "hybrid-saturated-antiwindup"):
        df = run_scenario("helix-robust", controller=ctrl, parameter_sets=rule)
        final[ctrl] = tracking_summary(df)["final_position_error"]
        assert np.abs(df[["T1", "T2", "T3", "T4"]].to_numpy()).max() > 1.0
    assert final["hybrid-saturated"] > 1.0  # windup: the vehicle never recovers
    assert final["hybrid-saturated-antiwindup"] < 0.01
    for ctrl in ("hybrid-saturated", "hybrid", "hybrid-no-integral-gamma0"):  # shipped set
        final[ctrl] = tracking_summary(run_scenario("helix-robust", controller=ctrl))[
            "final_position_error"
        ]
    assert final["hybrid-saturated"] < 0.3 and final["hybrid"] < 0.15  # slowly rejected
    assert final["hybrid-no-integral-gamma0"] > 1.0  # without any integrator: lost


@pytest.mark.parametrize("name", ["price", "rule-based", "real-thrusters"])
def test_the_generated_tables_have_their_markers(name):
    doc = (ROOT / "docs" / "paper-claims.md").read_text()
    assert claims.table_in(doc, name).startswith("| ")


@pytest.mark.slow
def test_the_rule_based_claims_table_is_what_we_measure(fmu_dir, tmp_path):
    rule = read_ssv(ROOT / "scenarios" / "parameters" / "rule-based.ssv")
    rows = claims.evaluate(claims.measure(tmp_path, parameter_sets=(rule,)))
    doc = (ROOT / "docs" / "paper-claims.md").read_text()
    assert claims.table_in(doc, "rule-based") == claims.markdown(rows)
    assert claims.table_in(doc, "price").count("| rule-based |") == 4


@pytest.mark.slow
def test_the_real_thrusters_table_is_what_we_measure(fmu_dir, tmp_path):
    doc = (ROOT / "docs" / "paper-claims.md").read_text()
    assert claims.table_in(doc, "real-thrusters") == claims.real_markdown(
        claims.real_thrusters(tmp_path)
    )
