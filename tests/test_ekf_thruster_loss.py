"""Tests of the EKF's thruster-loss states (``ExtendedKalmanFilterConfig.estimate_thruster_loss``):
the paper's fault model tau = B (I - K) u (Eq. 1-5) inside the filter's prediction."""

import dataclasses

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    LogVectorOutput,
    MatrixGain,
    Sine,
)

from auv_drake.blocks.ekf import ExtendedKalmanFilter, ExtendedKalmanFilterConfig
from auv_drake.model.ekf_model import NominalOdinModel, history_row_layout
from auv_drake.blocks.plant import OdinPlant
from auv_drake.model.vehicle import VehicleConfig, plant_state_derivatives
from auv_drake.simulation.diagram import build_closed_loop
from tests.test_ekf import _TestPoseChannels
from tests.test_ekf_augmented import _sensed_scenario

#: x = [eta (3), nu (3), V_c (2), b (3), k (4)].
LOSS = slice(11, 15)


def test_state_size_noise_and_prior_of_the_loss_states():
    params = ExtendedKalmanFilterConfig(estimate_current=True, estimate_disturbance=True,
                                        estimate_thruster_loss=True,
                                        thruster_loss_noise_density=0.07,
                                        thruster_loss_initial_std=0.03)
    assert params.state_size() == 15
    assert ExtendedKalmanFilterConfig(estimate_thruster_loss=True).state_size() == 10
    np.testing.assert_allclose(np.diag(params.process_noise_density_matrix())[LOSS],
                               [0.07 ** 2] * 4)
    np.testing.assert_allclose(np.diag(params.initial_covariance())[LOSS], [0.03 ** 2] * 4)
    model = NominalOdinModel(VehicleConfig(), True, True, estimate_thruster_loss=True)
    assert model.state_size == 15 and model.loss == LOSS
    assert NominalOdinModel(VehicleConfig()).loss is None


