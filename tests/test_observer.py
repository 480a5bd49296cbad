"""Tests of the sliding-mode observer (auv_drake/blocks/observer.py)."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff, ExtractGradient
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.primitives import Linearize

from auv_drake.blocks.current import GaussMarkovCurrentConfig
from auv_drake.blocks.observer import (
    SlidingModeObserver,
    SlidingModeObserver_,
    SlidingModeObserverConfig,
    switching_direction,
)
from auv_drake.model.vehicle import VehicleConfig
from auv_drake.simulation.rigs import open_loop_thrust_schedule, simulate_observer_open_loop
from conftest import evaluate

PAPER_INITIAL_POSE = (0.05, 0.05, 0.01)
# Per axis, P = [[0.9760, -0.6078], [-0.6078, 1.1705]] (Eq. 39); its inverse by hand:
DET = 0.9760 * 1.1705 - 0.6078**2
PBAR1 = 1.1705 / DET  # top-left block of P^-1 (per axis)
PBAR3 = 0.6078 / DET  # off-diagonal block of P^-1 (per axis)
# Spectral norm of P: largest eigenvalue of the 2x2 block (trace/2 + sqrt((diff/2)^2 + b^2)).
NORM_P = (0.9760 + 1.1705) / 2 + math.sqrt(((1.1705 - 0.9760) / 2) ** 2 + 0.6078**2)


def make_observer(**overrides):
    return SlidingModeObserver(VehicleConfig(),
                               dataclasses.replace(SlidingModeObserverConfig(), **overrides))


# --- parameters ---------------------------------------------------------------------------------


def test_defaults_are_the_papers_values():
    params = SlidingModeObserverConfig()
    params.validate()
    assert params.T2 == [1.2] * 3 and params.L1 == [3.7122] * 3 and params.L2 == [-2.0383] * 3
    assert params.rho == [0.2] * 3 and params.initial_estimate == [0.0] * 6
    P = np.array(params.P)
    assert P[0, 0] == 0.9760 and P[0, 3] == -0.6078 and P[3, 3] == 1.1705 and P[1, 0] == 0.0
    assert 1e-3 <= params.boundary_layer <= 1e-2


def test_parameters_load_from_yaml():
    params = yaml_load_typed(schema=SlidingModeObserverConfig,
                             data="boundary_layer: 0.005\nL1: [4.0, 4.0, 4.0]\n")
    assert params.boundary_layer == 0.005 and params.L1 == [4.0] * 3 and params.T2 == [1.2] * 3
    params.validate()


@pytest.mark.parametrize("overrides, message", [
    (dict(L1=[0.5] * 3), r"A_o .* must be Hurwitz.*eigenvalues \[.*0\.\d+"),
    (dict(P=[[-1.0 if i == j == 0 else (1.0 if i == j else 0.0) for j in range(6)]
             for i in range(6)]), r"P must be positive definite, got eigenvalues \[-1\.0"),
    (dict(P=[[1.0 if i == j else (0.1 if (i, j) == (0, 1) else 0.0) for j in range(6)]
             for i in range(6)]), r"P must be symmetric"),
    (dict(P=[[1.0] * 5] * 5), r"P must be 6x6"),
    (dict(T2=[1.2, 1.2]), r"T2 must have 3 entries"),
    (dict(T2=[1.2, 0.0, 1.2]), r"T2\[1\] must be > 0 \(Eq. 16: a_i > 0\)"),
    (dict(rho=[0.2, -0.1, 0.2]), r"rho\[1\] must be >= 0"),
    (dict(initial_estimate=[0.0] * 5), r"initial_estimate must have 6 entries"),
    (dict(boundary_layer=-1e-3), r"boundary_layer must be >= 0 \(a width, m\)"),
    (dict(L2=[float("nan")] * 3), r"L2\[0\] must be a finite number"),
])
def test_validate_names_the_failed_check(overrides, message):
    params = dataclasses.replace(SlidingModeObserverConfig(), **overrides)
    with pytest.raises(ValueError, match="SlidingModeObserverConfig"):
        params.validate()
    with pytest.raises(ValueError, match=message):
        SlidingModeObserver(VehicleConfig(), params)


# --- the block alone ----------------------------------------------------------------------------


def test_ports_and_no_direct_feedthrough():
    observer = make_observer()
    assert [observer.get_input_port(i).get_name() for i in range(3)] == [
        "measured_pose", "thrust_command", "unknown_dynamics_estimate"]
    assert [observer.get_input_port(i).size() for i in range(3)] == [3, 4, 3]
    assert observer.get_world_velocity_estimate_output_port().size() == 3
    assert observer.get_estimated_state_output_port().size() == 6
    assert observer.get_measured_pose_input_port().get_name() == "measured_pose"
    assert observer.get_thrust_command_input_port().get_name() == "thrust_command"
    assert observer.get_unknown_dynamics_estimate_input_port().get_name() == \
        "unknown_dynamics_estimate"
    for i in range(observer.num_input_ports()):
        for o in range(observer.num_output_ports()):
            assert not observer.HasDirectFeedthrough(i, o)
    for converted in (observer.ToAutoDiffXd(), observer.ToSymbolic()):
        assert not converted.HasAnyDirectFeedthrough()


def _hand_derivatives(estimate, pose, thrust, F_hat, width):
    """Eq. 17-18 per axis with the paper's gains, written out by hand."""
    zeta1, zeta2 = estimate[:3], estimate[3:]
    D1 = zeta1 - pose
    unit = D1 / math.sqrt(D1 @ D1 + width**2)
    vs = -0.2 * NORM_P * unit
    c, s = math.cos(pose[2]), math.sin(pose[2])
    B = np.array([[0.7071, -0.7071, -0.7071, 0.7071],
                  [0.7071, 0.7071, -0.7071, -0.7071],
                  [0.356, -0.356, 0.356, -0.356]])
    body = B @ thrust / np.array([123.8 + 58.0, 123.8 + 58.0, 5.72])
    G_u = np.array([c * body[0] - s * body[1], s * body[0] + c * body[1], body[2]])
    zeta1_dot = 1.2 * zeta1 + zeta2 - 3.7122 * D1 + PBAR1 * vs
    zeta2_dot = -1.44 * zeta1 - 1.2 * zeta2 + F_hat + G_u + 2.0383 * D1 + PBAR3 * vs
    return np.concatenate([zeta1_dot, zeta2_dot])


