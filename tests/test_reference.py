"""Tests of auv_drake.blocks.reference: the reference model against second-order theory and an
independent integrator, its matrices and feedthrough, the hedge block by hand, and config
validation."""

import math

import numpy as np
import pytest
import scipy.integrate
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Sine

from auv_drake.blocks.paths import DesiredPath, figure_eight
from auv_drake.model.vehicle import VehicleConfig
from auv_drake.blocks.hedge import HedgeAcceleration
from auv_drake.blocks.reference import (
    ReferenceModel,
    ReferenceModelConfig,
    ReferenceModelLinearSystem,
    make_reference_model_linear_system,
    reference_model_matrices,
)

INITIAL_POSE = np.array([0.05, 0.05, 0.01])  # the paper's initial pose (Sec. IV)
# Desired velocities and accelerations are deliberately nonsense: the model must ignore them.
CONSTANT_DESIRED = np.array([1.0, -2.0, 0.5, 7.0, -8.0, 9.0, 10.0, -11.0, 12.0])


def accurate_simulator(diagram, fixed_step=None):
    simulator = Simulator(diagram)
    if fixed_step is None:
        config = SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-13,
                                 max_step_size=0.01)
    else:
        config = SimulatorConfig(integration_scheme="runge_kutta3", max_step_size=fixed_step,
                                 use_error_control=False)
    ApplySimulatorConfig(config, simulator)
    return simulator


def reference_with_constant_inputs(config, desired, hedge=None):
    builder = DiagramBuilder()
    model = builder.AddSystem(ReferenceModelLinearSystem(config, initial_pose=INITIAL_POSE))
    source = builder.AddSystem(ConstantVectorSource(desired))
    builder.Connect(source.get_output_port(), model.get_desired_input_port())
    if hedge is not None:
        hedge_source = builder.AddSystem(ConstantVectorSource(hedge))
        builder.Connect(hedge_source.get_output_port(),
                        model.get_hedge_acceleration_input_port())
    return builder.Build(), model


def analytic_step_response(t, wn, xi, initial, final):
    """Underdamped second-order response from `initial` at rest to a constant `final`:
    position, velocity, acceleration."""
    sigma, wd = xi * wn, wn * math.sqrt(1 - xi**2)
    e0 = initial - final
    decay = math.exp(-sigma * t)
    position = final + e0 * decay * (math.cos(wd * t) + sigma / wd * math.sin(wd * t))
    velocity = -e0 * wn**2 / wd * decay * math.sin(wd * t)
    acceleration = wn**2 * (final - position) - 2 * xi * wn * velocity
    return position, velocity, acceleration


@pytest.mark.parametrize("wn, xi", [(3.0, 0.8), (1.5, 0.3)])
def test_step_response_matches_second_order_theory(wn, xi):
    config = ReferenceModelConfig(natural_frequency=wn, damping_ratio=xi)
    diagram, model = reference_with_constant_inputs(config, CONSTANT_DESIRED)
    simulator = accurate_simulator(diagram)
    context = simulator.get_context()
    model_context = model.GetMyContextFromRoot(context)
    port = model.get_reference_output_port()
    np.testing.assert_allclose(port.Eval(model_context)[:6], np.r_[INITIAL_POSE, np.zeros(3)])
    for t in [0.1, 0.4, 1.0, 2.5, 6.0]:
        simulator.AdvanceTo(t)
        position, velocity, acceleration = analytic_step_response(
            t, wn, xi, INITIAL_POSE, CONSTANT_DESIRED[:3])
        np.testing.assert_allclose(port.Eval(model_context),
                                   np.r_[position, velocity, acceleration], atol=1e-9)


def test_steady_state_equals_constant_desired_pose():
    diagram, model = reference_with_constant_inputs(ReferenceModelConfig(), CONSTANT_DESIRED)
    simulator = accurate_simulator(diagram)
    simulator.AdvanceTo(30.0)  # exp(-2.4 * 30) is far below the tolerance
    reference = model.get_reference_output_port().Eval(
        model.GetMyContextFromRoot(simulator.get_context()))
    np.testing.assert_allclose(reference, np.r_[CONSTANT_DESIRED[:3], np.zeros(6)], atol=1e-10)


