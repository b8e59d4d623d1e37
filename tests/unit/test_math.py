"""Unit tests of the math in :mod:`auv`, without FMI."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from auv import allocation, angles, kinematic, neuron, plant, smc
from auv.components import AdaptiveSMC, Plant, VelocityController
from auv.parameters import KinematicGains, ThrusterParameters, VehicleParameters
from auv.reference import Helix, Table, Waypoints, broken_line, parse_waypoints

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


# -- neuron (eq 16) -------------------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(
    inputs=st.lists(finite, min_size=1, max_size=60),
    a=st.floats(0.01, 100.0),
    b=st.floats(0.01, 10.0),
    d=st.floats(0.01, 10.0),
    h=st.floats(1e-4, 10.0),
)
def test_neuron_activity_stays_in_bounds_for_any_input_sequence(inputs, a, b, d, h):
    v = np.zeros(1)
    for e in inputs:
        v = neuron.shunting_step(v, np.array([e]), a, b, d, h)
        assert -d <= v[0] <= b


def test_neuron_step_matches_fine_integration_of_eq16():
    e = np.array([3.0, -0.5, 0.0, 20.0])
    v = np.array([0.1, -0.2, 0.5, -1.0])
    a, b, d, h = 2.0, 2.0, 2.0, 0.05
    fine, dt = v.copy(), h / 1000

    def f(x):
        return np.array(neuron.shunting_rate(x, e, a, b, d))

    for _ in range(1000):  # RK4, written out (independent of plant.rk4)
        k1 = f(fine)
        k2 = f(fine + 0.5 * dt * k1)
        k3 = f(fine + 0.5 * dt * k2)
        k4 = f(fine + dt * k3)
        fine = fine + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert_allclose(neuron.shunting_step(v, e, a, b, d, h), fine, atol=1e-10)


def test_neuron_steady_state_is_the_shunted_error():
    e = np.array([3.0, -3.0, 0.1])
    v = neuron.shunting_step(np.zeros(3), e, 2.0, 2.0, 1.0, 100.0)
    assert_allclose(v, [2.0 * 3 / 5, -1.0 * 3 / 5, 2.0 * 0.1 / 2.1])


# -- allocation (eqs 7-11) ---------------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(
    tau=st.lists(finite, min_size=3, max_size=3),
    k=st.floats(0.1, 2.0),
    r=st.floats(0.05, 2.0),
    tm=st.floats(1.0, 1000.0),
)
def test_allocation_reproduces_tau(tau, k, r, tm):
    p = ThrusterParameters(k, r, tm)
    t_bar = allocation.allocate(np.array(tau), p)
    tau_bar = np.array(tau) / allocation.max_generalized_force(p)
    scale = max(1.0, float(np.max(np.abs(tau_bar))))
    assert_allclose(allocation.B_BAR @ t_bar, tau_bar, rtol=0, atol=1e-14 * scale)
    # the written-out product is the minimum-norm (pseudo-inverse) solution
    assert_allclose(t_bar, allocation.B_BAR_PINV @ tau_bar, rtol=0, atol=1e-14 * scale)
    assert_allclose(
        allocation.generalized_force(t_bar, p),
        tau,
        rtol=0,
        atol=1e-14 * max(1.0, float(np.max(np.abs(tau)))),
    )


def test_allocation_of_pure_surge_heave_yaw():
    p = ThrusterParameters(1.0, 0.3, 120.0)
    assert_allclose(allocation.allocate(np.array([240.0, 0, 0]), p), [1, 1, 0, 0])
    assert_allclose(allocation.allocate(np.array([0, -240.0, 0]), p), [0, 0, -1, -1])
    assert_allclose(allocation.allocate(np.array([0, 0, 72.0]), p), [1, -1, 0, 0])


# -- plant (eqs 1, 4-6) ------------------------------------------------------------------------
@settings(max_examples=100, deadline=None)
@given(q0=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3), psi=st.floats(-10, 10))
def test_unforced_plant_loses_kinetic_energy(q0, psi):
    p = VehicleParameters()
    state = np.array([0.0, 0.0, 0.0, psi, *q0])
    energy = plant.kinetic_energy(state, p)
    for _ in range(200):
        state = plant.rk4_step(state, np.zeros(3), p, 0.05)
        new = plant.kinetic_energy(state, p)
        assert new <= energy + 1e-12
        energy = new


def test_plant_reaches_the_drag_balanced_speed():
    p = VehicleParameters()
    state = np.zeros(7)
    for _ in range(6000):
        state = plant.rk4_step(state, np.array([30.0, 24.0, 96.0]), p, 0.01)
    # 15 u + 15 u^2 = 30 -> u = 1; 12 w + 12 w^2 = 24 -> w = 1; 48 r + 48 r^2 = 96 -> r = 1
    assert_allclose(state[4:], [1.0, 1.0, 1.0], atol=1e-6)


def test_plant_rk4_matches_analytic_linear_surge_decay():
    p = VehicleParameters(d11q=0.0)
    state = np.array([0, 0, 0, 0, 1.0, 0, 0])
    for _ in range(100):
        state = plant.rk4_step(state, np.zeros(3), p, 0.01)
    assert state[4] == pytest.approx(math.exp(-15.0 / 80.0), rel=1e-10)
    assert state[0] == pytest.approx(80.0 / 15.0 * (1 - math.exp(-15.0 / 80.0)), rel=1e-9)


def test_saturation_clips_commands():
    pl = Plant(thrust_saturation=True)
    assert_allclose(
        pl.generalized_force(np.array([5.0, 5.0, -3.0, -3.0]), np.zeros(3)), [240.0, -240.0, 0.0]
    )


# -- kinematic law (eq 13) -----------------------------------------------------------------
def _unicycle_run(eta0, trajectory, controller: VelocityController, t_end=60.0, h=0.005):
    """Ideal velocity tracking (q = q_c): the kinematic loop alone."""
    eta = np.array(eta0, dtype=float)
    q = np.zeros(3)
    t = 0.0
    lyap = []
    for k in range(int(round(t_end / h))):
        t = k * h
        ref = trajectory(t)
        q_c, _, e = controller.outputs(eta, q, ref[:4], ref[4:])
        lyap.append(kinematic.lyapunov(e))
        controller.advance(eta, ref[:4], h)
        q = q_c
        eta = eta + h * np.array(plant.kinematics(eta[3], *q))
    ref = trajectory(t_end)
    return kinematic.tracking_error(eta, ref[:4]), np.array(lyap)


@pytest.mark.parametrize("neurodynamics", [False, True])
@pytest.mark.parametrize("eta0", [[-0.5, 0.5, 0, 0], [2.0, -2.0, -1.0, 2.5], [0, -1, 3, -3.0]])
def test_kinematic_law_drives_unicycle_error_to_zero(eta0, neurodynamics):
    ctrl = VelocityController(KinematicGains.rule_based(), neurodynamics)
    e, lyap = _unicycle_run(eta0, Helix(), ctrl)
    assert np.max(np.abs(e)) < 1e-3
    if not neurodynamics:  # the Lyapunov function of eq (13) never increases (to O(h))
        assert np.all(np.diff(lyap) <= 1e-6)


def test_kinematic_law_with_the_printed_sign_diverges():
    """Taken literally (e = eta - eta_d), law (13) is positive feedback."""
    gains = KinematicGains.rule_based()

    class Literal(VelocityController):
        def outputs(self, eta, q, eta_d, q_d):
            e = -np.array(kinematic.tracking_error(eta, eta_d))
            return kinematic.velocity_command(e, eta[3], eta_d[3], q_d, gains), None, e

    e, _ = _unicycle_run([-0.5, 0.5, 0, 0], Helix(), Literal(gains, False), t_end=20.0)
    assert np.linalg.norm(e[:3]) > 5.0


def _random_states(rng, n=20):
    """Random (eta, q, eta_d, q_d) with their tracking error and its rate."""
    for _ in range(n):
        eta, q = rng.normal(size=4), rng.normal(size=3)
        eta_d, q_d = rng.normal(size=4), rng.normal(size=3)
        e = kinematic.tracking_error(eta, eta_d)
        yield eta, q, eta_d, q_d, e, kinematic.tracking_error_rate(eta, q, eta_d, q_d)


def test_command_rate_is_the_derivative_of_the_command():
    rng = np.random.default_rng(1)
    gains = KinematicGains.rule_based()
    for eta, q, eta_d, q_d, e, e_dot in _random_states(rng):
        rate = kinematic.velocity_command_rate(e, e_dot, eta[3], eta_d[3], q, q_d, gains)
        dt = 1e-6
        eta2 = eta + dt * np.array(plant.kinematics(eta[3], *q))
        ref_rate = np.array(
            [q_d[0] * math.cos(eta_d[3]), q_d[0] * math.sin(eta_d[3]), q_d[1], q_d[2]]
        )
        eta_d2 = eta_d + dt * ref_rate
        e2 = kinematic.tracking_error(eta2, eta_d2)
        numeric = (
            np.array(kinematic.velocity_command(e2, eta2[3], eta_d2[3], q_d, gains))
            - kinematic.velocity_command(e, eta[3], eta_d[3], q_d, gains)
        ) / dt
        assert_allclose(rate, numeric, rtol=1e-4, atol=1e-4)


def test_law_is_invariant_to_whole_turns_of_the_headings():
    rng = np.random.default_rng(2)
    gains = KinematicGains.rule_based()
    for eta, q, eta_d, q_d, e, e_dot in _random_states(rng):
        for turns in (-3, 1, 5):
            eta_t = eta_d + np.array([0, 0, 0, 2 * math.pi * turns])
            e_t = kinematic.tracking_error(eta, eta_t)
            assert_allclose(e_t, e, atol=1e-12)
            assert_allclose(
                kinematic.velocity_command(e_t, eta[3], eta_t[3], q_d, gains),
                kinematic.velocity_command(e, eta[3], eta_d[3], q_d, gains),
                atol=1e-12,
            )
            assert_allclose(
                kinematic.velocity_command_rate(e_t, e_dot, eta[3], eta_t[3], q, q_d, gains),
                kinematic.velocity_command_rate(e, e_dot, eta[3], eta_d[3], q, q_d, gains),
                atol=1e-12,
            )


def test_wrap_angle():
    assert angles.wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert angles.wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert angles.wrap_angle(0.5 + 4 * math.pi) == pytest.approx(0.5)
    assert angles.wrap_angle(-0.5 - 2 * math.pi) == pytest.approx(-0.5)


# -- adaptive SMC (eqs 18-28) ----------------------------------------------------------------
def _smc_velocity_run(model: VehicleParameters, disturbance, gamma_on=True, t_end=20.0):
    p = smc.SMCParameters.rule_based()
    if not gamma_on:
        p = smc.SMCParameters(p.lam, p.k_s, np.zeros(3), p.model)
    ctrl = AdaptiveSMC(p)
    state = np.zeros(7)
    q_c = np.array([0.5, 0.2, 0.3])
    h = 0.01
    for _ in range(int(t_end / h)):
        q = state[4:]
        tau, _ = ctrl.outputs(q_c, np.zeros(3), q)
        ctrl.advance(q_c, np.zeros(3), q, h)
        state = np.array(plant.rk4_step(state, tau + disturbance, model, h))
    return q_c - state[4:], ctrl


def test_smc_tracks_a_constant_command_with_a_perfect_model():
    e, ctrl = _smc_velocity_run(VehicleParameters(), np.zeros(3))
    assert np.max(np.abs(e)) < 1e-6
    assert np.max(np.abs(ctrl.tau_est)) < 1e-4


def test_adaptive_term_rejects_model_error_and_constant_disturbance():
    truth = VehicleParameters(m11=100, m22=160, m33=140, d11=20, d22=15, d33=60)
    dist = np.array([-10.0, 5.0, -4.0])
    e, ctrl = _smc_velocity_run(truth, dist)
    assert np.max(np.abs(e)) < 1e-4
    # tau_est converges to what the model misses: the extra drag minus the disturbance
    q = np.array([0.5, 0.2, 0.3])
    missing = np.subtract(plant.damping(q, truth), plant.damping(q, VehicleParameters())) - dist
    assert_allclose(ctrl.tau_est, missing, atol=1e-3)


def test_without_adaptation_the_integral_still_removes_the_error():
    """The surface's integral term acts as integral action; Gamma = 0 still converges."""
    truth = VehicleParameters(d11=20.0)
    e, ctrl = _smc_velocity_run(truth, np.array([-10.0, 0.0, 0.0]), gamma_on=False, t_end=40)
    assert np.max(np.abs(e)) < 1e-3
    assert np.all(np.array(ctrl.tau_est) == 0.0)


