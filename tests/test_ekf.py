"""Tests of the extended Kalman filter (auv_drake.blocks.ekf)."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from auv_drake.blocks.ekf import ExtendedKalmanFilter, ExtendedKalmanFilterConfig
from auv_drake.model.ekf_model import (
    HEADING_MEASUREMENT_MATRIX,
    HISTORY_SIZE,
    LOG_SIZE,
    POSITION_MEASUREMENT_MATRIX,
    NominalOdinModel,
    predict,
    update,
)
from auv_drake.blocks.plant import OdinPlant
from auv_drake.model.vehicle import VehicleConfig, plant_state_derivatives
from auv_drake.model.seeding import seeded_generator

PERIOD = 0.01


class LinearModel:
    """x_dot = A x + B u, for the linear-case comparison."""

    def __init__(self, A, B):
        self.A = np.asarray(A, float)
        self.B = np.asarray(B, float)

    def derivatives(self, x, u):
        return self.A @ x + self.B @ u

    def jacobian(self, x, u):
        return self.A.copy()


def _linear_model():
    A = np.zeros((6, 6))
    A[:3, 3:] = [[1.0, 0.2, 0.0], [-0.2, 1.0, 0.0], [0.0, 0.0, 1.0]]
    A[3:, 3:] = [[-0.5, 0.1, 0.0], [-0.1, -0.4, 0.05], [0.0, 0.02, -0.3]]
    B = np.zeros((6, 4))
    B[3:, :] = seeded_generator(7, 1).standard_normal((3, 4)) * 0.01
    return LinearModel(A, B)


class _Driver:
    """Runs the filter's periodic update by hand with chosen inputs at each update time."""

    def __init__(self, ekf):
        self.ekf = ekf
        self.context = ekf.CreateDefaultContext()
        for name, size in (("position_measurement", 2), ("position_time", 1),
                           ("position_count", 1), ("heading_measurement", 1), ("heading_time", 1),
                           ("heading_count", 1), ("thrust_command", 4)):
            self.fix(name, np.zeros(size))
        self.counts = {"position": 0, "heading": 0}

    def deliver(self, channel, value, taken_at):
        self.counts[channel] += 1
        self.fix(f"{channel}_measurement", np.atleast_1d(value))
        self.fix(f"{channel}_time", [taken_at])
        self.fix(f"{channel}_count", [self.counts[channel]])

    def fix(self, name, value):
        self.ekf.GetInputPort(name).FixValue(self.context, np.asarray(value, float))

    def step(self, t, thrust):
        self.fix("thrust_command", thrust)
        self.context.SetTime(t)
        values = self.ekf.EvalUniquePeriodicDiscreteUpdate(self.context)
        self.context.SetDiscreteState(values)

    def estimate(self):
        return self.ekf.estimate(self.context)


def _thrust(k):
    return np.array([20.0 + 5 * math.sin(0.3 * k), -10.0, -5.0 + 0.2 * k, 18.0])


# -- (a) the linear case -------------------------------------------------------------------------