@pytest.mark.parametrize("gain", [[1.0, 1.0, 1.0], [0.0, 0.0, 0.2], [2.0, 0.5, 0.0]])
def test_constant_hedge_shifts_steady_state_by_gain_hedge_over_wn_squared(gain):
    wn = 3.0
    hedge = np.array([0.3, -0.6, 0.9])
    config = ReferenceModelConfig(natural_frequency=wn, hedging_gain=gain)
    diagram, model = reference_with_constant_inputs(config, CONSTANT_DESIRED, hedge)
    simulator = accurate_simulator(diagram)
    simulator.AdvanceTo(30.0)
    reference = model.get_reference_output_port().Eval(
        model.GetMyContextFromRoot(simulator.get_context()))
    # 0 = wn^2 (eta_d - etaR) - gain hedge  =>  etaR = eta_d - gain hedge / wn^2
    expected = CONSTANT_DESIRED[:3] - np.array(gain) * hedge / wn**2
    np.testing.assert_allclose(reference[:3], expected, atol=1e-10)
    np.testing.assert_allclose(reference[3:], np.zeros(6), atol=1e-10)


@pytest.mark.parametrize("gain", [[1.0, 1.0, 1.0], [0.8, 0.4, 0.2]])
def test_hedge_left_out_of_the_feedforward_slows_the_state_only(gain):
    # hedge_feedforward false: the state obeys the hedged Eq. 37 (the same steady-state shift,
    # etaR = eta_d - gain h / wn^2), but the output's etaR_ddot is the unhedged
    # wn^2 (eta_d - etaR) - 2 xi wn etaR_dot, which at that steady state is gain * h (not 0).
    wn = 2.0
    hedge = np.array([0.3, -0.6, 0.9])
    config = ReferenceModelConfig(natural_frequency=wn, hedging_gain=gain,
                                  hedge_feedforward=False)
    diagram, model = reference_with_constant_inputs(config, CONSTANT_DESIRED, hedge)
    simulator = accurate_simulator(diagram)
    simulator.AdvanceTo(30.0)
    reference = model.get_reference_output_port().Eval(
        model.GetMyContextFromRoot(simulator.get_context()))
    np.testing.assert_allclose(reference[:3],
                               CONSTANT_DESIRED[:3] - np.array(gain) * hedge / wn**2, atol=1e-10)
    np.testing.assert_allclose(reference[3:6], np.zeros(3), atol=1e-10)
    np.testing.assert_allclose(reference[6:9], np.array(gain) * hedge, atol=1e-9)


def test_hedge_feedforward_flag_changes_only_the_output_acceleration_hedge_columns():
    hedged = reference_model_matrices(ReferenceModelConfig(hedging_gain=[0.8, 0.5, 0.2]))
    unhedged = reference_model_matrices(ReferenceModelConfig(hedging_gain=[0.8, 0.5, 0.2],
                                                             hedge_feedforward=False))
    for index in range(3):  # A, B, C: the state's dynamics keep the hedge
        np.testing.assert_array_equal(hedged[index], unhedged[index])
    np.testing.assert_array_equal(hedged[1][3:6, 9:12], -np.diag([0.8, 0.5, 0.2]))
    np.testing.assert_array_equal(hedged[3][6:9, 9:12], -np.diag([0.8, 0.5, 0.2]))
    np.testing.assert_array_equal(unhedged[3][6:9, 9:12], np.zeros((3, 3)))
    np.testing.assert_array_equal(hedged[3][:, :9], unhedged[3][:, :9])


HEDGE_AMPLITUDES = np.array([0.4, -0.3, 0.2])
HEDGE_FREQUENCIES = np.array([1.3, 0.7, 2.1])
HEDGE_PHASES = np.array([0.0, 0.5, 1.0])


def test_figure_eight_with_a_moving_hedge_matches_an_independent_integrator():
    # Eq. 37 with hedging, integrated by scipy from the same figure eight and a sine hedge.
    config = ReferenceModelConfig(natural_frequency=2.5, damping_ratio=0.7,
                                  hedging_gain=[1.0, 0.5, 0.2])
    builder = DiagramBuilder()
    path = builder.AddSystem(DesiredPath())
    model = builder.AddSystem(ReferenceModelLinearSystem(config, INITIAL_POSE))
    hedge = builder.AddSystem(Sine(amplitudes=HEDGE_AMPLITUDES, frequencies=HEDGE_FREQUENCIES,
                                   phases=HEDGE_PHASES))
    builder.Connect(path.get_desired_output_port(), model.get_desired_input_port())
    builder.Connect(hedge.get_output_port(0), model.get_hedge_acceleration_input_port())
    simulator = accurate_simulator(builder.Build())
    model_context = model.GetMyContextFromRoot(simulator.get_context())
    wn, xi, gain = 2.5, 0.7, np.array([1.0, 0.5, 0.2])

    def acceleration(t, state):
        hedge_value = HEDGE_AMPLITUDES * np.sin(HEDGE_FREQUENCIES * t + HEDGE_PHASES)
        return (wn**2 * (figure_eight(t)[:3] - state[:3]) - 2 * xi * wn * state[3:]
                - gain * hedge_value)

    times = np.linspace(0.5, 15.0, 30)
    expected = scipy.integrate.solve_ivp(
        lambda t, state: np.r_[state[3:], acceleration(t, state)], (0.0, 15.0),
        np.r_[INITIAL_POSE, np.zeros(3)], method="DOP853", t_eval=times, rtol=1e-12, atol=1e-12)
    largest_motion = 0.0
    for t, state in zip(times, expected.y.T):
        simulator.AdvanceTo(t)
        reference = model.get_reference_output_port().Eval(model_context)
        np.testing.assert_allclose(reference, np.r_[state, acceleration(t, state)], atol=1e-8)
        largest_motion = max(largest_motion, np.max(np.abs(reference[:3] - INITIAL_POSE)))
    assert largest_motion > 1.0  # the comparison was made on a moving reference