def test_loss_model_is_the_plant_with_the_delivered_thrust():
    """f is the plant driven by (1 - k) * thrust (with the current and the bias), F against
    AutoDiffXd of the plant over the state, the current and the losses."""
    vehicle = VehicleConfig()
    model = NominalOdinModel(vehicle, estimate_current=True, estimate_disturbance=True,
                             estimate_thruster_loss=True)
    thrust = np.array([12.0, -7.0, 3.0, 9.0])
    state6 = np.array([1.0, -2.0, 0.7, 0.4, -0.15, 0.3])
    current, bias, loss = np.array([0.3, -0.4]), np.array([0.05, -0.02, 0.4]), \
        np.array([0.5, 0.0, 0.2, 1.0])
    state = np.concatenate([state6, current, bias, loss])
    plant = plant_state_derivatives(vehicle, state6, (1.0 - loss) * thrust, [*current, 0.0])
    f = model.derivatives(state, thrust)
    np.testing.assert_allclose(f[:3], plant[:3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(f[3:6], plant[3:] + bias, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(f[6:], np.zeros(9))
    np.testing.assert_allclose(model.delivered_thrust(state, thrust), [6.0, -7.0, 2.4, 0.0])
    variables = InitializeAutoDiff(np.concatenate([state6, current, loss])).reshape(-1)
    plant_autodiff = plant_state_derivatives(
        vehicle, variables[:6], (1.0 - variables[8:12]) * thrust,
        np.array([variables[6], variables[7], 0.0 * variables[0]]))
    gradient = ExtractGradient(plant_autodiff)
    expected = np.zeros((15, 15))
    expected[:6, :8] = gradient[:, :8]
    expected[:6, LOSS] = gradient[:, 8:12]
    expected[3:6, 8:11] = np.eye(3)
    np.testing.assert_allclose(model.jacobian(state, thrust), expected, rtol=0, atol=1e-7)
    assert np.abs(expected[3:6, LOSS]).max() > 0.01  # the loss columns are not zeros
    # The loss states leave the non-thrust forces alone (the disturbance force is the current's
    # and the bias's share only).
    without = NominalOdinModel(vehicle, estimate_current=True, estimate_disturbance=True)
    np.testing.assert_array_equal(model.model_force(state), without.model_force(state[:11]))
    np.testing.assert_array_equal(model.disturbance_force(state),
                                  without.disturbance_force(state[:11]))


@pytest.mark.parametrize("field, value", [
    ("estimate_thruster_loss", "yes"),
    ("thruster_loss_noise_density", -0.1),
    ("thruster_loss_noise_density", float("nan")),
    ("thruster_loss_initial_std", 0.0),
    ("thruster_loss_initial_std", 2.0),
])
def test_bad_loss_parameters_are_rejected_naming_the_field(field, value):
    params = dataclasses.replace(ExtendedKalmanFilterConfig(), **{field: value})
    with pytest.raises(ValueError, match=f"ExtendedKalmanFilterConfig.{field}"):
        params.validate()


@pytest.mark.slow
def test_identifies_which_thruster_lost_half_its_thrust_on_the_plant():
    """The plant with thruster 2 at half thrust, sinusoidal commands (every thruster excited at
    its own frequency), position 10 Hz / 2 cm / 0.1 s late, heading 50 Hz / 2 mrad / 20 ms: the
    loss estimate of thruster 2 goes to 0.5 and the others stay near 0, always within [0, 1]."""
    true_loss = np.array([0.0, 0.5, 0.0, 0.0])
    builder = DiagramBuilder()
    plant = builder.AddSystem(OdinPlant())
    sine = builder.AddSystem(Sine(amplitudes=np.array([25.0, 20.0, 25.0, 20.0]),
                                  frequencies=np.array([0.7, 1.1, 0.5, 0.9]),
                                  phases=np.array([0.0, 1.0, 2.0, 3.0])))
    offset = builder.AddSystem(ConstantVectorSource(np.array([5.0, -5.0, 5.0, 5.0])))
    command = builder.AddSystem(Adder(2, 4))
    delivered = builder.AddSystem(MatrixGain(np.diag(1.0 - true_loss)))
    builder.Connect(sine.get_output_port(0), command.get_input_port(0))
    builder.Connect(offset.get_output_port(), command.get_input_port(1))
    builder.Connect(command.get_output_port(), delivered.get_input_port())
    builder.Connect(delivered.get_output_port(), plant.get_thrust_input_port())
    sensors = builder.AddSystem(_TestPoseChannels(0.1, 0.02, 0.02, 0.002, seed=5))
    params = ExtendedKalmanFilterConfig(
        acceleration_noise_density=[0.01, 0.01, 0.01], position_noise_std=[0.02, 0.02],
        heading_noise_std=0.002, estimate_thruster_loss=True, thruster_loss_noise_density=0.05)
    ekf = builder.AddSystem(ExtendedKalmanFilter(params=params))
    builder.Connect(command.get_output_port(), ekf.get_thrust_command_input_port())
    builder.Connect(plant.get_pose_output_port(), sensors.pose_input_port)
    for name in ("position_measurement", "position_time", "position_count",
                 "heading_measurement", "heading_time", "heading_count"):
        builder.Connect(sensors.GetOutputPort(name), ekf.GetInputPort(name))
    logger = LogVectorOutput(ekf.GetOutputPort("effectiveness_estimate"), builder, 0.01)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    simulator.AdvanceTo(30.0)
    log = logger.FindLog(simulator.get_context())
    estimate = log.data()
    assert estimate.min() >= 0.0 and estimate.max() <= 1.0
    late = log.sample_times() >= 20.0
    mean_late = estimate[:, late].mean(axis=1)
    assert abs(mean_late[1] - 0.5) < 0.1, mean_late
    assert np.all(mean_late[[0, 2, 3]] < 0.1), mean_late
    # The projection onto [0, 1] acted: a healthy thruster's unprojected estimate wanders below 0.
    assert np.any(estimate[[0, 2, 3]] == 0.0)


def test_the_closed_loop_logs_the_filter_loss_estimate():
    """The EKF's loss estimate is logged as effectiveness_estimate, or beside the effectiveness
    estimator's as observer_effectiveness_estimate; without the loss states it is not."""
    for loss, estimator, expected in ((True, False, {"effectiveness_estimate"}),
                                      (True, True, {"effectiveness_estimate",
                                                    "observer_effectiveness_estimate"}),
                                      (False, False, set())):
        scenario = _sensed_scenario(**{"ekf.estimate_thruster_loss": loss,
                                       "effectiveness_estimator.enabled": estimator,
                                       "effectiveness_estimator.velocity_source": "observer",
                                       "effectiveness_estimator.start_time": 0.2})
        scenario.validate()
        loop = build_closed_loop(scenario)
        logged = {"effectiveness_estimate", "observer_effectiveness_estimate"} & set(loop.loggers)
        assert logged == expected, (loss, estimator, logged)


def test_a_fault_aware_allocation_reads_the_filter_loss_estimate():
    """Without the effectiveness estimator, allocation_kind fault_aware is fed the EKF's loss
    states; without either it is refused, naming both ways."""
    scenario = _sensed_scenario(**{"ekf.estimate_thruster_loss": True,
                                   "allocation_kind": "fault_aware"})
    scenario.validate()
    loop = build_closed_loop(scenario)
    allocation = loop.diagram.GetSubsystemByName("allocation")
    observer = loop.diagram.GetSubsystemByName("observer")
    assert type(allocation).__name__ == "FaultAwareAllocation"
    context = loop.diagram.CreateDefaultContext()
    observer_context = observer.GetMyMutableContextFromRoot(context)
    x, P = observer.estimate(observer_context)
    x[LOSS] = [0.0, 0.9, 0.0, 0.0]
    observer_context.SetDiscreteState(0, np.concatenate([x, P.reshape(-1)]))
    np.testing.assert_allclose(
        allocation.GetInputPort("effectiveness_estimate").Eval(
            allocation.GetMyContextFromRoot(context)), [0.0, 0.9, 0.0, 0.0])
    refused = _sensed_scenario(**{"ekf.estimate_thruster_loss": False,
                                  "allocation_kind": "fault_aware"})
    with pytest.raises(ValueError, match="ekf.estimate_thruster_loss true"):
        refused.validate()



def test_the_estimator_and_the_filter_loss_states_are_not_both_told_to_the_filter():
    scenario = _sensed_scenario(**{"effectiveness_estimator.enabled": True,
                                   "effectiveness_estimator.velocity_source": "observer",
                                   "effectiveness_estimator.start_time": 0.2,
                                   "observer_uses_estimated_effectiveness": True})
    with pytest.raises(ValueError, match="choose one"):
        scenario.validate()
    scenario.ekf.estimate_thruster_loss = False
    scenario.validate()


def test_projection_clips_the_losses_and_caps_their_variance_keeping_p_psd():
    model = NominalOdinModel(VehicleConfig(), estimate_thruster_loss=True)
    rng = np.random.default_rng(3)
    root = rng.standard_normal((10, 10))
    P = 0.02 * root @ root.T  # variances about 0.2
    P[6, 6] += 9.0  # a loss's variance above 9: capped to 1
    x = np.concatenate([np.zeros(6), [-0.2, 0.4, 1.3, 1.0]])
    x_projected, P_projected = model.project(x, P)
    np.testing.assert_array_equal(x_projected[6:], [0.0, 0.4, 1.0, 1.0])
    np.testing.assert_array_equal(x, np.concatenate([np.zeros(6), [-0.2, 0.4, 1.3, 1.0]]))
    assert np.all(np.diag(P_projected)[6:] <= 1.0 + 1e-12)
    np.testing.assert_allclose(P_projected[6, 6], 1.0)
    assert np.linalg.eigvalsh(P_projected).min() > -1e-12
    # The rows and columns of the losses under the cap, and the rest of P, are left as they were.
    assert np.all(np.diag(P)[7:] < 1.0)
    np.testing.assert_array_equal(P_projected[7:, 7:], P[7:, 7:])
    np.testing.assert_array_equal(P_projected[:6, :6], P[:6, :6])
    np.testing.assert_allclose(P_projected[6, :6], P[6, :6] / np.sqrt(P[6, 6]))
    # Without the loss states: unchanged.
    plain = NominalOdinModel(VehicleConfig())
    same_x, same_P = plain.project(x[:6], P[:6, :6])
    np.testing.assert_array_equal(same_x, x[:6])
    np.testing.assert_array_equal(same_P, P[:6, :6])


def test_every_stored_prior_is_projected_and_outputs_read_their_slices():
    """The acoustic preset's filter over 2 s: every history row's losses (the priors a delayed
    fix re-filters from) stay in [0, 1], and the bias and loss outputs read their own slices."""
    scenario = _sensed_scenario()
    scenario.duration = 2.0
    loop = build_closed_loop(scenario)
    observer = loop.diagram.GetSubsystemByName("observer")
    n = observer.params.state_size()
    assert n == 15
    _, x_columns, _, _ = history_row_layout(n)
    simulator = Simulator(loop.diagram)
    simulator.Initialize()
    checked = 0
    for k in range(1, 41):
        simulator.AdvanceTo(0.05 * k)
        context = observer.GetMyContextFromRoot(simulator.get_context())
        size = int(context.get_discrete_state(1).get_value()[6])
        history = np.array(context.get_discrete_state(2).get_value()).reshape(
            observer.params.history_capacity(), -1)[:size]
        losses = history[:, x_columns][:, LOSS]
        assert losses.min() >= 0.0 and losses.max() <= 1.0, (0.05 * k, losses.min())
        checked += len(losses)
    assert checked > 500
    x, _ = observer.estimate(context)
    np.testing.assert_array_equal(observer.GetOutputPort("disturbance_estimate").Eval(context),
                                  x[8:11])
    np.testing.assert_array_equal(observer.GetOutputPort("effectiveness_estimate").Eval(context),
                                  x[LOSS])
    np.testing.assert_array_equal(observer.GetOutputPort("current_estimate").Eval(context),
                                  x[6:8])


def test_a_replacement_observer_without_the_loss_port_is_named_and_a_bad_kind_first():
    """With a fault_aware allocation on the EKF's losses, a replacement observer must have
    effectiveness_estimate; a misspelt observer_kind is named before the allocation check."""
    scenario = _sensed_scenario(**{"allocation_kind": "fault_aware"})
    plain = dataclasses.replace(scenario.ekf, estimate_thruster_loss=False)
    with pytest.raises(ValueError, match="without the output port 'effectiveness_estimate'"):
        build_closed_loop(scenario, block_replacements={
            "observer": lambda default: ExtendedKalmanFilter(params=plain)})
    misspelt = _sensed_scenario(**{"allocation_kind": "fault_aware", "observer_kind": "EKF"})
    with pytest.raises(ValueError, match="scenario.observer_kind must be one of"):
        misspelt.validate()


def test_the_history_bound_counts_the_wider_rows_of_the_augmented_filter():
    """300 s of history at 0.01 s: 30,000 rows, within the bound for the 6-state filter's
    47-float rows, refused for the 15-state filter's 245-float rows (naming the fields)."""
    ExtendedKalmanFilterConfig(history_length=300.0).validate()
    wide = ExtendedKalmanFilterConfig(history_length=300.0, estimate_current=True,
                                      estimate_disturbance=True, estimate_thruster_loss=True)
    with pytest.raises(ValueError, match=r"history_length / prediction_period .*245 floats"):
        wide.validate()
    dataclasses.replace(wide, history_length=150.0).validate()