def test_pole_placement_gives_a_triple_pole():
    g = smc.pole_placement(80.0, 2.0)
    # m p^3 + (m lam + k_s) p^2 + (k_s lam + gamma) p + gamma lam = m (p + lam)^3
    coeffs = [80.0, 80.0 * g.lam + g.k_s, g.k_s * g.lam + g.gamma, g.gamma * g.lam]
    assert_allclose(np.roots(coeffs), [-2.0, -2.0, -2.0], atol=1e-3)


# -- references (Section 5) ------------------------------------------------------------------
def test_broken_line_matches_section_5_1():
    ref = broken_line()
    for t in (0.5, 3.0, 9.99):
        assert_allclose(ref(t)[:4], [0.3 * t + 3, 0.3 * t, 0.3 * t, math.pi / 4], atol=1e-12)
    for t in (10.0, 15.0, 19.99):
        assert_allclose(ref(t)[:4], [0.3 * (t - 10) + 6, 3, 3, 0.0], atol=1e-12)
    for t in (20.0, 30.0, 39.0):
        assert_allclose(
            ref(t)[:4],
            [0.3 * (t - 20) + 9, 0.3 * (t - 20) + 3, 0.3 * (t - 20) + 3, math.pi / 4],
            atol=1e-12,
        )
    assert_allclose(ref(5.0)[4:], [0.3 * math.sqrt(2), 0.3, 0.0])
    assert_allclose(ref(15.0)[4:], [0.3, 0.0, 0.0])