@pytest.mark.parametrize("connect_F_hat", [True, False])
def test_derivatives_match_a_hand_calculation(connect_F_hat):
    observer = make_observer()
    context = observer.CreateDefaultContext()
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector(), 0.0)
    estimate = np.array([0.3, -0.2, 4.0, 0.1, 0.5, -0.3])
    pose = np.array([0.25, -0.1, 4.02])  # psi beyond pi: used as is, never wrapped
    thrust = np.array([30.0, -12.0, 5.0, -40.0])
    F_hat = np.array([0.2, -0.4, 0.05]) if connect_F_hat else np.zeros(3)
    context.SetContinuousState(estimate)
    observer.get_input_port(0).FixValue(context, pose)
    observer.get_input_port(1).FixValue(context, thrust)
    if connect_F_hat:
        observer.get_input_port(2).FixValue(context, F_hat)
    derivatives = observer.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(derivatives, _hand_derivatives(estimate, pose, thrust, F_hat, 0.01),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        observer.get_world_velocity_estimate_output_port().Eval(context),
        estimate[3:] + 1.2 * estimate[:3], rtol=1e-15)  # Eq. 27
    np.testing.assert_array_equal(
        observer.get_estimated_state_output_port().Eval(context), estimate)


@pytest.mark.parametrize("width", [0.01, 0.0])
def test_n_vehicles_give_the_rows_of_n_single_observers(width):
    initial = [0.1, 0.2, 0.3, -0.1, -0.2, -0.3]
    single = make_observer(boundary_layer=width, initial_estimate=initial)
    assert single.num_input_ports() == 3  # N = 1: no active port
    N = 3
    observer = SlidingModeObserver(single.vehicle, single.params, batch_size=N)
    assert [observer.get_input_port(i).get_name() for i in range(4)] == [
        "measured_pose", "thrust_command", "unknown_dynamics_estimate", "active"]
    assert [observer.get_input_port(i).size() for i in range(4)] == [9, 12, 9, 3]
    assert [observer.get_output_port(i).size() for i in range(3)] == [9, 18, 9]
    context = observer.CreateDefaultContext()
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector(),
                                  initial * N)
    rng = np.random.default_rng(8)
    estimate, pose = rng.normal(size=6 * N), rng.normal(size=3 * N)
    pose[3:6] = estimate[6:9]  # vehicle 1: D1 = 0 (the exact law's 0)
    thrust, F_hat = 30.0 * rng.normal(size=4 * N), rng.normal(size=3 * N)
    context.SetContinuousState(estimate)
    for name, value in (("measured_pose", pose), ("thrust_command", thrust),
                        ("unknown_dynamics_estimate", F_hat), ("active", [1.0, 1.0, 0.0])):
        observer.GetInputPort(name).FixValue(context, value)
    derivatives = observer.EvalTimeDerivatives(context).CopyToVector().reshape(N, 6)
    outputs = [observer.get_output_port(o).Eval(context).reshape(N, -1) for o in range(3)]
    single_context = single.CreateDefaultContext()
    for i in range(N):
        single_context.SetContinuousState(estimate[6 * i:6 * i + 6])
        for port, value, k in ((0, pose, 3), (1, thrust, 4), (2, F_hat, 3)):
            single.get_input_port(port).FixValue(single_context, value[k * i:k * i + k])
        expected = (single.EvalTimeDerivatives(single_context).CopyToVector() if i < 2
                    else np.zeros(6))  # vehicle 2 is frozen
        # Batched matrix products may round the last bit differently.
        np.testing.assert_allclose(derivatives[i], expected, rtol=1e-12, atol=1e-14)
        for o in range(3):
            np.testing.assert_allclose(outputs[o][i],
                                       single.get_output_port(o).Eval(single_context),
                                       rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(derivatives[2], 0.0)
    with pytest.raises(ValueError, match="batch_size"):
        SlidingModeObserver(single.vehicle, single.params, batch_size=0)


def test_initial_estimate_sets_the_default_state():
    initial = [0.1, 0.2, 0.3, -0.1, -0.2, -0.3]
    context = make_observer(initial_estimate=initial).CreateDefaultContext()
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector(), initial)


