"""The current compensation's math (auv.current): the water-relative reference, the two
estimators, the projection, and the feedforward demand behind the envelope. No FMU."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auv import parameters as P
from auv.components import VelocityController
from auv.current import (
    CurrentGains,
    Estimate,
    estimate_rate,
    estimate_step,
    feedforward_demand,
    project,
    water_reference,
)
from auv.parameters import ThrusterParameters, VehicleParameters
from auv.reference import Helix

OBSERVER = CurrentGains(limit=0.4, min_speed=0.1, bandwidth=0.5)
TRACKING = CurrentGains(limit=0.4, min_speed=0.1, estimator="tracking", gamma=0.1, error_limit=0.2)


def test_without_an_estimate_it_is_the_papers_reference():
    assert water_reference(0.3, 0.5, 0.5, (0.0, 0.0), (0.0, 0.0), OBSERVER) == (
        0.3,
        0.5,
        0.5,
        0.0,
        0.0,
    )


def test_in_a_cross_current_it_crabs_into_it():
    psi_r, u_r, r_r, u_dot, r_dot = water_reference(0.0, 0.5, 0.0, (0.0, 0.2), (0.0, 0.0), OBSERVER)
    assert psi_r == pytest.approx(-math.atan2(0.2, 0.5))
    assert u_r == pytest.approx(math.hypot(0.5, 0.2))
    # over ground: u_r (cos psi_r, sin psi_r) + V = the reference's (0.5, 0)
    assert u_r * math.cos(psi_r) == pytest.approx(0.5)
    assert u_r * math.sin(psi_r) + 0.2 == pytest.approx(0.0, abs=1e-15)
    assert (r_r, u_dot, r_dot) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("v_hat", [(0.1, 0.05), (-0.15, 0.0), (0.0, -0.3)])
def test_its_rates_are_the_derivatives_of_its_heading_and_speeds(v_hat):
    """On the turning helix reference, with the estimate held: central differences."""
    helix, dt = Helix(), 1e-5
    for t in (1.0, 4.0, 9.0):
        at = [water_reference(*helix(s)[3:5], helix(s)[6], v_hat, (0, 0), OBSERVER)
              for s in (t - dt, t, t + dt)]  # fmt: skip
        assert (at[2][0] - at[0][0]) / (2 * dt) == pytest.approx(at[1][2], rel=1e-6)
        assert (at[2][1] - at[0][1]) / (2 * dt) == pytest.approx(at[1][3], abs=1e-8)
        assert (at[2][2] - at[0][2]) / (2 * dt) == pytest.approx(at[1][4], abs=1e-6)


def test_its_rate_follows_the_estimates_rate():
    dt, rate = 1e-6, (0.02, -0.01)
    now = water_reference(0.7, 0.5, 0.0, (0.1, 0.1), rate, OBSERVER)
    later = water_reference(0.7, 0.5, 0.0, (0.1 + dt * rate[0], 0.1 + dt * rate[1]), rate, OBSERVER)
    assert (later[0] - now[0]) / dt == pytest.approx(now[2], rel=1e-5)


def test_a_current_outrunning_the_reference_is_floored_not_singular():
    for c in (0.45, 0.5, 0.8):  # from behind, at and beyond the reference's 0.5 m/s
        psi_r, u_r, r_r, *_ = water_reference(0.0, 0.5, 0.0, (c, 0.01), (0.0, 0.0), OBSERVER)
        assert abs(psi_r) < math.pi / 2 and u_r >= OBSERVER.min_speed
        assert all(math.isfinite(v) for v in (psi_r, u_r, r_r))
    assert water_reference(0.0, 0.0, 0.0, (0.0, 0.0), (0.0, 0.0), OBSERVER)[:3] == (0.0, 0.0, 0.0)


def test_the_projection_keeps_the_estimate_on_its_disc():
    assert project((0.1, 0.2), 0.4) == (0.1, 0.2)
    assert math.hypot(*project((3.0, 4.0), 0.4)) == pytest.approx(0.4)
    on_bound = Estimate((0.4, 0.0))
    outward = estimate_rate(on_bound, (0, 0, 0, 0), (-1.0, 0.5), TRACKING)
    assert outward[0] == pytest.approx(0.0) and outward[1] != 0.0  # only the tangent is left
    e = Estimate((0.0, 0.0))
    for _ in range(10_000):
        e = estimate_step(e, (0, 0, 0, 0), (0, 0, 0), (-5.0, -5.0), TRACKING, 0.01)
    assert math.hypot(*e.v_hat) == pytest.approx(0.4)


def test_the_tracking_estimate_adapts_from_the_error_scaled_back():
    e = Estimate()
    assert estimate_rate(e, (0, 0, 0, 0), (0.1, 0.0), TRACKING) == (-0.1 * 0.1, -0.0)
    far = estimate_rate(e, (0, 0, 0, 0), (3.0, 4.0), TRACKING)
    assert math.hypot(*far) == pytest.approx(0.1 * 0.2)  # gamma * error_limit


def _drift(current, u=0.5, r=0.1, seconds=40.0, h=0.01):
    """A vehicle turning at ``r`` through the water at ``u`` in ``current``: the observer."""
    est, x, y, psi = Estimate(), 0.0, 0.0, 0.0
    for _ in range(int(seconds / h)):
        est = estimate_step(est, (x, y, 0.0, psi), (u, 0.0, r), (9.0, -9.0), OBSERVER, h)
        x += h * (u * math.cos(psi) + current[0])
        y += h * (u * math.sin(psi) + current[1])
        psi += h * r
    return est


def test_the_observer_finds_a_steady_current_and_nothing_in_still_water():
    found = _drift((0.1, -0.12))
    assert found.v_hat == pytest.approx((0.1, -0.12), abs=2e-3)
    still = _drift((0.0, 0.0))
    assert max(abs(v) for v in still.v_hat) < 1e-3  # the tracking error (9, -9) plays no part


def test_with_a_zero_estimate_the_compensation_gives_the_papers_outputs():
    eta, q, eta_d, q_d = (0.1, -0.2, 0.0, 0.3), (0.4, 0.0, 0.1), (0.5, 0.5, 0.1, 0.2), (0.5, 0, 0.5)
    a, b = VelocityController(), VelocityController(current=OBSERVER)
    assert a.outputs(eta, q, eta_d, q_d) == b.outputs(eta, q, eta_d, q_d)  # estimate 0 yet
    a.advance(eta, eta_d, 0.01, q_d, q)
    b.advance(eta, eta_d, 0.01, q_d, q)
    assert a.activity == b.activity
    # the observer starts where the vehicle is and moves as it does through the water
    assert b.estimate.p_hat == pytest.approx(
        (0.1 + 0.01 * 0.4 * math.cos(0.3), -0.2 + 0.01 * 0.4 * math.sin(0.3))
    )


def test_the_helix_demand_matches_its_hand_computation():
    helix, dt = Helix(), 0.005
    t = np.arange(0.0, 30.0, dt)
    samples = np.array([helix(s) for s in t])
    still = feedforward_demand(samples, dt, (0.0, 0.0), VehicleParameters(), ThrusterParameters())
    # u = 0.5 m/s, r = 0.5 rad/s: X = 15 u + 15 u^2, N = 48 r + 48 r^2, T1 = X/240 + N/72
    expected = (15 * 0.5 + 15 * 0.25) / 240 + (48 * 0.5 + 48 * 0.25) / 72
    assert np.allclose(still[2:-2], expected, rtol=1e-9)
    # where the path runs with a 0.1 m/s current: r = 0.25 / (0.5 - c), the 49 N m
    demand = feedforward_demand(samples, dt, (0.1, 0.0), VehicleParameters(), ThrusterParameters())
    aligned = np.argmin(np.abs(np.mod(samples[:, 3], 2 * math.pi)) + (t < 1.0))
    r, u = 0.25 / 0.4, 0.4
    n = (P.D33 * r + P.D33Q * r * r) / (2 * P.K_THRUST * P.R_ARM * P.T_MAX)
    x = (P.D11 * u + P.D11Q * u * u) / (2 * P.K_THRUST * P.T_MAX)
    assert P.D33 * r + P.D33Q * r * r == pytest.approx(48.75)
    assert demand[aligned] == pytest.approx(x + n, rel=1e-3)


def test_a_current_that_outruns_a_leg_is_beyond_reach():
    samples = np.array([[0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0]] * 10)
    demand = feedforward_demand(
        samples, 0.01, (0.35, 0.0), VehicleParameters(), ThrusterParameters()
    )
    assert np.isinf(demand).all()


def test_the_campaign_table_counts_the_directions_that_pass(tmp_path):
    from auv_study import current_campaign

    rows = [
        {
            "label": "run",
            "controller": c,
            "events.current.set": v,
            "plant.current_direction": d,
            "passed": c == "hybrid-current" and (v < 0.15 or d < 3),
            "max_position_error_last": 0.01 + v * (1 if c == "hybrid-current" else 5) + 0.001 * d,
            "peak_thrust": 0.9 + v,
        }
        for c in ("hybrid", "hybrid-current")
        for v in (0.0, 0.15)
        for d in range(8)
    ]
    import pandas as pd

    pd.DataFrame(rows).to_csv(tmp_path / "table.csv", index=False)
    runs = current_campaign.load(tmp_path)
    text = current_campaign.markdown(runs)
    assert "| 0.15 | 0/8 / 0.767 m / 1.05 | 3/8 / 0.167 m / 1.05 |" in text
    assert "| 0 | 0/8 / 0.017 m / 0.90 | 8/8 / 0.017 m / 0.90 |" in text
    png = current_campaign.figure(runs, tmp_path / "f.png", envelope=0.17)
    assert png.stat().st_size > 10_000
    # a steady current's campaign varies the plant's speed instead: the same table
    steady = runs.rename(columns={"events.current.set": "plant.current_speed"})
    assert current_campaign.applies(steady) and current_campaign.markdown(steady) == text
    assert not current_campaign.applies(runs.drop(columns=["plant.current_direction"]))


def test_the_command_rate_is_the_derivative_of_the_command_in_a_known_current():
    """q_c_dot (the SMC's feedforward) against central differences of q_c, for a vehicle
    that turns and moves through the water in the current the law knows (estimate held)."""
    fixed = CurrentGains(estimator="tracking", gamma=0.0)
    v_hat, u, w, r = (0.08, -0.05), 0.45, 0.1, 0.3
    law = VelocityController(neurodynamics=False, current=fixed, estimate=Estimate(v_hat))
    helix = Helix()

    def eta(t):  # over ground: u (cos psi, sin psi) + V, psi = 0.2 + r t
        psi = 0.2 + r * t
        x = 0.1 + u * (math.sin(psi) - math.sin(0.2)) / r + v_hat[0] * t
        y = -0.9 - u * (math.cos(psi) - math.cos(0.2)) / r + v_hat[1] * t
        return (x, y, w * t, psi)

    def command(t):
        ref = helix(t)
        return law.outputs(eta(t), (u, w, r), ref[:4], ref[4:])

    dt = 1e-5
    for t in (2.0, 5.0, 9.0):
        rate = command(t)[1]
        ahead, behind = command(t + dt)[0], command(t - dt)[0]
        numeric = [(a - b) / (2 * dt) for a, b in zip(ahead, behind)]
        assert numeric == pytest.approx(rate, rel=1e-5, abs=1e-7)


def test_a_floor_of_zero_is_refused():
    with pytest.raises(ValueError, match="current_min_speed 0.0 must be positive"):
        CurrentGains(min_speed=0.0)
    with pytest.raises(ValueError, match="the current compensation advances with q_d and q"):
        VelocityController(current=OBSERVER).advance((0, 0, 0, 0), (1, 0, 0, 0), 0.01)
