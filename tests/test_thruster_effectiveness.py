"""Tests of the thruster-effectiveness estimator's law, block and configuration."""

import numpy as np
import pytest

from auv_drake.blocks.thruster_effectiveness import (
    ThrusterEffectivenessEstimator,
    ThrusterEffectivenessEstimatorConfig,
    kalman_update,
    single_fault_hypotheses,
)
from auv_drake.model.rows import all_vehicles, where_rows
from auv_drake.model.vehicle import VehicleConfig, plant_state_derivatives, rotation_matrix
from conftest import feedthrough

B = np.array([[0.7071, -0.7071, -0.7071, 0.7071],
              [0.7071, 0.7071, -0.7071, -0.7071],
              [0.356, -0.356, 0.356, -0.356]])
LOWER = np.r_[np.zeros(4), -3.0, -3.0]
UPPER = np.r_[np.ones(4), 3.0, 3.0]


def run_linear_case(k_true, current_gain_true, steps=3000, noise=0.5, seed=0,
                    disturbance=None, random_walk=1e-3):
    """y = -B diag(u) k + C V + noise for random commands u and a random current regressor C:
    the regression the estimator's filter solves, built by hand (k a random walk, V constant)."""
    rng = np.random.default_rng(seed)
    x = np.zeros(6)
    covariance = np.eye(6)
    process = np.diag(np.r_[np.full(4, random_walk ** 2), 0.0, 0.0])
    history = []
    for step in range(steps):
        u = rng.uniform(-80.0, 80.0, 4)
        C = rng.normal(0.0, 50.0, (3, 2))
        regressor = np.hstack([-B * u, C])
        y = regressor @ np.r_[k_true, current_gain_true] + rng.normal(0.0, noise, 3)
        if disturbance is not None:
            y = y + disturbance(step, u)
        x, covariance, _, _ = kalman_update(x, covariance + process, regressor, y,
                                            noise ** 2 * np.eye(3), LOWER, UPPER)
        history.append(x.copy())
    return np.array(history)


def test_converges_to_true_effectiveness_loss():
    k_true = np.array([0.5, 0.0, 0.2, 1.0])
    history = run_linear_case(k_true, np.array([-0.4, 0.3]))
    np.testing.assert_allclose(history[-1, :4], k_true, atol=0.01)
    np.testing.assert_allclose(history[-1, 4:], [-0.4, 0.3], atol=0.01)