def test_helix_matches_section_5_2_and_is_consistent():
    ref = Helix()
    t = 7.3
    assert_allclose(
        ref(t), [math.sin(0.5 * t), -math.cos(0.5 * t), 0.2 * t, 0.5 * t, 0.5, 0.2, 0.5]
    )
    dt = 1e-6
    vel = (np.array(ref(t + dt)[:3]) - ref(t)[:3]) / dt
    u_d, w_d, psi_d = ref(t)[4], ref(t)[5], ref(t)[3]
    assert_allclose(vel, [u_d * math.cos(psi_d), u_d * math.sin(psi_d), w_d], atol=1e-5)


def test_waypoint_heading_is_continuous():
    ref = Waypoints(parse_waypoints("0 0 0 0; 1 -1 0.1 0; 2 -2 -0.1 0"))
    # atan2 jumps from ~pi to ~-pi; the reference heading must not
    assert abs(ref(1.5)[3] - ref(0.5)[3]) < 0.3


@pytest.mark.parametrize("text", ["0 0 0 0", "0 0 0; 1 1 1", "0 0 0 0; 0 1 1 1", "a b c d"])
def test_bad_waypoints_are_rejected(text):
    with pytest.raises(ValueError):
        Waypoints(parse_waypoints(text))


def test_table_reference_interpolates_and_holds(tmp_path):
    path = tmp_path / "ref.csv"
    path.write_text("time,x_d,y_d,z_d,psi_d,u_d,w_d,r_d\n0,0,0,0,0,1,0,0\n2,2,0,1,1,1,0.5,0.5\n")
    ref = Table(path)
    assert_allclose(ref(1.0), [1, 0, 0.5, 0.5, 1, 0.25, 0.25])
    assert_allclose(ref(5.0), [2, 0, 1, 1, 1, 0.5, 0.5])