def test_ports_and_initial_state():
    system = make_reference_model_linear_system(ReferenceModelConfig(), INITIAL_POSE)
    assert isinstance(system, ReferenceModelLinearSystem)
    assert system.GetInputPort("desired").size() == 9
    assert system.GetInputPort("hedge_acceleration").size() == 3
    assert system.GetOutputPort("reference").size() == 9
    assert system.num_continuous_states() == 6
    context = system.CreateDefaultContext()
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector(),
                                  np.r_[INITIAL_POSE, np.zeros(3)])
    system.set_initial_pose(context, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector(),
                                  [1.0, 2.0, 3.0, 0.0, 0.0, 0.0])


def test_feedthrough_as_documented():
    system = ReferenceModelLinearSystem()
    desired = system.get_desired_input_port().get_index()
    hedge = system.get_hedge_acceleration_input_port().get_index()
    reference = system.get_reference_output_port().get_index()
    assert system.HasDirectFeedthrough(desired, reference)
    assert system.HasDirectFeedthrough(hedge, reference)
    # Only etaR_ddot moves with the inputs; etaR and etaR_dot are the state.
    context = system.CreateDefaultContext()
    system.set_initial_pose(context, [0.3, -0.2, 0.1])
    system.get_desired_input_port().FixValue(context, np.zeros(9))
    before = system.get_reference_output_port().Eval(context).copy()
    system.get_desired_input_port().FixValue(context, np.arange(9.0))
    system.get_hedge_acceleration_input_port().FixValue(context, [1.0, 2.0, 3.0])
    after = system.get_reference_output_port().Eval(context)
    np.testing.assert_array_equal(after[:6], before[:6])
    assert np.all(after[6:] != before[6:])


def test_derivatives_and_matrices_by_hand():
    # wn = 3, xi = 0.8: stiffness 9, damping 4.8; gains per axis.
    gain = np.array([1.0, 0.5, 0.2])
    model = ReferenceModelLinearSystem(ReferenceModelConfig(hedging_gain=gain.tolist()))
    context = model.CreateDefaultContext()
    state = np.array([0.1, 0.2, 0.3, -0.4, 0.5, -0.6])
    desired = np.array([1.0, 2.0, 3.0, 9.0, 9.0, 9.0, 9.0, 9.0, 9.0])
    hedge = np.array([0.7, -0.8, 0.9])
    context.SetContinuousState(state)
    model.get_desired_input_port().FixValue(context, desired)
    model.get_hedge_acceleration_input_port().FixValue(context, hedge)
    acceleration = 9.0 * (desired[:3] - state[:3]) - 4.8 * state[3:] - gain * hedge
    np.testing.assert_allclose(
        model.EvalTimeDerivatives(context).CopyToVector(), np.r_[state[3:], acceleration],
        rtol=1e-15)

    # The Jacobian of the output [etaR, etaR_dot, etaR_ddot] with respect to the state and to
    # the 12 inputs (desired (9: only eta_d read), hedge (3)): C and D of the LinearSystem.
    linear = model.linear_system
    expected_C = np.zeros((9, 6))
    expected_C[:6, :6] = np.eye(6)
    expected_C[6:, 0:3] = -9.0 * np.eye(3)
    expected_C[6:, 3:6] = -4.8 * np.eye(3)
    expected_D = np.zeros((9, 12))
    expected_D[6:, 0:3] = 9.0 * np.eye(3)
    expected_D[6:, 9:12] = -np.diag(gain)
    np.testing.assert_allclose(linear.C(), expected_C, atol=1e-15)
    np.testing.assert_allclose(linear.D(), expected_D, atol=1e-15)
    np.testing.assert_allclose(linear.A(), np.r_[np.c_[np.zeros((3, 3)), np.eye(3)],
                                                 expected_C[6:]], atol=1e-15)
    np.testing.assert_allclose(linear.B(), np.r_[np.zeros((3, 12)), expected_D[6:]], atol=1e-15)
    output = model.get_reference_output_port().Eval(context)
    np.testing.assert_allclose(output, np.r_[state, acceleration], rtol=1e-15)


