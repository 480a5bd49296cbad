"""The plain-Python fast paths that the double-valued blocks take (issue 7) agree with the
scalar-generic math that AutoDiffXd takes (which the module tests check against hand
calculations), and the flat-vector network math is bit for bit the dataclass math."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from auv_drake.allocation import ThrusterAllocation
from auv_drake.controller import AdaptiveRnnController
from auv_drake.faults import FAULT_KINDS, FaultConfig, ThrusterFaultInjector
from auv_drake.network import (
    AdaptationGains,
    FlatRecurrentNetwork,
    apply_update,
    forward,
    initial_weights,
    update_rates,
    weights_to_vector,
)
from auv_drake.observer import SlidingModeObserver, SlidingModeObserverParameters
from auv_drake.paths import FigureEightPath
from auv_drake.plant import ODIN_THRUSTER_MATRIX, OdinParameters, OdinPlant
from auv_drake.reference import HedgeAcceleration, ReferenceModel, ReferenceModelConfig
from auv_drake.scenario import lmi_observer_parameters

RTOL = 1e-12

#: A vehicle with every coefficient distinct (and a skewed thruster matrix), so that a swapped
#: index in the fast path cannot hide.
ASYMMETRIC = OdinParameters(
    mass=100.0, yaw_inertia=7.0, added_mass_surge=40.0, added_mass_sway=70.0,
    added_inertia_yaw=1.5, linear_drag_surge=5.0, linear_drag_sway=9.0, linear_drag_yaw=0.4,
    quadratic_drag_surge=60.0, quadratic_drag_sway=90.0, quadratic_drag_yaw=3.0,
    thruster_matrix=[[v * (1.0 + 0.1 * j) for j, v in enumerate(row)]
                     for row in ODIN_THRUSTER_MATRIX])


def _autodiff(values):
    return np.array([AutoDiffXd(float(v)) for v in values], dtype=object)


def _value(vector):
    return np.array([v.value() if isinstance(v, AutoDiffXd) else float(v) for v in vector])


def _context(system, time=0.0, state=None, inputs=()):
    """A context of ``system`` at ``time`` with ``state`` and fixed input values; the values are
    converted to the system's scalar type."""
    is_autodiff = "AutoDiffXd" in type(system).__name__
    convert = _autodiff if is_autodiff else (lambda v: np.asarray(v, dtype=float))
    context = system.CreateDefaultContext()
    context.SetTime(AutoDiffXd(time) if is_autodiff else time)
    if state is not None:
        context.SetContinuousState(convert(state))
    for name, value in inputs:
        system.GetInputPort(name).FixValue(context, convert(value))
    return context


def _derivatives(system, context):
    derivatives = system.AllocateTimeDerivatives()
    system.CalcTimeDerivatives(context, derivatives)
    return _value(derivatives.CopyToVector())


def _output(system, context, name):
    return _value(system.GetOutputPort(name).Eval(context))


@pytest.mark.parametrize("params", [OdinParameters(), ASYMMETRIC], ids=["odin", "asymmetric"])
def test_plant_fast_path_matches_the_generic_math(params):
    plant = OdinPlant(params)
    plant_ad = plant.ToAutoDiffXd()
    rng = np.random.default_rng(0)
    for _ in range(50):
        state = rng.normal(size=6) * [3, 3, 4, 1, 1, 1]
        thrust = rng.normal(size=4) * 60
        current = np.array([*rng.normal(size=2), 0.1 * rng.normal()])
        inputs = (("thrust", thrust), ("current", current))
        fast = _context(plant, state=state, inputs=inputs)
        generic = _context(plant_ad, state=state, inputs=inputs)
        np.testing.assert_allclose(_derivatives(plant, fast), _derivatives(plant_ad, generic),
                                   rtol=RTOL, atol=1e-12)
        np.testing.assert_allclose(_output(plant, fast, "world_velocity"),
                                   _output(plant_ad, generic, "world_velocity"),
                                   rtol=RTOL, atol=1e-12)