def test_table_without_a_column_is_rejected(tmp_path):
    path = tmp_path / "ref.csv"
    path.write_text("time,x_d,y_d\n0,0,0\n1,1,1\n")
    with pytest.raises(ValueError, match="z_d"):
        Table(path)


def _velocity_loop_taus(p: smc.SMCParameters, steps: int = 2000):
    ctrl = AdaptiveSMC(p)
    model, dist = VehicleParameters(), np.array([-12.0, 12.0, -3.6])
    state, h, q_c = np.zeros(7), 0.01, np.array([0.5, 0.2, 0.3])
    taus = []
    for _ in range(steps):
        tau, _ = ctrl.outputs(q_c, np.zeros(3), state[4:])
        ctrl.advance(q_c, np.zeros(3), state[4:], h)
        state = np.array(plant.rk4_step(state, tau + dist, model, h))
        taus.append(tau)
    return q_c - state[4:], np.array(taus), ctrl


def test_switching_law_rejects_the_disturbance_it_was_sized_for_and_chatters():
    base = smc.SMCParameters.rule_based()
    switching = smc.SMCParameters(base.lam, base.k_s, base.gamma, base.model, switching_law=True)
    e_sw, tau_sw, ctrl = _velocity_loop_taus(switching)
    e_ad, tau_ad, _ = _velocity_loop_taus(base)
    assert np.max(np.abs(e_sw)) < 0.01 and np.max(np.abs(e_ad)) < 1e-4
    assert np.all(np.array(ctrl.tau_est) == 0.0)
    # total variation of the force over the last 10 s: the sign term chatters
    tv_sw = np.abs(np.diff(tau_sw[1000:], axis=0)).sum()
    tv_ad = np.abs(np.diff(tau_ad[1000:], axis=0)).sum()
    assert tv_sw > 100 * max(tv_ad, 1e-9)