@pytest.mark.parametrize("hedge_feedforward", [True, False])
def test_n_vehicle_reference_model_equals_one_linear_system_per_vehicle(hedge_feedforward):
    config = ReferenceModelConfig(hedging_gain=[1.0, 0.5, 0.2],
                                  hedge_feedforward=hedge_feedforward)
    generator = np.random.default_rng(11)
    N = 3
    poses = generator.uniform(-2, 2, (N, 3))
    states = generator.uniform(-1, 1, (N, 6))
    desired = generator.uniform(-3, 3, (N, 9))
    hedge = generator.uniform(-1, 1, (N, 3))
    model = ReferenceModel(config, poses)
    assert isinstance(model, ReferenceModel) and model.batch_size == N
    np.testing.assert_array_equal(model.CreateDefaultContext().get_continuous_state_vector()
                                  .CopyToVector().reshape(N, 6), np.c_[poses, np.zeros((N, 3))])
    context = model.CreateDefaultContext()
    context.SetContinuousState(states.ravel())
    model.GetInputPort("desired").FixValue(context, desired.ravel())
    model.GetInputPort("hedge_acceleration").FixValue(context, hedge.ravel())
    model.GetInputPort("active").FixValue(context, [1.0, 0.0, 1.0])
    derivatives = model.EvalTimeDerivatives(context).CopyToVector().reshape(N, 6)
    reference = model.GetOutputPort("reference").Eval(context).reshape(N, 9)
    single = make_reference_model_linear_system(config, poses[0])
    for i in range(N):
        one = single.CreateDefaultContext()
        single.set_initial_pose(one, poses[i])
        single.GetMutableSubsystemContext(single.linear_system, one).SetContinuousState(
            states[i])
        single.get_desired_input_port().FixValue(one, desired[i])
        single.get_hedge_acceleration_input_port().FixValue(one, hedge[i])
        expected = single.EvalTimeDerivatives(one).CopyToVector()
        np.testing.assert_allclose(derivatives[i], expected if i != 1 else np.zeros(6),
                                   rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(reference[i], single.get_reference_output_port().Eval(one),
                                   rtol=1e-12, atol=1e-14)


def test_unconnected_hedge_reads_as_zero():
    model = ReferenceModelLinearSystem()
    context = model.CreateDefaultContext()
    model.get_desired_input_port().FixValue(context, CONSTANT_DESIRED)
    unhedged = model.get_reference_output_port().Eval(context).copy()
    model.get_hedge_acceleration_input_port().FixValue(context, np.zeros(3))
    np.testing.assert_array_equal(model.get_reference_output_port().Eval(context), unhedged)


@pytest.mark.parametrize("vehicle", [
    VehicleConfig(),
    VehicleConfig(mass=100.0, yaw_inertia=8.0, added_mass_surge=20.0, added_mass_sway=40.0,
                   added_inertia_yaw=2.0),
])
@pytest.mark.parametrize("psi", [0.0, math.pi / 2, math.pi, -math.pi / 4, 1.0])
def test_hedge_acceleration_by_hand(vehicle, psi):
    hedge = HedgeAcceleration(vehicle)
    context = hedge.CreateDefaultContext()
    force = np.array([30.0, -12.0, 2.5])  # body X (N), Y (N), N (N m)
    hedge.get_pose_input_port().FixValue(context, [5.0, -3.0, psi])
    hedge.get_unallocated_force_input_port().FixValue(context, force)
    # Body accelerations: force over (rigid-body + added) mass / inertia, axis by axis.
    a_surge = force[0] / (vehicle.mass + vehicle.added_mass_surge)
    a_sway = force[1] / (vehicle.mass + vehicle.added_mass_sway)
    a_yaw = force[2] / (vehicle.yaw_inertia + vehicle.added_inertia_yaw)
    # Rotated into the world frame by psi.
    expected = [a_surge * math.cos(psi) - a_sway * math.sin(psi),
                a_surge * math.sin(psi) + a_sway * math.cos(psi),
                a_yaw]
    np.testing.assert_allclose(hedge.get_hedge_acceleration_output_port().Eval(context),
                               expected, rtol=1e-14, atol=1e-15)


def test_n_vehicle_hedge_equals_one_hedge_per_vehicle():
    generator = np.random.default_rng(7)
    N = 3
    poses = generator.uniform(-3, 3, (N, 3))
    forces = generator.uniform(-50, 50, (N, 3))
    vehicle = VehicleConfig()
    single = HedgeAcceleration(vehicle)
    hedge = HedgeAcceleration(vehicle, batch_size=N)
    context = hedge.CreateDefaultContext()
    hedge.GetInputPort("pose").FixValue(context, poses.ravel())
    hedge.GetInputPort("unallocated_force").FixValue(context, forces.ravel())
    rows = hedge.get_hedge_acceleration_output_port().Eval(context).reshape(N, 3)
    for i in range(N):
        one = single.CreateDefaultContext()
        single.get_pose_input_port().FixValue(one, poses[i])
        single.get_unallocated_force_input_port().FixValue(one, forces[i])
        np.testing.assert_allclose(rows[i], single.get_hedge_acceleration_output_port().Eval(
            one), rtol=1e-12, atol=1e-13)


def test_hedge_acceleration_ports_feedthrough_and_conversion():
    hedge = HedgeAcceleration(VehicleConfig())
    assert hedge.GetInputPort("pose").size() == 3
    assert hedge.GetInputPort("unallocated_force").size() == 3
    output = hedge.GetOutputPort("hedge_acceleration")
    assert output is hedge.get_hedge_acceleration_output_port()
    assert hedge.HasDirectFeedthrough(hedge.get_pose_input_port().get_index(), output.get_index())
    assert hedge.HasDirectFeedthrough(hedge.get_unallocated_force_input_port().get_index(),
                                      output.get_index())
    hedge_ad = hedge.ToAutoDiffXd()
    context = hedge_ad.CreateDefaultContext()
    psi = AutoDiffXd(0.4, [1.0])
    hedge_ad.get_pose_input_port().FixValue(context, [AutoDiffXd(0.0), AutoDiffXd(0.0), psi])
    hedge_ad.get_unallocated_force_input_port().FixValue(
        context, [AutoDiffXd(181.8), AutoDiffXd(0.0), AutoDiffXd(0.0)])
    acceleration = hedge_ad.get_hedge_acceleration_output_port().Eval(context)
    # Unit surge acceleration rotated by psi; d/dpsi [cos, sin] = [-sin, cos].
    np.testing.assert_allclose([acceleration[0].derivatives()[0], acceleration[1].derivatives()[0]],
                               [-math.sin(0.4), math.cos(0.4)], rtol=1e-12)
    hedge.ToSymbolic()


def test_config_loads_from_yaml():
    config = yaml_load_typed(schema=ReferenceModelConfig,
                             data="{natural_frequency: 2.0, hedging_gain: [0.0, 0.0, 0.2]}")
    assert config == ReferenceModelConfig(natural_frequency=2.0, damping_ratio=0.8,
                                          hedging_gain=[0.0, 0.0, 0.2])
    config.validate()


@pytest.mark.parametrize("config, message", [
    (ReferenceModelConfig(natural_frequency=0.0), "ReferenceModelConfig.natural_frequency"),
    (ReferenceModelConfig(natural_frequency=-3.0), "ReferenceModelConfig.natural_frequency"),
    (ReferenceModelConfig(damping_ratio=0.0), "ReferenceModelConfig.damping_ratio"),
    (ReferenceModelConfig(damping_ratio=math.nan), "ReferenceModelConfig.damping_ratio"),
    (ReferenceModelConfig(hedging_gain=[1.0, -0.1, 1.0]),
     r"ReferenceModelConfig.hedging_gain\[1\] must be >= 0"),
    (ReferenceModelConfig(hedging_gain=[1.0, 1.0]),
     "ReferenceModelConfig.hedging_gain must have 3 elements"),
    (ReferenceModelConfig(hedge_feedforward=1), "ReferenceModelConfig.hedge_feedforward"),
])
def test_bad_config_names_the_field(config, message):
    with pytest.raises(ValueError, match=message):
        config.validate()
    with pytest.raises(ValueError, match=message):
        make_reference_model_linear_system(config)


def test_bad_initial_pose_is_rejected():
    with pytest.raises(ValueError, match="initial_pose must be 3 finite numbers"):
        ReferenceModelLinearSystem(ReferenceModelConfig(), initial_pose=[0.0, 0.0])
    with pytest.raises(ValueError, match="initial_pose must be 3 finite numbers"):
        ReferenceModelLinearSystem(ReferenceModelConfig(), initial_pose=[0.0, 0.0, math.inf])