def test_plant_fast_path_treats_an_unconnected_current_as_zero():
    plant = OdinPlant(ASYMMETRIC)
    state, thrust = [0.1, -0.2, 0.7, 0.4, -0.3, 0.2], [30.0, -10.0, 5.0, 20.0]
    unconnected = _context(plant, state=state, inputs=[("thrust", thrust)])
    zero = _context(plant, state=state, inputs=[("thrust", thrust), ("current", np.zeros(3))])
    np.testing.assert_array_equal(_derivatives(plant, unconnected), _derivatives(plant, zero))


@pytest.mark.parametrize("params", [
    SlidingModeObserverParameters(), lmi_observer_parameters(),
    SlidingModeObserverParameters(boundary_layer=0.0)], ids=["paper", "lmi", "exact-law"])
def test_observer_fast_path_matches_the_generic_math(params):
    observer = SlidingModeObserver(ASYMMETRIC, params)
    observer_ad = observer.ToAutoDiffXd()
    rng = np.random.default_rng(1)
    for trial in range(50):
        estimate = rng.normal(size=6)
        # Include D1 = 0 exactly (the exact law's special case) and D1 inside the layer.
        offset = 0.0 if trial == 0 else (0.003 if trial == 1 else 1.0)
        pose = estimate[:3] + offset * rng.normal(size=3)
        inputs = (("measured_pose", pose), ("thrust_command", rng.normal(size=4) * 60),
                  ("unknown_dynamics_estimate", rng.normal(size=3)))
        fast = _derivatives(observer, _context(observer, state=estimate, inputs=inputs))
        generic = _derivatives(observer_ad, _context(observer_ad, state=estimate, inputs=inputs))
        np.testing.assert_allclose(fast, generic, rtol=RTOL, atol=1e-10)


def test_reference_and_hedge_fast_paths_match_the_generic_math():
    config = ReferenceModelConfig(natural_frequency=2.5, damping_ratio=0.7,
                                  hedging_gain=[0.3, 0.8, 0.5])
    reference = ReferenceModel(config)
    reference_ad = reference.ToAutoDiffXd()
    hedge = HedgeAcceleration(ASYMMETRIC)
    hedge_ad = hedge.ToAutoDiffXd()
    rng = np.random.default_rng(2)
    for _ in range(30):
        state = rng.normal(size=6)
        inputs = (("desired", rng.normal(size=9)), ("hedge_acceleration", rng.normal(size=3)))
        fast = _context(reference, state=state, inputs=inputs)
        generic = _context(reference_ad, state=state, inputs=inputs)
        np.testing.assert_allclose(_derivatives(reference, fast),
                                   _derivatives(reference_ad, generic), rtol=RTOL, atol=1e-12)
        np.testing.assert_allclose(_output(reference, fast, "reference"),
                                   _output(reference_ad, generic, "reference"),
                                   rtol=RTOL, atol=1e-12)
        inputs = (("pose", rng.normal(size=3) * 4), ("unallocated_force", rng.normal(size=3) * 99))
        np.testing.assert_allclose(
            _output(hedge, _context(hedge, inputs=inputs), "hedge_acceleration"),
            _output(hedge_ad, _context(hedge_ad, inputs=inputs), "hedge_acceleration"),
            rtol=RTOL, atol=1e-12)


def test_allocation_fast_path_matches_the_generic_math():
    allocation = ThrusterAllocation(ASYMMETRIC)
    allocation_ad = allocation.ToAutoDiffXd()
    rng = np.random.default_rng(3)
    for scale in (1.0, 50.0, 400.0):  # unsaturated, partly and fully saturated
        for _ in range(20):
            inputs = [("generalized_force", rng.normal(size=3) * scale)]
            fast = _context(allocation, inputs=inputs)
            generic = _context(allocation_ad, inputs=inputs)
            for port in ("thrust_command", "unallocated_force"):
                np.testing.assert_allclose(_output(allocation, fast, port),
                                           _output(allocation_ad, generic, port),
                                           rtol=RTOL, atol=1e-10)