def test_anti_windup_stops_integration_while_saturating():
    base = smc.SMCParameters.rule_based()
    weak = ThrusterParameters(1.0, 0.3, 1.0)  # 1 N thrusters: every demand saturates
    for anti_windup, moves in ((True, False), (False, True)):
        p = smc.SMCParameters(
            base.lam, base.k_s, base.gamma, base.model, anti_windup=anti_windup, thrusters=weak
        )
        ctrl = AdaptiveSMC(p)
        for _ in range(10):
            ctrl.advance(np.array([1.0, 0.0, 0.0]), np.zeros(3), np.zeros(3), 0.01)
        assert (np.abs(ctrl.integral).max() > 0) == moves
        assert (np.abs(ctrl.tau_est).max() > 0) == moves


def test_differencing_uses_the_backward_difference_of_q_c():
    ctrl = AdaptiveSMC(differentiate_command=True)
    analytic = np.array([9.0, 9.0, 9.0])
    h = 0.01
    for k in range(3):
        q_c = np.array([0.1, 0.2, 0.3]) * k * h
        ctrl.advance(q_c, analytic, np.zeros(3), h)
        expected = analytic if k == 0 else np.array([0.1, 0.2, 0.3])
        assert_allclose(ctrl._rate(analytic), expected, atol=1e-12)


