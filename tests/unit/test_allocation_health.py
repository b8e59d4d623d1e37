"""The fault-tolerant allocation (issue 14, part 3): health inputs, the weighted
pseudo-inverse, the rank-deficient priority, and what the plants deliver."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from auv.allocation import (
    allocate,
    allocate_with_health,
    delivered,
    generalized_force,
    max_generalized_force,
)
from auv.parameters import ThrusterParameters

P = ThrusterParameters()
forces = st.floats(-400.0, 400.0, allow_nan=False)
healths = st.floats(0.05, 1.0)


def _produced(t_bar, health):
    return np.array(generalized_force(delivered(t_bar, health), P))


@given(forces, forces, forces)
def test_all_healthy_is_todays_allocation_bit_for_bit(x, z, n):
    commands, unmet = allocate_with_health((x, z, n), P, (1.0, 1.0, 1.0, 1.0))
    assert commands == allocate((x, z, n), P) and unmet == (0.0, 0.0, 0.0)


@given(forces, forces, forces, healths, healths, healths, healths)
def test_degraded_thrusters_still_produce_the_demand(x, z, n, h1, h2, h3, h4):
    health = (h1, h2, h3, h4)
    commands, unmet = allocate_with_health((x, z, n), P, health)
    np.testing.assert_allclose(_produced(commands, health), (x, z, n), atol=1e-9)
    assert unmet == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


@given(forces, healths, healths)
def test_heave_is_spread_by_the_weighted_pseudo_inverse(z, h3, h4):
    """min sum(T_i^2 / h_i) under the heave equation: T_i proportional to h_i^2."""
    (_, _, t3, t4), _ = allocate_with_health((0.0, z, 0.0), P, (1.0, 1.0, h3, h4))
    if abs(z) > 1e-6:  # not a denormal that underflows
        assert t3 / t4 == pytest.approx(h3**2 / h4**2)
    # no other split with the same heave has a smaller weighted norm
    for shift in (-0.1, 0.1):
        other = (t3 + shift * h4, t4 - shift * h3)  # keeps h3 T3 + h4 T4
        assert t3**2 / h3 + t4**2 / h4 <= other[0] ** 2 / h3 + other[1] ** 2 / h4 + 1e-12


@pytest.mark.parametrize("lost", [2, 3])  # thruster 3 or 4 (index)
def test_a_lost_vertical_thruster_is_compensated_by_the_other_doubling(lost):
    health = [1.0, 1.0, 1.0, 1.0]
    health[lost] = 0.0
    tau = (30.0, -50.0, 8.0)
    commands, unmet = allocate_with_health(tau, P, health)
    healthy = allocate(tau, P)
    assert commands[lost] == 0.0
    assert commands[5 - lost] == pytest.approx(2 * healthy[5 - lost])
    assert commands[:2] == healthy[:2]
    np.testing.assert_allclose(_produced(commands, health), tau, atol=1e-12)
    assert unmet == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(("lost", "sign"), [(0, -1.0), (1, 1.0)])
def test_a_lost_horizontal_thruster_puts_yaw_first(lost, sign):
    """One horizontal thruster gives surge and yaw together: the yaw moment is met, the
    surge is what that thrust gives (+n on thruster 1, -n on thruster 2), the rest unmet."""
    health = [1.0, 1.0, 1.0, 1.0]
    health[lost] = 0.0
    x, z, n = 40.0, 10.0, 6.0
    commands, unmet = allocate_with_health((x, z, n), P, health)
    m_x, _, m_n = max_generalized_force(P)
    assert commands[lost] == 0.0
    produced = _produced(commands, health)
    assert produced[2] == pytest.approx(n)  # yaw met
    assert produced[0] == pytest.approx(sign * n / m_n * m_x)  # surge follows it
    assert unmet[0] == pytest.approx(x - produced[0]) and unmet[2] == pytest.approx(0.0)
    assert produced[1] == pytest.approx(z) and unmet[1] == 0.0


def test_everything_lost_meets_nothing():
    commands, unmet = allocate_with_health((40.0, 10.0, 6.0), P, (0.0, 0.0, 0.0, 0.0))
    assert commands == (0.0, 0.0, 0.0, 0.0) and unmet == pytest.approx((40.0, 10.0, 6.0))


def test_a_lost_thruster_delivers_nothing_whatever_it_is_commanded():
    assert delivered((0.7, -3.0, 1.0, 0.2), (1.0, 0.0, 0.5, 1.0)) == (0.7, 0.0, 0.5, 0.2)
    assert delivered((0.7, -3.0, 1.0, 0.2)) == (0.7, -3.0, 1.0, 0.2)


@pytest.mark.parametrize("lost", [0, 1])
@pytest.mark.parametrize("w", [0.0, 0.3, 1.0])
def test_the_yaw_priority_weighs_yaw_against_surge_on_one_thruster(lost, w):
    """What one thruster gives minimizes w (yaw error)^2 + (1 - w) (surge error)^2: w = 0
    meets the surge, w = 1 the yaw, and no other command does better."""
    health = [1.0, 1.0, 1.0, 1.0]
    health[lost] = 0.0
    m_x, _, m_n = max_generalized_force(P)
    x, n = 0.4, 0.1  # normalized demand
    tau = (x * m_x, 0.0, n * m_n)

    def cost(commands):
        produced = _produced(commands, health)
        return w * (n - produced[2] / m_n) ** 2 + (1 - w) * (x - produced[0] / m_x) ** 2

    commands, unmet = allocate_with_health(tau, P, health, yaw_priority=w)
    best = cost(commands)
    for step in (-0.01, 0.01):
        other = list(commands)
        other[1 - lost] += step
        assert best <= cost(other)
    produced = _produced(commands, health)
    if w == 0.0:
        assert produced[0] == pytest.approx(tau[0]) and unmet[0] == pytest.approx(0.0)
    if w == 1.0:
        assert produced[2] == pytest.approx(tau[2]) and unmet[2] == pytest.approx(0.0)
    np.testing.assert_allclose(produced + np.array(unmet), tau, atol=1e-9)