def test_fault_injector_fast_path_matches_the_generic_math():
    faults = [FaultConfig(kind=kind, thruster=1 + i % 4, start_time=2.0 + i, end_time=40.0,
                          stuck_value=7.0 - i) for i, kind in enumerate(FAULT_KINDS)]
    faults.append(FaultConfig(kind="stuck", thruster=2, start_time=1.0, stuck_value=-3.0))
    injector = ThrusterFaultInjector(faults, isolate_switching_times=False)
    injector_ad = injector.ToAutoDiffXd()
    rng = np.random.default_rng(4)
    for time in np.linspace(0.0, 45.0, 181):
        inputs = [("commanded_thrust", rng.normal(size=4) * 50)]
        np.testing.assert_array_equal(
            _output(injector, _context(injector, time, inputs=inputs), "delivered_thrust"),
            _output(injector_ad, _context(injector_ad, time, inputs=inputs), "delivered_thrust"))


def test_figure_eight_fast_path_matches_the_generic_math():
    path = FigureEightPath()
    path_ad = path.ToAutoDiffXd()
    for time in np.linspace(0.0, 60.0, 241):
        np.testing.assert_array_equal(_output(path, _context(path, time), "desired"),
                                      _output(path_ad, _context(path_ad, time), "desired"))


def test_flat_network_is_the_dataclass_network_bit_for_bit():
    gains = AdaptationGains(0.5, 0.3, 0.7, 0.2, [5.0, 5.0, 15.0])
    network = FlatRecurrentNetwork(4, 6, 3, gains)
    rng = np.random.default_rng(5)
    for seed in range(50):
        weights = initial_weights(seed)
        weights.Psi_hat = rng.normal(size=3)
        vector = weights_to_vector(weights)
        x, s = rng.normal(size=4), 10 * rng.normal(size=3)
        Q_prev, f_prev = rng.random(6), rng.normal(size=3)
        Q, f = forward(weights, x, Q_prev, f_prev)
        Q_flat, f_flat = network.forward(vector, x, Q_prev, f_prev)
        np.testing.assert_array_equal(Q_flat, Q)
        np.testing.assert_array_equal(f_flat, f)
        expected = weights_to_vector(apply_update(
            weights, update_rates(weights, s, x, Q, Q_prev, f_prev, gains), 0.01))
        np.testing.assert_array_equal(
            network.next_weights(vector, s, x, Q, Q_prev, f_prev, 0.01), expected)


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
                                  weights_to_vector(step.next_weights))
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
    np.testing.assert_array_equal(weights_to_vector(step.next_weights),
                                  weights_to_vector(expected))
    pose = controller.GetInputPort("measured_pose").Eval(context)
    velocity = controller.GetInputPort("world_velocity_estimate").Eval(context)
    np.testing.assert_array_equal(step.network_input, np.concatenate([[pose[2]], velocity]))


def test_max_step_slack_removes_sub_ulp_steps_without_changing_the_run(monkeypatch):
    # With max_step_size equal to the controller period, a full step from one sample ends one
    # ulp short of the next and the integrator used to add a ~1e-16 s step (simulation.py).
    from auv_drake import simulation
    from auv_drake.scenario import load_scenario

    scenario = load_scenario("paper")
    scenario.duration = 4.0
    with_slack = simulation.run_scenario(scenario).metrics
    monkeypatch.setattr(simulation, "MAX_STEP_SLACK", 0.0)
    without_slack = simulation.run_scenario(scenario).metrics
    steps = with_slack["integrator"]["steps_taken"]
    assert steps < 0.9 * without_slack["integrator"]["steps_taken"]
    # At most one step per controller sample plus the current's samples (0.1 s) and the
    # error-controlled start-up.
    assert steps <= 1.3 * scenario.duration / scenario.controller.period
    for name in ("mean_abs_error", "velocity_rms_error_relative_after_3s"):
        np.testing.assert_allclose(with_slack[name], without_slack[name], rtol=1e-6)