def test_linear_case_equals_a_hand_written_linear_kalman_filter():
    """The LeafSystem, given a linear model, is the discrete linear Kalman filter: exact
    discretisation (expm) against its RK4 / Taylor-4 transition, standard-form covariance update
    against its Joseph form, in-order processing against its latency replay."""
    model = _linear_model()
    params = ExtendedKalmanFilterConfig(
        acceleration_noise_density=[0.3, 0.2, 0.1], pose_noise_density=[0.01, 0.02, 0.005],
        position_noise_std=[0.02, 0.03], heading_noise_std=0.004,
        initial_covariance_diagonal=[0.5, 0.4, 0.3, 0.2, 0.1, 0.05],
        initial_estimate=[0.1, -0.2, 0.3, 0.0, 0.1, 0.0],
        initialize_from_first_measurement=False, history_length=0.05)
    ekf = ExtendedKalmanFilter(params=params, model=model)
    driver = _Driver(ekf)
    rng = seeded_generator(7, 2)
    measurements = {}  # update index -> list of (channel, value), taken at that update's time
    for k in range(60):
        measurements[k] = []
        if k % 3 == 0:
            measurements[k].append(("position", rng.standard_normal(2)))
        if k % 2 == 1:
            measurements[k].append(("heading", rng.standard_normal(1)))

    # Hand-written linear KF (exact zero-order-hold discretisation, standard covariance update).
    A, B = model.A, model.B
    block = np.zeros((10, 10))
    block[:6, :6] = A * PERIOD
    block[:6, 6:] = B * PERIOD
    transition = scipy.linalg.expm(block)
    Ad, Bd = transition[:6, :6], transition[:6, 6:]
    Qd = params.process_noise_density_matrix() * PERIOD
    R = {"position": np.diag(np.square(params.position_noise_std)),
         "heading": np.array([[params.heading_noise_std ** 2]])}
    H = {"position": POSITION_MEASUREMENT_MATRIX, "heading": HEADING_MEASUREMENT_MATRIX}
    x = np.array(params.initial_estimate)
    P = np.diag(params.initial_covariance_diagonal)

    def correct(x, P, channel, value):
        S = H[channel] @ P @ H[channel].T + R[channel]
        K = P @ H[channel].T @ np.linalg.inv(S)
        return x + K @ (value - H[channel] @ x), (np.eye(6) - K @ H[channel]) @ P

    for k in range(60):
        t = k * PERIOD
        # Position delivered with no delay (seen at its own update), heading one update late.
        for channel, value in measurements[k]:
            if channel == "position":
                driver.deliver("position", value, t)
        if k >= 1:
            for channel, value in measurements[k - 1]:
                if channel == "heading":
                    driver.deliver("heading", value, t - PERIOD)
        driver.step(t, _thrust(k))

        # The hand filter in time order: finish t_(k-1) with its heading, predict, then the
        # position at t_k (the heading taken at t_k is not known yet to either filter).
        if k >= 1:
            for channel, value in measurements[k - 1]:
                if channel == "heading":
                    x, P = correct(x, P, channel, value)
            x = Ad @ x + Bd @ _thrust(k)
            P = Ad @ P @ Ad.T + Qd
        for channel, value in measurements[k]:
            if channel == "position":
                x, P = correct(x, P, channel, value)

        x_filter, P_filter = driver.estimate()
        np.testing.assert_allclose(x_filter, x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(P_filter, P, rtol=0, atol=1e-9)
    assert np.max(np.abs(x)) > 0.05  # the comparison is not between two zeros
    assert np.max(np.abs(np.diag(P) - params.initial_covariance_diagonal)) > 0.01


def test_nominal_model_jacobian_matches_autodiff_of_the_plant():
    """Finite-difference F against AutoDiffXd through plant_state_derivatives (zero current),
    including a state with zero velocity (the |u| u kink of the quadratic drag)."""
    vehicle = VehicleConfig()
    model = NominalOdinModel(vehicle)
    thrust = np.array([12.0, -7.0, 3.0, 9.0])
    # At zero velocity central differences straddle the |u| u kink: their error is O(h) there,
    # quadratic_drag * h / M (4e-7 1/s for surge, 3.5e-7 for yaw), O(h^2) elsewhere.
    for state, tolerance in (([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1e-6),
                             ([1.0, -2.0, 0.7, 0.4, -0.15, 0.3], 1e-8),
                             ([-3.0, 5.0, -2.5, -0.6, 0.25, -0.8], 1e-8)):
        state = np.array(state)
        state_autodiff = InitializeAutoDiff(state).reshape(-1)
        f = plant_state_derivatives(vehicle, state_autodiff, thrust, np.zeros(3))
        expected = ExtractGradient(f)
        np.testing.assert_allclose(model.jacobian(state, thrust), expected, rtol=0,
                                   atol=tolerance)
        np.testing.assert_allclose(
            model.derivatives(state, thrust),
            plant_state_derivatives(vehicle, state, thrust, np.zeros(3)), rtol=0, atol=1e-12)


def test_update_joseph_form_is_symmetric_and_equals_the_standard_form():
    rng = seeded_generator(7, 3)
    L = rng.standard_normal((6, 6))
    P = L @ L.T + 0.1 * np.eye(6)
    x = rng.standard_normal(6)
    H = POSITION_MEASUREMENT_MATRIX
    R = np.diag([0.01, 0.02])
    z = rng.standard_normal(2)
    x_new, P_new, innovation = update(x, P, z, H, R)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    np.testing.assert_allclose(innovation, z - x[:2], atol=1e-15)
    np.testing.assert_allclose(x_new, x + K @ (z - H @ x), atol=1e-12)
    np.testing.assert_allclose(P_new, (np.eye(6) - K @ H) @ P, atol=1e-12)
    assert np.array_equal(P_new, P_new.T)


# -- (b) on the plant ----------------------------------------------------------------------------

class _TestPoseChannels(LeafSystem):
    """Position and heading channels for the test: each samples the plant's pose every period,
    adds seeded Gaussian noise and delivers the sample one period later (latency = period)."""

    def __init__(self, position_period, position_std, heading_period, heading_std, seed):
        LeafSystem.__init__(self)
        self.pose_input_port = self.DeclareVectorInputPort("pose", 3)
        self.seed = seed
        # Per channel state: [pending value (m), pending time, delivered value (m), delivered
        # time, count].
        for name, size, period, std, stream in (
                ("position", 2, position_period, position_std, 1),
                ("heading", 1, heading_period, heading_std, 2)):
            index = self.DeclareDiscreteState(2 * size + 3)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period, 0.0, self._make_update(index, size, period, std, stream))
            self.DeclareVectorOutputPort(
                f"{name}_measurement", size,
                self._make_output(index, lambda v, size=size: v[size + 1:2 * size + 1]),
                prerequisites_of_calc={self.xd_ticket()})
            self.DeclareVectorOutputPort(
                f"{name}_time", 1, self._make_output(index, lambda v, size=size: [v[2 * size + 1]]),
                prerequisites_of_calc={self.xd_ticket()})
            self.DeclareVectorOutputPort(
                f"{name}_count", 1, self._make_output(index, lambda v: [v[-1]]),
                prerequisites_of_calc={self.xd_ticket()})

    def _make_update(self, index, size, period, std, stream):
        def calc(context, discrete_state):
            t = context.get_time()
            value = np.array(context.get_discrete_state(index).get_value())
            k = int(round(t / period))
            pose = self.pose_input_port.Eval(context)
            sample = (pose[:2] if size == 2 else pose[2:]) + std * seeded_generator(
                self.seed, stream, k).standard_normal(size)
            new = value.copy()
            if k >= 1:  # deliver the pending sample, taken one period ago
                new[size + 1:2 * size + 2] = value[:size + 1]
                new[-1] = value[-1] + 1
            new[:size] = sample
            new[size] = t
            discrete_state.set_value(index, new)
            return EventStatus.Succeeded()
        return calc

    def _make_output(self, index, select):
        def calc(context, output):
            output.SetFromVector(select(np.array(context.get_discrete_state(index).get_value())))
        return calc


def _run_on_plant(duration, params, thrust=(20.0, -10.0, -5.0, 18.0),
                  initial_velocity=(0.2, -0.1, 0.05), current=None):
    """The EKF on the plant (constant thrust; a constant world ``current`` [V_x, V_y] if given)
    through the test sensors (position 10 Hz / 2 cm / 0.1 s late, heading 50 Hz / 2 mrad /
    20 ms); returns (ekf, its context, the plant's true state) at ``duration``."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(OdinPlant())
    thrust_source = builder.AddSystem(ConstantVectorSource(np.array(thrust)))
    if current is not None:
        current_source = builder.AddSystem(ConstantVectorSource(np.array([*current, 0.0])))
        builder.Connect(current_source.get_output_port(), plant.get_current_input_port())
    sensors = builder.AddSystem(_TestPoseChannels(0.1, 0.02, 0.02, 0.002, seed=3))
    ekf = builder.AddSystem(ExtendedKalmanFilter(params=params))
    builder.Connect(thrust_source.get_output_port(), plant.get_thrust_input_port())
    builder.Connect(thrust_source.get_output_port(), ekf.get_thrust_command_input_port())
    builder.Connect(plant.get_pose_output_port(), sensors.pose_input_port)
    for name in ("position_measurement", "position_time", "position_count",
                 "heading_measurement", "heading_time", "heading_count"):
        builder.Connect(sensors.GetOutputPort(name), ekf.GetInputPort(name))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.set_initial_state(plant_context, [0.3, -0.2, 0.1], initial_velocity)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    simulator.AdvanceTo(duration)
    ekf_context = ekf.GetMyContextFromRoot(context)
    truth = plant_context.get_continuous_state_vector().CopyToVector()
    return ekf, ekf_context, truth


@pytest.mark.slow
def test_converges_to_the_true_state_on_the_plant_with_noisy_delayed_measurements():
    """Position 10 Hz, 2 cm, 0.1 s late; heading 50 Hz, 2 mrad, 20 ms late; exact model (no
    current, no fault); the filter starts at rest with the vehicle moving (0.2 m/s)."""
    params = ExtendedKalmanFilterConfig(
        acceleration_noise_density=[0.01, 0.01, 0.01], position_noise_std=[0.02, 0.02],
        heading_noise_std=0.002)
    ekf, context, truth = _run_on_plant(8.0, params)
    # AdvanceTo(8.0) leaves the update at 8.0 pending: the last posterior is at 7.99 s, and the
    # outputs extrapolate it to 8.0 s (a 1 rad/s turn makes the 10 ms visible in psi).
    x = ekf.extrapolated_state(context)
    _, P = ekf.estimate(context)
    error = x - truth
    sigma = np.sqrt(np.diag(P))
    assert np.all(np.abs(error) < 4 * sigma), (error, sigma)
    assert np.all(np.abs(error[:2]) < 0.02) and abs(error[2]) < 0.003
    assert np.all(np.abs(error[3:]) < 0.01), error
    # It had something to converge from: the initial velocity error was 0.23 (m/s, rad/s), and
    # the vehicle is still moving and turning (a zero estimate would fail the bound above).
    assert np.linalg.norm(truth[3:5]) > 0.1 and abs(truth[5]) > 0.1
    assert ekf.GetOutputPort("dropped_measurement_count").Eval(context)[0] == 0
    # The world velocity output is J(psi) nu of the estimate.
    psi = x[2]
    expected = [math.cos(psi) * x[3] - math.sin(psi) * x[4],
                math.sin(psi) * x[3] + math.cos(psi) * x[4], x[5]]
    np.testing.assert_allclose(
        ekf.get_world_velocity_estimate_output_port().Eval(context), expected, atol=1e-12)


# -- (c) latency ---------------------------------------------------------------------------------

def _odin_filter(**overrides):
    params = ExtendedKalmanFilterConfig(**overrides)
    return ExtendedKalmanFilter(params=params)


def test_a_delayed_measurement_gives_the_estimate_of_applying_it_at_its_timestamp():
    """Heading taken at 0.05 s, delivered at 0.15 s, against the same heading delivered to the
    update at 0.05 s (the filter is first initialised by measurements at 0)."""
    final = []
    for delayed in (False, True):
        driver = _Driver(_odin_filter())
        driver.deliver("position", [0.1, -0.1], 0.0)
        driver.deliver("heading", [0.2], 0.0)
        for k in range(21):
            t = k * PERIOD
            if k == (15 if delayed else 5):
                driver.deliver("heading", [0.25], 0.05)
            driver.step(t, _thrust(k))
        final.append(driver.estimate())
    np.testing.assert_allclose(final[1][0], final[0][0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(final[1][1], final[0][1], rtol=0, atol=1e-12)
    # And the measurement mattered (against a run without it).
    driver = _Driver(_odin_filter())
    driver.deliver("position", [0.1, -0.1], 0.0)
    driver.deliver("heading", [0.2], 0.0)
    for k in range(21):
        driver.step(k * PERIOD, _thrust(k))
    assert abs(driver.estimate()[0][2] - final[0][0][2]) > 1e-3


class _CountingModel:
    """The nominal model without its compiled update (the filter runs the update's Python form),
    counting its predictions."""

    def __init__(self):
        self.inner = NominalOdinModel(VehicleConfig())
        self.state_size = self.inner.state_size
        self.calls = 0

    def derivatives(self, x, thrust):
        return self.inner.derivatives(x, thrust)

    def jacobian(self, x, thrust):
        return self.inner.jacobian(x, thrust)

    def predict(self, *args):
        self.calls += 1
        return self.inner.predict(*args)


def test_an_update_whose_replay_rewrites_the_prior_at_t_does_not_predict_it():
    """Fixes one period late (a 100 Hz tank motion capture): each update's replay starts at the
    previous row and rewrites the prior at t, so the update's own prediction to t is skipped
    (one prediction an update: the replay's, from the fixes' time to t); an update without a
    fix still predicts. The estimate is the compiled filter's, bit for bit."""
    model = _CountingModel()
    drivers = [_Driver(ExtendedKalmanFilter(params=ExtendedKalmanFilterConfig(), model=model)),
               _Driver(_odin_filter())]
    for driver in drivers:
        driver.deliver("position", [0.1, -0.1], 0.0)
        driver.deliver("heading", [0.2], 0.0)
        driver.step(0.0, _thrust(0))
    for k in range(1, 21):
        for driver in drivers:
            driver.deliver("position", [0.1 + 0.01 * k, -0.1], (k - 1) * PERIOD)
            driver.deliver("heading", [0.2 + 0.002 * k], (k - 1) * PERIOD)
            driver.step(k * PERIOD, _thrust(k))
    assert model.calls == 20
    x = drivers[0].estimate()[0]
    assert np.all(np.isfinite(x)) and abs(x[0] - 0.29) < 0.05  # the fixes were applied
    for driver in drivers:
        driver.step(21 * PERIOD, _thrust(21))  # no new fix: the prior at t is the estimate
    assert model.calls == 21
    for python_form, compiled in zip(drivers[0].estimate(), drivers[1].estimate()):
        np.testing.assert_array_equal(python_form, compiled)


def test_out_of_sequence_off_grid_measurements_are_applied_in_timestamp_order():
    """Position taken at 0.043 s delivered at 0.15 s, after a heading taken at 0.081 s delivered
    at 0.09 s: the result equals predicting and correcting in timestamp order by hand, with the
    thrust of each interval."""
    params = ExtendedKalmanFilterConfig()
    driver = _Driver(ExtendedKalmanFilter(params=params))
    driver.deliver("position", [0.1, -0.1], 0.0)
    driver.deliver("heading", [0.2], 0.0)
    for k in range(21):
        if k == 9:
            driver.deliver("heading", [0.26], 0.081)
        if k == 15:
            driver.deliver("position", [0.13, -0.08], 0.043)
        driver.step(k * PERIOD, _thrust(k))

    model = NominalOdinModel(VehicleConfig())
    Qc = params.process_noise_density_matrix()
    R_position = np.diag(np.square(params.position_noise_std))
    R_heading = np.array([[params.heading_noise_std ** 2]])
    x = np.array(params.initial_estimate, float)
    P = np.diag(params.initial_covariance_diagonal)
    # Initialisation at t = 0 from the first measurements.
    x[:3] = [0.1, -0.1, 0.2]
    P[:3, :] = 0.0
    P[:, :3] = 0.0
    P[:2, :2] = R_position
    P[2, 2] = R_heading[0, 0]
    events = {4: (0.043, "position"), 8: (0.081, "heading")}
    for k in range(1, 21):  # interval [t_(k-1), t_k] with the thrust read at t_k
        t_start = (k - 1) * PERIOD
        if k - 1 in events:
            t_m, channel = events[k - 1]
            x, P = predict(model, x, P, _thrust(k), t_m - t_start, Qc)
            if channel == "position":
                x, P, _ = update(x, P, np.array([0.13, -0.08]), POSITION_MEASUREMENT_MATRIX,
                                 R_position)
            else:
                x, P, _ = update(x, P, np.array([0.26]), HEADING_MEASUREMENT_MATRIX, R_heading)
            t_start = t_m
        x, P = predict(model, x, P, _thrust(k), k * PERIOD - t_start, Qc)
    x_filter, P_filter = driver.estimate()
    np.testing.assert_allclose(x_filter, x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(P_filter, P, rtol=0, atol=1e-12)


def test_a_measurement_older_than_the_history_is_dropped_and_counted():
    runs = []
    for deliver_old in (False, True):
        driver = _Driver(_odin_filter(history_length=0.05))
        driver.deliver("position", [0.1, -0.1], 0.0)
        driver.deliver("heading", [0.2], 0.0)
        for k in range(12):
            if deliver_old and k == 10:
                driver.deliver("heading", [0.5], 0.03)  # 0.07 s old at 0.10 s > 0.05 s
            driver.step(k * PERIOD, _thrust(k))
        runs.append(driver)
    np.testing.assert_array_equal(runs[1].estimate()[0], runs[0].estimate()[0])
    count = runs[1].ekf.GetOutputPort("dropped_measurement_count").Eval(runs[1].context)[0]
    assert count == 1
    assert runs[0].ekf.GetOutputPort("dropped_measurement_count").Eval(runs[0].context)[0] == 0


def test_a_fix_without_a_valid_time_is_dropped_and_counted():
    """A fix taken at NaN is dropped and counted like one older than the history: the log
    stays in time order (no NaN row in it) and the other fixes are applied at their times."""
    runs = []
    for bad_time in (math.nan, -1.0):
        driver = _Driver(_odin_filter())
        for k in range(30):
            driver.deliver("position", [0.1 + 0.01 * k, -0.1],
                           bad_time if k == 5 else max(k - 1, 0) * PERIOD)
            driver.deliver("heading", [0.2 + 0.002 * k], max(k - 2, 0) * PERIOD)
            driver.step(k * PERIOD, _thrust(k))
        runs.append(driver)
    for group in range(4):
        np.testing.assert_array_equal(*(driver.context.get_discrete_state(group).get_value()
                                        for driver in runs))
    assert not np.isnan(runs[0].context.get_discrete_state(3).get_value()).any()
    assert runs[0].ekf.GetOutputPort("dropped_measurement_count").Eval(runs[0].context)[0] == 1


def test_updates_at_one_time_that_overflow_the_log_raise():
    """The log holds two fixes an update over the history; updates repeated at one time with
    new fixes fill it, and the next raises (nothing is written past the log)."""
    driver = _Driver(_odin_filter())
    capacity = driver.ekf.params.history_capacity()
    for _ in range(capacity):
        driver.deliver("position", [0.1, -0.1], 0.05)
        driver.deliver("heading", [0.2], 0.05)
        driver.step(0.05, _thrust(0))
    assert driver.context.get_discrete_state(1).get_value()[LOG_SIZE] == 2 * capacity
    driver.deliver("position", [0.1, -0.1], 0.05)
    with pytest.raises(RuntimeError, match=rf"ExtendedKalmanFilter: measurement log overflow at "
                                           rf"t = 0.05 \(capacity {2 * capacity}:"):
        driver.step(0.05, _thrust(0))


@pytest.mark.parametrize("column, value", [(HISTORY_SIZE, 52.0), (HISTORY_SIZE, -1.0),
                                           (LOG_SIZE, 103.0), (LOG_SIZE, math.nan)])
def test_a_discrete_state_with_sizes_outside_its_groups_is_refused(column, value):
    driver = _Driver(_odin_filter())  # 51 history rows, 102 log rows
    driver.deliver("position", [0.1, -0.1], 0.0)
    driver.step(0.0, _thrust(0))
    bookkeeping = driver.context.get_discrete_state(1).get_value().copy()
    bookkeeping[column] = value
    driver.context.SetDiscreteState(1, bookkeeping)
    driver.deliver("position", [0.1, -0.1], PERIOD)
    with pytest.raises(RuntimeError, match=r"ExtendedKalmanFilter: discrete state at t = 0.01 "
                                           r"has history size .* expected at most 51 and 102"):
        driver.step(PERIOD, _thrust(1))


def test_a_discrete_state_with_a_log_row_of_no_channel_is_refused():
    driver = _Driver(_odin_filter())
    driver.deliver("position", [0.1, -0.1], 0.0)
    driver.step(0.0, _thrust(0))
    log = driver.context.get_discrete_state(3).get_value().copy()
    log[1] = 7.0  # the first row's channel
    driver.context.SetDiscreteState(3, log)
    with pytest.raises(RuntimeError, match=r"ExtendedKalmanFilter: discrete state at t = 0.01 "
                                           r"has log rows of channels \[7.0\], expected 0"):
        driver.step(PERIOD, _thrust(1))


def test_first_measurements_initialise_the_pose():
    params = ExtendedKalmanFilterConfig()
    driver = _Driver(ExtendedKalmanFilter(params=params))
    driver.deliver("position", [1.5, -2.5], 0.0)
    driver.deliver("heading", [7.0], 0.0)  # never wrapped
    driver.step(0.0, np.zeros(4))
    x, P = driver.estimate()
    np.testing.assert_array_equal(x[:3], [1.5, -2.5, 7.0])
    np.testing.assert_allclose(np.diag(P)[:3], [0.005 ** 2, 0.005 ** 2, 0.002 ** 2])
    np.testing.assert_array_equal(P[:3, 3:], 0.0)
    np.testing.assert_allclose(np.diag(P)[3:], params.initial_covariance_diagonal[3:])


# -- ports and outputs ---------------------------------------------------------------------------

def test_outputs_extrapolate_with_the_thrust_command_and_only_thrust_feeds_the_velocity():
    # The pose rows of f are the kinematics J(psi) nu: the pose estimate reads no thrust, so the
    # continuous blocks reading it at every stage do not pull the thrust's path.
    ekf = _odin_filter()
    outputs = ("world_velocity_estimate", "pose_estimate", "covariance_diagonal",
               "dropped_measurement_count")
    for output in outputs:
        for index in range(ekf.num_input_ports()):
            name = ekf.get_input_port(index).get_name()
            expected = name == "thrust_command" and output == outputs[0]
            assert ekf.HasDirectFeedthrough(index, ekf.GetOutputPort(output).get_index()) \
                == expected, (name, output)
    driver = _Driver(ekf)
    driver.deliver("position", [0.1, -0.1], 0.0)
    driver.deliver("heading", [0.2], 0.0)
    for k in range(3):
        driver.step(k * PERIOD, _thrust(k))
    x, P = driver.estimate()
    thrust = np.array([30.0, -20.0, 10.0, 5.0])
    driver.fix("thrust_command", thrust)
    driver.context.SetTime(0.02 + 0.004)
    extrapolated = x + 0.004 * NominalOdinModel(VehicleConfig()).derivatives(x, thrust)
    np.testing.assert_allclose(ekf.get_pose_estimate_output_port().Eval(driver.context),
                               extrapolated[:3], atol=1e-14)
    assert np.linalg.norm(extrapolated[:3] - x[:3]) > 1e-5
    np.testing.assert_array_equal(ekf.get_covariance_diagonal_output_port().Eval(driver.context),
                                  np.diag(P))


# -- (d) parameters ------------------------------------------------------------------------------

@pytest.mark.parametrize("field, value", [
    ("prediction_period", 0.0),
    ("prediction_period", -0.01),
    ("acceleration_noise_density", [0.1, -0.1, 0.1]),
    ("acceleration_noise_density", [0.1, 0.1]),
    ("pose_noise_density", [0.0, math.nan, 0.0]),
    ("position_noise_std", [0.01, 0.0]),
    ("position_noise_std", [-0.01, 0.01]),
    ("heading_noise_std", 0.0),
    ("heading_noise_std", -0.002),
    ("initial_covariance_diagonal", [1.0, 1.0, 1.0, 0.0, 0.25, 0.25]),
    ("initial_covariance_diagonal", [1.0, 1.0, -1.0, 0.25, 0.25, 0.25]),
    ("initial_estimate", [0.0] * 5),
    ("initialize_from_first_measurement", 1),
    ("history_length", 0.005),
    ("history_length", -1.0),
    # Outside the sane ranges (an overflow at the build, a build of minutes):
    ("heading_noise_std", 1e308),
    ("acceleration_noise_density", [1e308, 0.0, 0.0]),
    ("initial_covariance_diagonal", [1e308, 1.0, 1.0, 1.0, 1.0, 1.0]),
    ("initial_estimate", [1e308, 0.0, 0.0, 0.0, 0.0, 0.0]),
    ("history_length", 1e4),  # 1e6 rows at the 0.01 s period
])
def test_bad_parameters_are_rejected_naming_the_field(field, value):
    params = dataclasses.replace(ExtendedKalmanFilterConfig(), **{field: value})
    with pytest.raises(ValueError, match=f"ExtendedKalmanFilterConfig.{field}"):
        params.validate()
    with pytest.raises(ValueError, match=field):
        ExtendedKalmanFilter(params=params)


def test_parameters_load_from_yaml():
    params = yaml_load_typed(schema=ExtendedKalmanFilterConfig, data="""
prediction_period: 0.02
acceleration_noise_density: [0.3, 0.3, 1.0]
position_noise_std: [0.02, 0.02]
heading_noise_std: 0.001
initialize_from_first_measurement: false
history_length: 1.0
""")
    params.validate()
    assert params.prediction_period == 0.02
    assert params.acceleration_noise_density == [0.3, 0.3, 1.0]
    assert params.initialize_from_first_measurement is False
    assert params.history_capacity() == 51
    assert ExtendedKalmanFilterConfig().history_capacity() == 51


#: The EKF on a USBL-like position fix 0.5 s old on delivery.
_HALF_SECOND_FIX = ("observer_kind: ekf\n"
                    "pose_sensors: {position: {enabled: true, sample_period: 1.0, latency: 0.5}, "
                    "heading: {enabled: true, sample_period: 0.02}}\n")


def test_the_default_history_covers_the_sensors_latency():
    from auv_drake.simulation.scenario import load_scenario, load_scenario_text
    scenario = load_scenario_text(_HALF_SECOND_FIX)
    assert scenario.ekf.history_length is None
    # max(0.5 s, 0.5 s latency + 0.01 s prediction period + 0.1 s margin).
    assert scenario.ekf_config().history_length == pytest.approx(0.61)
    block = ExtendedKalmanFilter(scenario.vehicle, scenario.ekf_config())
    assert block.params.history_length == pytest.approx(0.61)
    assert block.params.history_capacity() == 62
    # A history given explicitly is kept, and refused when too short.
    with pytest.raises(ValueError, match=r"latency \(0.5 s\) must be below "
                                         r"scenario.ekf.history_length \(0.5 s\).*leave "
                                         r"ekf.history_length unset"):
        load_scenario_text(_HALF_SECOND_FIX + "ekf: {history_length: 0.5}\n")
    assert load_scenario_text(_HALF_SECOND_FIX + "ekf: {history_length: 2.0}\n"
                              ).ekf_config().history_length == 2.0
    # The shipped EKF scenarios' latencies (0.1 s, 0.01 s) keep the 0.5 s history.
    for name in ("acoustic_10hz", "tank_mocap"):
        assert load_scenario(f"diagrams/scenarios/{name}.yaml").ekf_config().history_length == 0.5
    # Without a latency known (a bare config), 0.5 s.
    assert ExtendedKalmanFilter(params=ExtendedKalmanFilterConfig()).params.history_length == 0.5