def test_switching_direction():
    D1 = np.array([3.0, 0.0, 4.0])
    np.testing.assert_allclose(switching_direction(D1, 0.0), [0.6, 0.0, 0.8])
    np.testing.assert_array_equal(switching_direction(np.zeros(3), 0.0), np.zeros(3))  # Eq. 18
    np.testing.assert_allclose(switching_direction(D1, 0.1), D1 / math.sqrt(25.0 + 0.01))
    # Inside the layer it is linear with slope 1/w; AutoDiffXd goes through D1 = 0.
    width = 0.01
    D1_ad = InitializeAutoDiff(np.zeros(3)).ravel()
    np.testing.assert_allclose(ExtractGradient(switching_direction(D1_ad, width)),
                               np.eye(3) / width, rtol=1e-12)
    D1_ad = InitializeAutoDiff(D1).ravel()
    exact = ExtractGradient(switching_direction(D1_ad, 0.0))
    np.testing.assert_allclose(exact, (np.eye(3) - np.outer(D1, D1) / 25.0) / 5.0, atol=1e-12)
    assert np.all(ExtractGradient(switching_direction(InitializeAutoDiff(np.zeros(3)).ravel(),
                                                      0.0)) == 0.0)


def test_linearisation_inside_the_boundary_layer():
    # At D1 = 0 the smoothed term is -rho ||P|| D1 / w, so d(state_dot)/d(state) is
    # A_o - (rho ||P|| / w) [Pbar1; Pbar3] C, per axis by hand.
    width = 0.01
    observer = make_observer(boundary_layer=width)
    context = observer.CreateDefaultContext()
    observer.get_input_port(0).FixValue(context, np.zeros(3))
    observer.get_input_port(1).FixValue(context, np.zeros(4))
    linear = Linearize(observer, context, input_port_index=observer.get_input_port(0).get_index(),
                       output_port_index=observer.get_output_port(0).get_index())
    k = 0.2 * NORM_P / width
    expected_axis = np.array([[1.2 - 3.7122 - k * PBAR1, 1.0],
                              [-(1.44 - 2.0383) - k * PBAR3, -1.2]])
    expected = np.kron(expected_axis, np.eye(3))
    np.testing.assert_allclose(linear.A(), expected, rtol=1e-10, atol=1e-10)
    # Measured pose enters with the opposite sign of zeta1_hat; output is Eq. 27 (no D).
    np.testing.assert_allclose(linear.B(), -(expected - np.kron(
        np.array([[1.2, 1.0], [-1.44, -1.2]]), np.eye(3)))[:, :3], atol=1e-10)
    np.testing.assert_allclose(linear.C(), np.hstack([1.2 * np.eye(3), np.eye(3)]))
    np.testing.assert_array_equal(linear.D(), 0.0)


