"""Tests of AdaptiveRnnController: ports, feedthrough, the control law by hand, the sampling."""

import dataclasses

import numpy as np
import pytest

from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain
from reference_network import apply_update, forward, update_rates

from auv_drake.blocks.controller import AdaptiveRnnController, AdaptiveRnnControllerConfig
from auv_drake.model.network import initial_weights, weights_to_vector
from auv_drake.blocks.plant import OdinPlant
from auv_drake.model.vehicle import VehicleConfig
import conftest

VEHICLE = VehicleConfig()
# diag(m + Xa, m + Ya, Iz + Na) written out from the VehicleConfig defaults.
M_BY_HAND = np.diag([123.8 + 58.0, 123.8 + 58.0, 5.72 + 0.0])


def J_by_hand(psi):
    return np.array([[np.cos(psi), -np.sin(psi), 0.0],
                     [np.sin(psi), np.cos(psi), 0.0],
                     [0.0, 0.0, 1.0]])


def fix_inputs(controller, context, pose, velocity_estimate, reference):
    conftest.fix_inputs(controller, context, {
        "measured_pose": np.asarray(pose, float),
        "world_velocity_estimate": np.asarray(velocity_estimate, float),
        "reference": np.asarray(reference, float)})


def frozen_params(**overrides):
    """No adaptation: every learning rate zero."""
    fields = dict(lambda_W=0.0, lambda_alpha=0.0, lambda_beta=0.0, lambda_gamma=0.0,
                  lambda_Psi=[0.0, 0.0, 0.0])
    fields.update(overrides)
    return AdaptiveRnnControllerConfig(**fields)


def initialized_outputs(controller, context):
    simulator = Simulator(controller, context)
    simulator.Initialize()
    return tuple(conftest.output_values(controller, context, (
        "generalized_force", "unknown_dynamics_estimate", "sliding_variable")).values())


def test_ports():
    controller = AdaptiveRnnController(VEHICLE, AdaptiveRnnControllerConfig())
    inputs = {"measured_pose": 3, "world_velocity_estimate": 3, "reference": 9}
    outputs = {"generalized_force": 3, "unknown_dynamics_estimate": 3, "sliding_variable": 3}
    assert controller.num_input_ports() == len(inputs)
    assert controller.num_output_ports() == len(outputs)
    for name, size in inputs.items():
        assert controller.GetInputPort(name).size() == size
        assert getattr(controller, f"get_{name}_input_port")().get_name() == name
    for name, size in outputs.items():
        assert controller.GetOutputPort(name).size() == size
        assert getattr(controller, f"get_{name}_output_port")().get_name() == name


def test_no_direct_feedthrough():
    controller = AdaptiveRnnController(VEHICLE, AdaptiveRnnControllerConfig())
    assert not controller.HasAnyDirectFeedthrough()
    for i in range(controller.num_input_ports()):
        for o in range(controller.num_output_ports()):
            assert not controller.HasDirectFeedthrough(i, o), (
                controller.get_input_port(i).get_name(), controller.get_output_port(o).get_name())


def test_default_weights_are_seeded():
    params = AdaptiveRnnControllerConfig(seed=7)
    a = AdaptiveRnnController(VEHICLE, params)
    b = AdaptiveRnnController(VEHICLE, params)
    c = AdaptiveRnnController(VEHICLE, dataclasses.replace(params, seed=8))
    wa = weights_to_vector(a.get_weights(a.CreateDefaultContext()))
    wb = weights_to_vector(b.get_weights(b.CreateDefaultContext()))
    wc = weights_to_vector(c.get_weights(c.CreateDefaultContext()))
    np.testing.assert_array_equal(wa, wb)
    assert not np.array_equal(wa, wc)
    np.testing.assert_array_equal(wa, weights_to_vector(initial_weights(7, 0.0, 0.5)))
    # SetDefaultContext restores them after a change.
    context = a.CreateDefaultContext()
    a.set_weights(context, initial_weights(99))
    a.SetDefaultContext(context)
    np.testing.assert_array_equal(weights_to_vector(a.get_weights(context)), wa)