def test_surface_without_integral_is_s_equals_e():
    base = smc.SMCParameters.rule_based()
    p = smc.SMCParameters(base.lam, base.k_s, base.gamma, base.model, surface_integral=False)
    e = np.array([0.1, -0.2, 0.3])
    integral = np.array([5.0, 5.0, 5.0])
    assert_allclose(smc.sliding_variable(e, integral, p), e)
    new_integral, _ = smc.advance(e, np.zeros(3), integral, np.zeros(3), p, 0.01)
    assert_allclose(new_integral, integral)


# -- plant variants -------------------------------------------------------------------------
def test_current_plant_drifts_with_the_current():
    from auv.variants import Current, CurrentPlant

    p = CurrentPlant(current=Current(0.2, math.pi / 2))
    p.reset(np.zeros(4))
    for k in range(1000):
        p.advance(k * 0.01, np.zeros(4), np.zeros(3), 0.01)
    assert_allclose(p.outputs()[:2], [0.0, 2.0], atol=1e-9)  # 10 s at 0.2 m/s along +y


def test_current_plant_thrusters_lag_and_saturate():
    from auv.variants import CurrentPlant

    p = CurrentPlant(tau_thruster=0.2)
    p.reset(np.zeros(4))
    for k in range(20):  # one time constant
        p.advance(k * 0.01, np.array([3.0, 0.5, 0.0, 0.0]), np.zeros(3), 0.01)
    assert_allclose(p.state[7:9], [1 - math.exp(-1), 0.5 * (1 - math.exp(-1))], rtol=1e-6)


def test_current_speed_varies_slowly():
    from auv.variants import Current

    c = Current(0.2, 0.0, amplitude=0.5, period=100.0)
    assert c.velocity(25.0)[0] == pytest.approx(0.3)
    assert c.velocity(75.0)[0] == pytest.approx(0.1)


def test_coupled_plant_coriolis_does_no_work_and_turning_makes_sway():
    from auv.variants import CoupledPlant, SwayParameters

    free = CoupledPlant(
        VehicleParameters(d11=0, d22=0, d33=0, d11q=0, d22q=0, d33q=0),
        SwayParameters(d_v=0.0, d_vq=0.0),
    )
    free.state = np.array([0, 0, 0, 0, 1.0, 0.2, 0.1, 0.3])
    energy = free.kinetic_energy()
    for _ in range(1000):
        free.advance(np.zeros(4), np.zeros(3), 0.01)
    assert free.kinetic_energy() == pytest.approx(energy, rel=1e-8)  # C(nu) is skew
    turning = CoupledPlant()
    turning.reset(np.zeros(4), np.array([0.5, 0.0, 0.5]))
    for _ in range(500):
        turning.advance(np.zeros(4), np.zeros(3), 0.01)
    assert turning.state[5] < -0.01  # r > 0: turning to +psi, the sway drifts outward


def test_plant_step_is_rk4_on_the_derivatives():
    """The specialised stages of rk4_step give the generic RK4's numbers exactly."""
    p = VehicleParameters()
    rng = np.random.default_rng(3)
    for _ in range(20):
        state, tau = tuple(rng.normal(size=7)), tuple(50 * rng.normal(size=3))
        generic = plant.rk4(lambda s, tau=tau: plant.derivatives(s, tau, p), state, 0.01)
        assert plant.rk4_step(state, tau, p, 0.01) == generic


def test_one_angle_convention_for_scalars_and_arrays():
    """auv.angles: (-pi, pi], the controller's; the array form equals the scalar bit for bit."""
    from auv.angles import wrap_angle, wrap_angles

    values = [-3 * math.pi, -math.pi, -0.5, 0.0, math.pi, 2.5 * math.pi, 7.0, -1e9, 1e-300]
    wrapped = wrap_angles(values)
    assert wrapped.tolist() == [wrap_angle(v) for v in values]
    assert all(-math.pi < w <= math.pi for w in wrapped)
    assert wrap_angle(-math.pi) == math.pi and wrap_angle(math.pi) == math.pi