@pytest.mark.parametrize("width", [0.01, 0.0])
def test_scalar_conversion_agrees_with_double(width):
    observer = make_observer(boundary_layer=width)
    estimate = np.array([0.3, -0.2, 1.0, 0.1, 0.5, -0.3])
    inputs = (np.array([0.25, -0.1, 1.1]), np.array([30.0, -12.0, 5.0, -40.0]),
              np.array([0.2, -0.4, 0.05]))
    contexts = {}
    for name, system in (("double", observer), ("autodiff", observer.ToAutoDiffXd()),
                         ("symbolic", observer.ToSymbolic())):
        contexts[name], _ = evaluate(system, inputs, state=estimate)
    expected = contexts["double"]
    np.testing.assert_allclose([v.value() for v in contexts["autodiff"]], expected, rtol=1e-14)
    np.testing.assert_allclose([v.Evaluate() for v in contexts["symbolic"]], expected, rtol=1e-12)
    assert SlidingModeObserver_[AutoDiffXd] is type(observer.ToAutoDiffXd())


# --- the observer on the plant (open loop) -------------------------------------------------------


def _error_ode(params):
    """Error dynamics with F_hat = F exactly (Eq. 19): Delta_dot = A_o Delta + Pbar [vs; 0]."""
    A_o = params.A_o()
    P = np.array(params.P)
    P_inverse = np.linalg.inv(P)
    gain = np.diag(params.rho) * np.linalg.norm(P, 2)

    def f(delta):
        D1 = delta[:3]
        vs = -gain @ (D1 / math.sqrt(D1 @ D1 + params.boundary_layer**2))
        return A_o @ delta + P_inverse[:, :3] @ vs

    return f


def _rk4(f, x0, t_end, dt):
    xs = [x0]
    x = x0
    for _ in range(int(round(t_end / dt))):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        xs.append(x)
    return np.array(xs)


def _observer_error(run, T2=1.2):
    """Delta = estimate - [eta; eta_dot - T2 eta] from the logs."""
    eta = run["state"][:, :3]
    zeta = np.hstack([eta, run["world_velocity"] - T2 * eta])
    return run["estimated_state"] - zeta


@pytest.mark.slow
@pytest.mark.parametrize("rho", [0.0, 0.2])
def test_error_with_the_oracle_F_matches_an_independent_integration(rho):
    # With F_hat = F the error does not depend on the plant's motion: compare Drake's run with an
    # RK4 integration of Eq. 19 (rho = 0: the exact solution expm(A_o t) Delta(0)).
    params = dataclasses.replace(SlidingModeObserverConfig(), rho=[rho] * 3)
    duration, period = 6.0, 0.01
    run = simulate_observer_open_loop(duration, observer_params=params,
                                      current_config=GaussMarkovCurrentConfig(),
                                      accuracy=1e-8, log_period=period)
    delta = _observer_error(run)
    delta0 = -np.concatenate([PAPER_INITIAL_POSE, -1.2 * np.array(PAPER_INITIAL_POSE)])
    np.testing.assert_allclose(delta[0], delta0, atol=1e-15)
    if rho == 0.0:
        expected = np.array([scipy.linalg.expm(params.A_o() * t) @ delta0 for t in run["t"]])
    else:
        expected = _rk4(_error_ode(params), delta0, duration, 1e-3)[::10]
    assert expected.shape == delta.shape
    np.testing.assert_allclose(delta, expected, atol=1e-7)  # measured 1e-8


def _convergence_time(run, fraction=0.01):
    """Earliest logged time after which |eta_dot_hat - eta_dot| < fraction |eta_dot| for good."""
    error = np.linalg.norm(run["world_velocity_estimate"] - run["world_velocity"], axis=1)
    speed = np.linalg.norm(run["world_velocity"], axis=1)
    late = np.nonzero(error >= fraction * speed)[0]
    return run["t"][late[-1] + 1] if len(late) else 0.0, error, speed