def test_model_inverse_with_zero_error_and_frozen_estimate():
    """etaR = eta, etaR_dot = eta_dot_hat, W = 0: tau = M J^-1 (etaR_ddot - Psi_hat)."""
    controller = AdaptiveRnnController(VEHICLE, frozen_params())
    context = controller.CreateDefaultContext()
    weights = initial_weights(3)
    weights.W[:] = 0.0
    weights.Psi_hat[:] = [0.4, -0.7, 0.25]
    controller.set_weights(context, weights)
    pose = [1.0, -2.0, 0.8]
    velocity = [0.3, -0.1, 0.05]
    eta_R_ddot = [0.2, 0.5, -0.3]
    fix_inputs(controller, context, pose, velocity, np.concatenate([pose, velocity, eta_R_ddot]))
    tau, F_hat, s = initialized_outputs(controller, context)
    expected = M_BY_HAND @ np.linalg.solve(J_by_hand(0.8), np.array(eta_R_ddot) - weights.Psi_hat)
    np.testing.assert_allclose(tau, expected, rtol=1e-12)
    np.testing.assert_allclose(F_hat, weights.Psi_hat, rtol=1e-15)
    np.testing.assert_array_equal(s, np.zeros(3))


def test_model_inverse_with_network_estimate():
    """Zero error, full network (Q(N-1) = f(N-1) = 0 at the first sample), F_hat by hand."""
    controller = AdaptiveRnnController(VEHICLE, frozen_params(seed=5))
    context = controller.CreateDefaultContext()
    weights = controller.get_weights(context)
    pose = [0.5, 0.1, -1.2]
    velocity = [-0.2, 0.4, 0.1]
    eta_R_ddot = [0.0, 0.1, 0.2]
    fix_inputs(controller, context, pose, velocity, np.concatenate([pose, velocity, eta_R_ddot]))
    tau, F_hat, _ = initialized_outputs(controller, context)
    x = np.array([-1.2, -0.2, 0.4, 0.1])
    Q = 1.0 / (1.0 + np.exp(-(weights.alpha @ x)))
    F_hat_by_hand = weights.W @ Q + 0.0  # Psi_hat starts at zero
    np.testing.assert_allclose(F_hat, F_hat_by_hand, rtol=1e-13)
    expected = M_BY_HAND @ J_by_hand(-1.2).T @ (np.array(eta_R_ddot) - F_hat_by_hand)
    np.testing.assert_allclose(tau, expected, rtol=1e-12)


def test_full_formula_with_error():
    """Nonzero e, e_dot_hat and integral; distinct Lambda per axis to catch index mix-ups."""
    Lam = np.array([2.0, 3.0, 4.0])
    k = 7.0
    controller = AdaptiveRnnController(VEHICLE, frozen_params(Lambda=list(Lam), k=k))
    context = controller.CreateDefaultContext()
    weights = initial_weights(3)
    weights.W[:] = 0.0
    weights.Psi_hat[:] = [0.1, 0.2, -0.3]
    controller.set_weights(context, weights)
    integral = np.array([0.05, -0.02, 0.01])
    context.SetDiscreteState(controller.error_integral_state_index, integral)
    pose = np.array([1.0, 2.0, 0.3])
    velocity = np.array([0.1, -0.2, 0.05])
    eta_R = np.array([1.1, 1.8, 0.35])
    eta_R_dot = np.array([0.2, 0.0, 0.1])
    eta_R_ddot = np.array([0.01, -0.02, 0.03])
    fix_inputs(controller, context, pose, velocity, np.concatenate([eta_R, eta_R_dot, eta_R_ddot]))
    tau, F_hat, s = initialized_outputs(controller, context)

    e = eta_R - pose
    e_dot = eta_R_dot - velocity
    s_by_hand = np.array([e_dot[i] + 2 * Lam[i] * e[i] + Lam[i] ** 2 * integral[i]
                          for i in range(3)])  # Eq. 26
    command = np.array([eta_R_ddot[i] + Lam[i] ** 2 * e[i] + 2 * Lam[i] * e_dot[i]
                        + k * s_by_hand[i] for i in range(3)])  # Eq. 28
    tau_by_hand = M_BY_HAND @ np.linalg.inv(J_by_hand(0.3)) @ (command - weights.Psi_hat)
    np.testing.assert_allclose(s, s_by_hand, rtol=1e-13)
    np.testing.assert_allclose(F_hat, weights.Psi_hat, rtol=1e-15)
    np.testing.assert_allclose(tau, tau_by_hand, rtol=1e-12)
    # The initialization event only fills the held outputs: nothing else advanced.
    np.testing.assert_array_equal(controller.get_error_integral(context), integral)
    np.testing.assert_array_equal(weights_to_vector(controller.get_weights(context)),
                                  weights_to_vector(weights))