def test_stays_in_unit_box_under_adversarial_disturbance():
    # A disturbance along the regressor of each k pushes the unconstrained estimate to -2.5 and
    # +3.5 alternately (far outside [0, 1]).
    def push(step, u):
        sign = 1.0 if (step // 200) % 2 else -1.0
        return -B @ (u * (sign * 3.0 + 0.5))
    history = run_linear_case(np.zeros(4), np.zeros(2), disturbance=push, random_walk=0.05)
    assert history[:, :4].min() >= 0.0 and history[:, :4].max() <= 1.0
    assert history[:, :4].min() == 0.0 and history[:, :4].max() == 1.0  # it was pushed


def test_single_fault_hypotheses_against_a_grid():
    # delta maximises 2 a delta - b delta^2 over k_hat + delta in [0, 1]: a grid search agrees.
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = rng.normal(0.0, 50.0, 4)
        b = rng.uniform(1.0, 100.0, 4)
        k_hat = rng.uniform(0.0, 1.0, 4)
        delta, ell = single_fault_hypotheses(a, b, k_hat)
        for j in range(4):
            grid = np.linspace(-k_hat[j], 1.0 - k_hat[j], 20001)
            gains = 2.0 * a[j] * grid - b[j] * grid ** 2
            assert delta[j] == pytest.approx(grid[np.argmax(gains)], abs=1e-4)
            assert ell[j] == pytest.approx(gains.max(), rel=1e-6, abs=1e-6)


def test_ports_and_feedthrough():
    estimator = ThrusterEffectivenessEstimator(
        VehicleConfig(), ThrusterEffectivenessEstimatorConfig(enabled=True))
    for output in ("effectiveness_estimate", "effectiveness_uncertainty", "fault_flags",
                   "fault_flag_times", "current_estimate"):
        for name in ("thrust_command", "pose", "world_velocity_estimate"):
            assert not feedthrough(estimator, name, output)
    assert feedthrough(estimator, "thrust_command", "estimated_delivered_thrust")


@pytest.mark.parametrize("velocity_source", ["pose", "observer"])
def test_the_velocity_estimate_is_read_only_where_it_is_the_velocity_source(velocity_source):
    estimator = ThrusterEffectivenessEstimator(
        VehicleConfig(),
        ThrusterEffectivenessEstimatorConfig(enabled=True, velocity_source=velocity_source))
    context = estimator.CreateDefaultContext()
    estimator.GetInputPort("thrust_command").FixValue(context, np.full(4, 20.0))
    estimator.GetInputPort("pose").FixValue(context, np.array([0.1, -0.2, 0.3]))
    context.SetTime(0.01)
    if velocity_source == "pose":  # the port may stay unconnected
        estimator.EvalUniquePeriodicDiscreteUpdate(context)
    else:
        with pytest.raises(RuntimeError, match="world_velocity_estimate"):
            estimator.EvalUniquePeriodicDiscreteUpdate(context)


@pytest.mark.parametrize("field, value", [("forgetting_factor", 0.0),
                                          ("forgetting_factor", 1.01),
                                          ("loss_random_walk", 0.0),
                                          ("raise_threshold", -0.1),
                                          ("clear_threshold", -0.1),
                                          ("minimum_command", -1.0),
                                          ("detection_start_time", 0.5),
                                          ("dead_threshold", 1.5),
                                          ("velocity_source", "sonar"),
                                          ("innovation_gate", 0.0),
                                          ("explained_fraction", 0.0),
                                          ("isolation_margin", -1.0),
                                          ("confirmation_time", 2.0),
                                          ("maximum_loss_std", 0.01),
                                          ("current_fluctuation_std", [0.1, -0.1]),
                                          # Outside the sane range (a hang, an overflow):
                                          ("period", 1e-300),
                                          ("period", 1e308),
                                          ("equation_noise", [0.3, 1e-300, 0.01]),
                                          ("current_fluctuation_std", [1e308, 0.1]),
                                          ("max_current_speed", 1e308),
                                          ("start_time", 1e308),
                                          ("minimum_command", 1e308),
                                          ("raise_hold_time", 1e308)])
def test_bad_config_names_the_field(field, value):
    config = ThrusterEffectivenessEstimatorConfig(**{field: value})
    with pytest.raises(ValueError, match=f"ThrusterEffectivenessEstimatorConfig.{field}"):
        config.validate()


def test_inverted_hysteresis_is_rejected():
    config = ThrusterEffectivenessEstimatorConfig(raise_threshold=0.2, clear_threshold=0.3)
    with pytest.raises(ValueError, match="clear_threshold must be below raise_threshold"):
        config.validate()


def simulate_vehicle(lost_thruster=None, loss_time=8.0, duration=12.0,
                     current=(-0.3, -0.2), ramp=None):
    """A hand-built run: Eq. 1 integrated with RK4 at 1 ms (``plant_state_derivatives``, a
    constant current) under commands that are sums of sines (each thruster its own frequencies,
    so every loss is excited), thruster ``lost_thruster`` (1-based) delivering nothing from
    ``loss_time``, or ``ramp(t)`` the loss of thruster 1; ``current`` the world current (Vx,
    Vy) in m/s, or a function of t giving it (held over each 0.01 s). Returns (t, command,
    pose, world velocity, true k), sampled at 0.01 s as the estimator reads them (the command
    held over the past period)."""
    vehicle = VehicleConfig()
    current_of = current if callable(current) else (lambda t: current)
    substeps, period = 10, 0.01
    h = period / substeps
    state = np.zeros(6)
    frequencies = np.array([[0.31, 0.53], [0.41, 0.67], [0.23, 0.83], [0.37, 0.59]])
    samples = []
    command = np.zeros(4)
    k = np.zeros(4)
    for step in range(int(round(duration / period)) + 1):
        t = step * period
        world_velocity = rotation_matrix(state[2]) @ state[3:]
        samples.append((t, command.copy(), state[:3].copy(), world_velocity, k.copy()))
        command = 40.0 * np.sin(2 * np.pi * frequencies[:, 0] * t) + 25.0 * np.sin(
            2 * np.pi * frequencies[:, 1] * t + np.arange(4))
        k = np.zeros(4)
        if lost_thruster is not None and t >= loss_time - 1e-9:
            k[lost_thruster - 1] = 1.0
        if ramp is not None:
            k[0] = ramp(t)
        delivered = (1.0 - k) * command
        current_world = np.array([*current_of(t), 0.0])
        for _ in range(substeps):
            f1 = plant_state_derivatives(vehicle, state, delivered, current_world)
            f2 = plant_state_derivatives(vehicle, state + 0.5 * h * f1, delivered,
                                         current_world)
            f3 = plant_state_derivatives(vehicle, state + 0.5 * h * f2, delivered,
                                         current_world)
            f4 = plant_state_derivatives(vehicle, state + h * f3, delivered, current_world)
            state = state + h / 6.0 * (f1 + 2 * f2 + 2 * f3 + f4)
    return [np.array(column) for column in zip(*samples)]


def estimate_over(samples, config=None):
    config = config or ThrusterEffectivenessEstimatorConfig(enabled=True)
    estimator = ThrusterEffectivenessEstimator(VehicleConfig(), config)
    state = estimator.initial_state()
    k_hat, flags, flag_times = [], [], []
    for t, command, pose, world_velocity, _ in zip(*samples):
        state = estimator.step(state, t, command, pose, world_velocity)
        k_hat.append(state[estimator._slices["x"]][:4].copy())
        flags.append(state[estimator._slices["flags"]].copy())
        flag_times.append(state[estimator._slices["flag_times"]].copy())
    return np.array(k_hat), np.array(flags), np.array(flag_times), estimator, state


@pytest.mark.parametrize("lost", [1, 2, 3, 4])
def test_isolates_the_thruster_that_dies(lost):
    # Hand-built case (Eq. 1 integrated, known truth): thruster `lost` dies at 8 s. Only its
    # estimate moves and only its flag rises.
    samples = simulate_vehicle(lost_thruster=lost)
    t = samples[0]
    k_hat, flags, flag_times, _, _ = estimate_over(samples)
    j = lost - 1
    after = t >= 8.0
    reached = t[after & (k_hat[:, j] >= 0.9)]
    assert len(reached) and reached[0] - 8.0 <= 1.0
    others = np.arange(4) != j
    assert np.abs(k_hat[t >= 5.0][:, others]).max() <= 0.05
    np.testing.assert_array_equal(flags[-1], np.eye(4)[j])
    assert np.all(flags[:, others] == 0.0)
    assert 8.0 <= flag_times[-1, j] <= 9.0


def test_follows_a_slow_ramp_without_moving_healthy_thrusters():
    # Thruster 1's loss ramps as Eq. 41 (to 0.5, time constant 4 s) from 6 s: no jump for the
    # hypotheses, the random walk follows it.
    ramp = lambda t: 0.5 * (1.0 - np.exp(-(t - 6.0) / 4.0)) if t >= 6.0 else 0.0  # noqa: E731
    samples = simulate_vehicle(duration=20.0, ramp=ramp)
    t, k_true = samples[0], samples[4]
    k_hat, _, _, _, _ = estimate_over(samples)
    late = t >= 16.0
    assert np.abs(k_hat[late, 0] - k_true[late, 0]).max() <= 0.05
    assert np.abs(k_hat[t >= 5.0, 1:]).max() <= 0.05


def test_no_flag_without_a_fault():
    samples = simulate_vehicle(duration=20.0)
    k_hat, flags, _, _, _ = estimate_over(samples)
    assert np.all(flags == 0.0)
    assert np.abs(k_hat).max() <= 0.05


def test_no_flag_when_the_current_steps_before_detection_starts():
    # The current along pi/4 steps from 0.2 to 0.68 m/s at 2 s and back to 0.45 m/s at 5 s, when
    # detection starts (the no-fault paper run of seed 24 has such a window): the mean must keep
    # learning (the estimator's old fluctuation model pinned it at 0.28 m/s) and the losses'
    # prior must not take the mismatch (0.09 with the old prior and model).
    def current(t):
        speed = -0.2 if t < 2.0 else (-0.68 if t < 5.0 else -0.45)
        return (speed / np.sqrt(2.0), speed / np.sqrt(2.0))
    samples = simulate_vehicle(duration=10.0, current=current)
    t = samples[0]
    k_hat, flags, _, estimator, state = estimate_over(samples)
    assert np.all(flags == 0.0)
    assert np.abs(k_hat[t >= 5.0]).max() <= 0.05
    mean = state[estimator._slices["x"]][4:6]
    assert np.all(np.abs(mean - current(10.0)) <= 0.06)


def test_fluctuation_widens_across_an_uncertain_direction():
    estimator = ThrusterEffectivenessEstimator(VehicleConfig(),
                                               ThrusterEffectivenessEstimatorConfig())
    along, across = estimator.config.current_fluctuation_std
    mean = np.array([0.3, 0.0])
    known = estimator._fluctuation_covariance(mean, 1e-12 * np.eye(2))
    np.testing.assert_allclose(known, np.diag([along ** 2, across ** 2]), atol=1e-12)
    # The direction known to 0.1 rad (mean's across std 0.03 m/s at 0.3 m/s).
    widened = estimator._fluctuation_covariance(mean, np.diag([0.0, 0.03 ** 2]))
    np.testing.assert_allclose(widened, np.diag([along ** 2, across ** 2 + (0.1 * along) ** 2]))
    # No direction at all (sigma_theta^2 capped at 1): the along variance added across.
    unknown = estimator._fluctuation_covariance(mean, np.eye(2))
    np.testing.assert_allclose(unknown, along ** 2 * np.eye(2) + np.diag([0, across ** 2]))


def yaw_only_case(config):
    """Thrusters 1 and 3 at 50 N (a pure yaw moment, B u = [0, 0, 35.6]) on a vehicle that does
    not move: only k_1 = k_3 = 1 explains it (the current cannot make a yaw moment at rest), and
    no single thruster does (the hypotheses give up and reset every loss)."""
    estimator = ThrusterEffectivenessEstimator(VehicleConfig(), config)
    state = estimator.initial_state()
    history = []
    for step in range(900):
        t = step * config.period
        state = estimator.step(state, t, [50.0, 0.0, 50.0, 0.0], np.zeros(3), np.zeros(3))
        history.append((t, state[estimator._slices["x"]][:4].copy(),
                        state[estimator._slices["flags"]].copy(),
                        state[estimator._slices["flag_times"]].copy()))
    return estimator, state, history


def test_no_estimate_or_flag_before_detection_start_time():
    config = ThrusterEffectivenessEstimatorConfig(enabled=True, detection_start_time=5.0)
    _, _, history = yaw_only_case(config)
    for t, k_hat, flags, _ in history:
        if t < 5.0 - 1e-9:
            assert np.all(k_hat == 0.0) and np.all(flags == 0.0)
    t, k_hat, flags, times = history[-1]
    np.testing.assert_allclose(k_hat, [1.0, 0.0, 1.0, 0.0], atol=0.05)
    np.testing.assert_array_equal(flags, [1.0, 0.0, 1.0, 0.0])
    assert 5.0 <= times[0] <= 7.0 and times[1] == -1.0


def test_unexcited_loss_variance_is_capped():
    config = ThrusterEffectivenessEstimatorConfig(enabled=True, loss_random_walk=0.5,
                                                  maximum_loss_std=0.3)
    estimator = ThrusterEffectivenessEstimator(VehicleConfig(), config)
    state = estimator.initial_state()
    for step in range(1200):
        state = estimator.step(state, step * config.period, np.zeros(4), np.zeros(3),
                               np.zeros(3))
    covariance = state[estimator._slices["covariance"]].reshape(8, 8)
    np.testing.assert_allclose(np.sqrt(np.diag(covariance)[:4]), 0.3, rtol=1e-9)


def test_dead_thruster_snaps_to_one_once_no_longer_commanded():
    config = ThrusterEffectivenessEstimatorConfig(enabled=True, dead_threshold=0.6)
    estimator = ThrusterEffectivenessEstimator(VehicleConfig(), config)
    x, flags = estimator._slices["x"], estimator._slices["flags"]
    for k_before, flagged, expected in ((0.7, 1.0, 1.0), (0.5, 1.0, 0.5), (0.7, 0.0, 0.7)):
        state = estimator.initial_state()
        state[estimator._slices["started"]] = 2.0
        state[x.start] = k_before
        state[flags.start] = flagged
        state = estimator.step(state, 10.0, [0.0, 30.0, 30.0, 30.0], np.zeros(3), np.zeros(3))
        assert state[x.start] == pytest.approx(expected, abs=1e-12)


def test_kalman_update_with_the_callers_prediction_is_the_same_update():
    rng = np.random.default_rng(4)
    x = rng.uniform(0.0, 0.5, 6)
    root = rng.normal(size=(6, 6))
    covariance = root @ root.T + np.eye(6)
    H = rng.normal(size=(3, 6))
    measurement = rng.normal(size=3)
    R = np.diag([0.3, 0.3, 0.01]) ** 2
    innovation = measurement - H @ x
    HP = H @ covariance
    S = HP @ H.T + R
    fresh = kalman_update(x, covariance, H, measurement, R, LOWER, UPPER)
    given = kalman_update(x, covariance, H, measurement, R, LOWER, UPPER, (innovation, HP, S))
    for a, b in zip(fresh, given):
        np.testing.assert_array_equal(a, b)


def test_forgetting_factor_inflates_the_losses_covariance():
    # No command: the losses' columns of H are 0, so the update leaves their variance at the
    # prediction's P / forgetting_factor + random walk.
    variances = {}
    for factor in (1.0, 0.9):
        config = ThrusterEffectivenessEstimatorConfig(enabled=True, forgetting_factor=factor)
        estimator = ThrusterEffectivenessEstimator(VehicleConfig(), config)
        state = estimator.initial_state()
        state[estimator._slices["started"]] = 2.0
        covariance = state[estimator._slices["covariance"]].reshape(8, 8)
        covariance[:4, :4] = 0.01 * np.eye(4)
        state[estimator._slices["covariance"]] = covariance.ravel()
        state = estimator.step(state, 10.0, np.zeros(4), np.zeros(3), np.zeros(3))
        variances[factor] = np.diag(state[estimator._slices["covariance"]].reshape(8, 8))[:4]
    walk = config.loss_random_walk ** 2 * config.period
    np.testing.assert_allclose(variances[1.0], 0.01 + walk, rtol=1e-9)
    np.testing.assert_allclose(variances[0.9], 0.01 / 0.9 + walk, rtol=1e-9)


def test_row_selections_for_one_vehicle_and_a_batch():
    # One vehicle's conditions are scalars (the chosen object itself), a batch's (N,) arrays
    # broadcast over each row's vector or matrix.
    vector, matrix = np.arange(3.0), np.ones((2, 2))
    assert where_rows(np.True_, vector, 0.0) is vector
    assert where_rows(np.False_, vector, 0.0) == 0.0
    assert all_vehicles(np.True_) and not all_vehicles(np.array([True, False]))
    condition = np.array([True, False])
    np.testing.assert_array_equal(where_rows(condition, np.ones((2, 3)), 0.0),
                                  [[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(where_rows(condition, matrix, np.zeros((2, 2, 2))),
                                  [matrix, np.zeros((2, 2))])