@pytest.mark.slow
@pytest.mark.parametrize("initial_body_velocity, measured, bound", [
    ((0.0, 0.0, 0.0), 1.69, 2.5),  # the paper's start: at rest, estimate zero
    ((0.5, 0.2, 0.1), 2.26, 3.0),  # a moving start: initial velocity error 0.55
])
def test_oracle_F_velocity_error_below_one_percent_of_speed(initial_body_velocity, measured, bound):
    run = simulate_observer_open_loop(60.0, current_config=GaussMarkovCurrentConfig(),
                                      initial_body_velocity=initial_body_velocity)
    time, error, speed = _convergence_time(run)
    print(f"start {initial_body_velocity}: |error| < 1 % of speed from t = {time:.2f} s "
          f"(max error {error.max():.3f}, min speed after {speed[run['t'] >= time].min():.3f})")
    assert time == pytest.approx(measured, abs=0.05)
    assert time < bound  # paper: "about 3 seconds"
    assert speed[run["t"] >= time].min() > 0.5  # the criterion is never met by a vanishing speed
    assert error[run["t"] >= 10.0].max() < 1e-5


def _trapezoid(y, x):
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


@pytest.mark.slow
def test_zero_F_hat_error_stays_bounded():
    run = simulate_observer_open_loop(60.0, current_config=GaussMarkovCurrentConfig(),
                                      feed_oracle_unknown_dynamics=False)
    error = run["world_velocity_estimate"] - run["world_velocity"]
    norm = np.linalg.norm(error, axis=1)
    print(f"F_hat = 0: max |velocity error| {norm.max():.4f} "
          f"(per axis {np.abs(error).max(axis=0).round(4)}), max speed "
          f"{np.linalg.norm(run['world_velocity'], axis=1).max():.3f}")
    assert norm.max() < 0.6  # measured 0.473
    assert norm[run["t"] >= 50.0].max() > 0.1  # the error without F_hat does not vanish
    # Independent peak-to-peak bound per axis: e_v = [T2, 1] Delta_axis is driven by -F (into
    # Delta_2) and by the switching term, |vs_i| <= rho ||P||, through exp(A_o t). Its L1 norms:
    params = SlidingModeObserverConfig()
    A = params.A_o()[np.ix_([0, 3], [0, 3])]
    c = np.array([1.2, 1.0])
    t = np.linspace(0.0, 40.0, 40001)
    impulse = np.array([scipy.linalg.expm(A * tau) for tau in t[::10]])
    l1_F = _trapezoid(np.abs(impulse @ np.array([0.0, -1.0]) @ c), t[::10])
    l1_s = _trapezoid(np.abs(impulse @ np.array([PBAR1, PBAR3]) @ c), t[::10])
    delta0 = -np.array([PAPER_INITIAL_POSE[0], -1.2 * PAPER_INITIAL_POSE[0]])
    transient = np.max(np.abs(impulse @ delta0 @ c))
    F_max = np.abs(run["unknown_dynamics"]).max(axis=0)
    theory = transient + l1_F * F_max + l1_s * 0.2 * NORM_P  # ~1.9 per axis: loose but sure
    assert np.all(np.abs(error).max(axis=0) <= theory)


@pytest.mark.slow
def test_boundary_layer_keeps_an_error_controlled_run_short():
    run = simulate_observer_open_loop(60.0, current_config=GaussMarkovCurrentConfig(),
                                      integration_scheme="runge_kutta3", accuracy=1e-4,
                                      log_period=0.1, max_step_size=1.0)
    print(f"60 s, RK3 at accuracy 1e-4, boundary layer "
          f"{SlidingModeObserverConfig().boundary_layer} m: {run['steps']} steps, "
          f"{run['derivative_evaluations']} derivative evaluations")
    assert run["t"][-1] == pytest.approx(60.0)
    assert run["steps"] < 2500  # measured 1842 (the current's 0.1 s samples alone force 600)


def test_exact_switching_law_makes_an_error_controlled_integrator_chatter():
    # Width 0: the exact sign-like term of Eq. 18. Error control resolves every switch.
    counts = {}
    for width in (0.01, 0.0):
        run = simulate_observer_open_loop(
            0.5, observer_params=SlidingModeObserverConfig(boundary_layer=width),
            log_period=0.1, max_step_size=1.0)
        counts[width] = run["steps"]
    print(f"0.5 s without current, RK3 1e-4: steps {counts}")
    assert counts[0.0] > 20 * counts[0.01]


def test_thrust_schedule_respects_the_limit():
    schedule = open_loop_thrust_schedule()
    samples = np.array([schedule.value(t).ravel() for t in np.linspace(0, 60, 601)])
    assert np.abs(samples).max() <= 60.0
    np.testing.assert_array_equal(samples[0], 0.0)
    with pytest.raises(ValueError, match="limit"):
        open_loop_thrust_schedule(segments=((0.0, 50.0, 20.0, 0.0),))