def test_one_euler_step_per_period():
    """0.1 s at period 0.01, constant inputs: 10 samples (t = 0, ..., 0.09), replayed by hand."""
    params = AdaptiveRnnControllerConfig(seed=2, period=0.01)
    controller = AdaptiveRnnController(VEHICLE, params)
    context = controller.CreateDefaultContext()
    pose = np.array([0.05, 0.05, 0.01])
    velocity = np.array([0.02, -0.01, 0.003])
    reference = np.concatenate([[0.0, -0.1, 0.02], [0.1, 0.0, -0.01], [0.0, 0.05, 0.0]])
    fix_inputs(controller, context, pose, velocity, reference)
    simulator = Simulator(controller, context)
    simulator.Initialize()
    initial = controller.get_weights(context)
    np.testing.assert_array_equal(weights_to_vector(initial),
                                  weights_to_vector(params.initial_weights()))
    first_tau = controller.get_generalized_force_output_port().Eval(context).copy()
    assert np.linalg.norm(first_tau) > 0  # filled by the initialization event
    simulator.AdvanceTo(0.1)

    # Replay the samples with the network functions, same order as documented.
    Lam = np.array(params.Lambda)
    gains = params.adaptation_gains()
    h = params.period
    weights = initial
    Q_prev, f_prev, integral = np.zeros(6), np.zeros(3), np.zeros(3)
    e = reference[:3] - pose
    e_dot = reference[3:6] - velocity
    x = np.concatenate([[pose[2]], velocity])
    samples = 10
    for n in range(samples):
        s = e_dot + 2 * Lam * e + Lam**2 * integral
        Q, f = forward(weights, x, Q_prev, f_prev)
        F_hat = f + weights.Psi_hat
        if n == 0:
            command = reference[6:] + Lam**2 * e + 2 * Lam * e_dot + params.k * s
            np.testing.assert_allclose(
                first_tau, M_BY_HAND @ J_by_hand(pose[2]).T @ (command - F_hat), rtol=1e-12)
        weights = apply_update(weights, update_rates(weights, s, x, Q, Q_prev, f_prev, gains), h)
        Q_prev, f_prev, integral = Q, f, integral + h * e
    np.testing.assert_allclose(weights_to_vector(controller.get_weights(context)),
                               weights_to_vector(weights), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(controller.get_error_integral(context), samples * h * e,
                               rtol=1e-12)
    Q_held, f_held = controller.get_recurrent_memory(context)
    np.testing.assert_allclose(Q_held, Q_prev, rtol=1e-12)
    np.testing.assert_allclose(f_held, f_prev, rtol=1e-12)
    np.testing.assert_allclose(
        controller.get_unknown_dynamics_estimate_output_port().Eval(context), F_hat, rtol=1e-12)
    # One sample fewer or more would be visibly different.
    assert not np.allclose(weights_to_vector(controller.get_weights(context)),
                           weights_to_vector(initial), rtol=0, atol=1e-9)


def test_command_filter_is_a_first_order_low_pass_of_the_unfiltered_force():
    """A step of the reference after initialization: the filtered controller's force follows
    y_n = y_(n-1) + a (x_n - y_(n-1)), a = 1 - exp(-h / T), x_n the unfiltered controller's force
    at sample n (same inputs, same frozen state); T = 0 leaves that axis unfiltered."""
    time_constants = [0.05, 0.2, 0.0]
    h = 0.01
    pose = np.array([0.05, 0.05, 0.01])
    velocity = np.array([0.02, -0.01, 0.003])
    before = np.concatenate([[0.0, -0.1, 0.02], [0.1, 0.0, -0.01], [0.0, 0.05, 0.0]])
    after = np.concatenate([[0.3, 0.2, -0.1], [0.0, 0.2, 0.05], [0.1, 0.0, 0.02]])

    def forces(params, samples=12):
        controller = AdaptiveRnnController(VEHICLE, params)
        context = controller.CreateDefaultContext()
        fix_inputs(controller, context, pose, velocity, before)
        simulator = Simulator(controller, context)
        simulator.Initialize()
        values = [controller.get_generalized_force_output_port().Eval(context).copy()]
        fix_inputs(controller, context, pose, velocity, after)
        for n in range(samples):  # after AdvanceTo((n + 1/2) h): samples 0..n done
            simulator.AdvanceTo((n + 0.5) * h)
            values.append(controller.get_generalized_force_output_port().Eval(context).copy())
        return np.array(values)

    unfiltered = forces(frozen_params(seed=3, period=h))
    filtered = forces(frozen_params(seed=3, period=h, command_filter_time_constant=time_constants))
    np.testing.assert_array_equal(filtered[0], unfiltered[0])  # initialization: unfiltered
    a = np.array([1 - np.exp(-h / 0.05), 1 - np.exp(-h / 0.2), 1.0])
    expected = [unfiltered[0]]
    for x in unfiltered[1:]:
        expected.append(expected[-1] + a * (x - expected[-1]))
    np.testing.assert_allclose(filtered, np.array(expected), rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(filtered[:, 2], unfiltered[:, 2])
    # The step is large and the filter visibly slows it: after 12 samples (0.12 s) the X axis
    # (T = 0.05 s) has covered about 1 - exp(-0.12 / 0.05) = 91 %, the Y axis (0.2 s) 45 %
    # (about: the unfiltered force keeps moving with the integral of e).
    step = unfiltered[-1] - unfiltered[0]
    covered = (filtered[-1] - filtered[0]) / step
    assert abs(step[0]) > 10 and abs(step[1]) > 10
    np.testing.assert_allclose(covered[:2], [1 - np.exp(-0.12 / 0.05), 1 - np.exp(-0.12 / 0.2)],
                               atol=0.06)


def test_parameters_load_from_yaml():
    params = yaml_load_typed(schema=AdaptiveRnnControllerConfig,
                             data="k: 30.0\nLambda: [1.0, 2.0, 3.0]\nseed: 4\n")
    assert params.k == 30.0 and params.Lambda == [1.0, 2.0, 3.0] and params.seed == 4
    assert params.lambda_Psi == [5.0, 5.0, 15.0]
    params.validate()


@pytest.mark.parametrize("field, value", [
    ("k", 0.0),
    ("k", -1.0),
    ("period", 0.0),
    ("Lambda", [5.0, 0.0, 5.0]),
    ("Lambda", [5.0, 5.0]),
    ("lambda_W", -0.1),
    ("lambda_alpha", -0.1),
    ("lambda_beta", -0.1),
    ("lambda_gamma", -0.1),
    ("lambda_Psi", [5.0, -5.0, 15.0]),
    ("num_hidden", 0),
    ("initial_weight_low", 0.6),
    ("seed", -1),
    ("command_filter_time_constant", [0.1, -0.1, 0.0]),
    ("command_filter_time_constant", [0.1, 0.1]),
    ("command_filter_time_constant", [0.1, float("nan"), 0.0]),
])
def test_bad_parameters_name_the_field(field, value):
    params = dataclasses.replace(AdaptiveRnnControllerConfig(), **{field: value})
    with pytest.raises(ValueError, match=f"AdaptiveRnnControllerConfig.{field}"):
        params.validate()
    with pytest.raises(ValueError, match=field):
        AdaptiveRnnController(VEHICLE, params)


@pytest.mark.slow
def test_holding_against_a_constant_current_learns_F():
    """Closed loop with the real plant (true velocity, tau applied exactly through B^+).

    Holding a pose in a constant current, the adaptation's only equilibrium is s = 0 with
    F_hat = F (Psi_dot = -lam_Psi s stops only at s = 0, and s_dot = -k s - (F - F_hat)). A sign
    error in Eq. 29 or in the command would not settle there.
    """
    builder = DiagramBuilder()
    plant = builder.AddSystem(OdinPlant(VEHICLE))
    # k fixed here (not the tuned default) so that the convergence rate the tolerances below
    # rely on does not move when the default is retuned.
    controller = builder.AddSystem(
        AdaptiveRnnController(VEHICLE, AdaptiveRnnControllerConfig(k=20.0)))
    allocation = builder.AddSystem(MatrixGain(np.linalg.pinv(VEHICLE.thruster_matrix_array())))
    current = builder.AddSystem(ConstantVectorSource([0.3, -0.2, 0.0]))
    hold = np.array([0.5, -0.5, 0.2])
    reference = builder.AddSystem(ConstantVectorSource(np.concatenate([hold, np.zeros(6)])))
    builder.Connect(current.get_output_port(), plant.get_current_input_port())
    builder.Connect(plant.get_pose_output_port(), controller.get_measured_pose_input_port())
    builder.Connect(plant.get_world_velocity_output_port(),
                    controller.get_world_velocity_estimate_input_port())
    builder.Connect(reference.get_output_port(), controller.get_reference_input_port())
    builder.Connect(controller.get_generalized_force_output_port(), allocation.get_input_port())
    builder.Connect(allocation.get_output_port(), plant.get_thrust_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), [0.45, -0.45, 0.15])

    def stop_if_diverging(root_context):
        # A wrong sign diverges and makes the integrator crawl; fail fast instead.
        error = plant.get_pose_output_port().Eval(plant.GetMyContextFromRoot(root_context)) - hold
        if not np.all(np.abs(error) < 0.5):
            # (Failed(diagram, ...): Failed(controller, ...) segfaults in pydrake 1.51 for a
            # Python LeafSystem inside a diagram.)
            return EventStatus.Failed(diagram, f"diverged: pose error {error}")
        return EventStatus.Succeeded()

    simulator.set_monitor(stop_if_diverging)
    simulator.AdvanceTo(40.0)
    plant_context = plant.GetMyContextFromRoot(context)
    controller_context = controller.GetMyContextFromRoot(context)
    pose = plant.get_pose_output_port().Eval(plant_context)
    F = plant.get_unknown_dynamics_output_port().Eval(plant_context)
    F_hat = controller.get_unknown_dynamics_estimate_output_port().Eval(controller_context)
    s = controller.get_sliding_variable_output_port().Eval(controller_context)
    np.testing.assert_allclose(pose, hold, atol=1e-6)
    np.testing.assert_allclose(s, np.zeros(3), atol=1e-5)
    assert np.linalg.norm(F) > 0.02  # the current is felt (about 0.05 m/s^2)
    # Converges exponentially (k = 20): |F - F_hat| is about 2e-6 m/s^2 at 40 s, 2e-3 at 20 s.
    np.testing.assert_allclose(F_hat, F, rtol=0, atol=2e-5)


def test_controller_sample_writes_the_control_step():
    controller = AdaptiveRnnController()
    context = controller.CreateDefaultContext()
    rng = np.random.default_rng(6)
    controller.GetInputPort("measured_pose").FixValue(context, rng.normal(size=3))
    controller.GetInputPort("world_velocity_estimate").FixValue(context, rng.normal(size=3))
    controller.GetInputPort("reference").FixValue(context, rng.normal(size=9))
    context.SetDiscreteState(controller.hidden_memory_state_index, rng.random(6))
    context.SetDiscreteState(controller.error_integral_state_index, rng.normal(size=3))
    step = controller.calc_control_step(context)
    discrete_state = controller.AllocateDiscreteVariables()
    controller._sample(context, discrete_state)
    written = {index: discrete_state.get_vector(index).CopyToVector() for index in (
        controller.weights_state_index, controller.hidden_memory_state_index,
        controller.output_memory_state_index, controller.error_integral_state_index,
        controller.generalized_force_state_index, controller.sliding_variable_state_index,
        controller.unknown_dynamics_estimate_state_index)}
    np.testing.assert_array_equal(written[controller.weights_state_index],
                                  step.next_weight_vector)
    np.testing.assert_array_equal(written[controller.hidden_memory_state_index],
                                  step.hidden_output)
    np.testing.assert_array_equal(written[controller.output_memory_state_index],
                                  step.network_output)
    np.testing.assert_array_equal(written[controller.error_integral_state_index],
                                  step.next_error_integral)
    np.testing.assert_array_equal(written[controller.generalized_force_state_index],
                                  step.generalized_force)
    np.testing.assert_array_equal(written[controller.sliding_variable_state_index],
                                  step.sliding_variable)
    np.testing.assert_array_equal(written[controller.unknown_dynamics_estimate_state_index],
                                  step.unknown_dynamics_estimate)
    # And the step is the composition of the dataclass network functions (Eq. 6-12, 29).
    weights = controller.get_weights(context)
    Q_prev, f_prev = controller.get_recurrent_memory(context)
    Q, f = forward(weights, step.network_input, Q_prev, f_prev)
    expected = apply_update(weights, update_rates(weights, step.sliding_variable,
                                                  step.network_input, Q, Q_prev, f_prev,
                                                  controller.params.adaptation_gains()),
                            controller.params.period)
    np.testing.assert_array_equal(step.next_weight_vector, weights_to_vector(expected))
    pose = controller.GetInputPort("measured_pose").Eval(context)
    velocity = controller.GetInputPort("world_velocity_estimate").Eval(context)
    np.testing.assert_array_equal(step.network_input, np.concatenate([[pose[2]], velocity]))


def test_n_vehicles_run_as_n_single_controllers_and_a_frozen_one_holds():
    """Three vehicles (own seeds, own inputs) for 0.1 s: each vehicle's state and outputs are
    those of its own single controller; vehicle 1, frozen from the start, keeps its defaults."""
    params = [AdaptiveRnnControllerConfig(seed=seed, command_filter_time_constant=[0.05, 0, 0.1])
              for seed in (4, 5, 6)]
    N = len(params)
    controller = AdaptiveRnnController(VEHICLE, params)
    assert controller.batch_size == N and controller.seeds == [4, 5, 6]
    assert controller.GetInputPort("active").size() == N
    assert controller.GetOutputPort("generalized_force").size() == 3 * N
    assert not AdaptiveRnnController(VEHICLE, params[:1]).HasInputPort("active")
    rng = np.random.default_rng(9)
    pose, velocity = 0.1 * rng.normal(size=3 * N), 0.1 * rng.normal(size=3 * N)
    reference = 0.1 * rng.normal(size=9 * N)
    context = controller.CreateDefaultContext()
    default = context.Clone()
    fix_inputs(controller, context, pose, velocity, reference)
    controller.GetInputPort("active").FixValue(context, [1.0, 0.0, 1.0])
    simulator = Simulator(controller, context)
    simulator.Initialize()
    simulator.AdvanceTo(0.1)
    groups = [controller.weights_state_index, controller.hidden_memory_state_index,
              controller.output_memory_state_index, controller.error_integral_state_index,
              controller.generalized_force_state_index,
              controller.unknown_dynamics_estimate_state_index,
              controller.sliding_variable_state_index]
    for i in (0, 2):
        single = AdaptiveRnnController(VEHICLE, params[i])
        single_context = single.CreateDefaultContext()
        fix_inputs(single, single_context, pose[3 * i:3 * i + 3], velocity[3 * i:3 * i + 3],
                   reference[9 * i:9 * i + 9])
        single_simulator = Simulator(single, single_context)
        single_simulator.Initialize()
        single_simulator.AdvanceTo(0.1)
        for index in groups:
            mine = context.get_discrete_state(index).CopyToVector().reshape(N, -1)[i]
            np.testing.assert_allclose(
                mine, single_context.get_discrete_state(index).CopyToVector(),
                rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(weights_to_vector(controller.get_weights(context, i)),
                                      context.get_discrete_state(groups[0]).CopyToVector()
                                      .reshape(N, -1)[i])
    for index in groups:  # the frozen vehicle: its default state, never sampled
        np.testing.assert_array_equal(
            context.get_discrete_state(index).CopyToVector().reshape(N, -1)[1],
            default.get_discrete_state(index).CopyToVector().reshape(N, -1)[1])
    np.testing.assert_array_equal(weights_to_vector(controller.get_weights(default, 1)),
                                  weights_to_vector(params[1].initial_weights()))
    with pytest.raises(ValueError, match="vehicle 1's controller config differs"):
        AdaptiveRnnController(VEHICLE, [params[0], dataclasses.replace(params[0], k=3.0)])
    with pytest.raises(ValueError, match="vehicle"):
        controller.get_weights(context, 3)
