"""Batch forms of three closed-loop variations: the turning current (per vehicle), thruster
dynamics (with and without the hedge's lag shortfall) and the controller's command filter, and
the reference model's natural_frequency / hedge_feedforward that the EKF presets set.

Checked against the single run: the shared math row by row, each vehicle's metrics against its
own single run (``assert_metrics_close``), a batch of one tightly, and a frozen vehicle's
thruster state.
"""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from auv_drake.blocks.controller import AdaptiveRnnController, AdaptiveRnnControllerConfig
from auv_drake.blocks.current import (
    CurrentDirectionTurn,
    CurrentTurningConfig,
    turn_angle,
    turned_current,
)
from auv_drake.blocks.faults import FaultConfig
from auv_drake.blocks.thruster_dynamics import (
    ThrusterDynamics,
    ThrusterDynamicsConfig,
    thrust_derivatives,
)
from auv_drake.model.vehicle import VehicleConfig
from auv_drake.simulation.batch import batch_key, batch_refusal, build_batch, simulate_batch
from auv_drake.simulation.run import run_scenario
from auv_drake.simulation.scenario import load_scenario

from test_batch import SCENARIOS, assert_metrics_close, diverging, shortened

DURATION = 4.0
#: The paper's fault (20 s) and turning_current's (20 s) moved to 2 s, inside the window.
FAULT_SHIFT = 18.0


# -- the shared math broadcasts over a batch ---------------------------------------------------

def test_the_shared_math_gives_the_same_rows_for_a_batch():
    rng = np.random.default_rng(3)
    N = 3
    configs = [CurrentTurningConfig(rate=0.4, start_time=1.0, end_time=2.5),
               CurrentTurningConfig(rate=-0.2, start_time=0.0),
               CurrentTurningConfig(rate=1.1, start_time=3.0, end_time=9.0)]
    rates, starts, ends = (np.array([getattr(c, name) for c in configs])
                           for name in ("rate", "start_time", "end_time"))
    current = rng.normal(size=(N, 3))
    for t in (0.0, 1.7, 2.5, 4.0, 12.0):
        angles = turn_angle(t, rates, starts, ends)
        turned = turned_current(current, angles)
        for i, config in enumerate(configs):
            assert angles[i] == config.angle_at(t)
            np.testing.assert_allclose(turned[i], turned_current(current[i], config.angle_at(t)),
                                       rtol=1e-15, atol=1e-16)
    config = ThrusterDynamicsConfig(enabled=True, time_constant=[0.1, 0.15, 0.2, 0.3],
                                    rate_limit=[400.0, 300.0, 1e9, 50.0])
    single = ThrusterDynamics(config)
    thrust, commanded = 60 * rng.normal(size=(N, 4)), 80 * rng.normal(size=(N, 4))
    batch = thrust_derivatives(thrust, commanded, single._inverse_time_constant,
                               single._rate_limit)
    for i in range(N):
        np.testing.assert_array_equal(batch[i], single.thrust_derivatives(thrust[i],
                                                                          commanded[i]))
    assert np.any(np.abs(batch) == 50.0)  # some rows hit a rate limit
    controller = AdaptiveRnnController(VehicleConfig(), AdaptiveRnnControllerConfig(
        command_filter_time_constant=[0.05, 0.0, 0.1]))
    assert controller.has_command_filter
    previous, tau = rng.normal(size=(N, 3)), rng.normal(size=(N, 3))
    filtered = controller.filtered_command(previous, tau)
    np.testing.assert_array_equal(filtered[:, 1], tau[:, 1])  # a = 1: the unfiltered axis
    for i in range(N):
        np.testing.assert_array_equal(filtered[i],
                                      controller.filtered_command(previous[i], tau[i]))
    assert not AdaptiveRnnController(VehicleConfig()).has_command_filter


def test_an_n_vehicle_turn_passes_an_unturned_current_through_bit_for_bit():
    configs = [CurrentTurningConfig(rate=0.3, start_time=0.5), CurrentTurningConfig(),
               CurrentTurningConfig(rate=-1.0, start_time=0.0, end_time=1.0)]
    block = CurrentDirectionTurn(configs)
    context = block.CreateDefaultContext()
    current = np.array([0.1, -0.35355, 0.0, -0.3, 0.123456789, 1e-17, 0.2, 0.4, 0.0])
    block.get_input_port().FixValue(context, current)
    for t in (0.0, 0.7, 3.0):
        context.SetTime(t)
        out = block.get_output_port().Eval(context).reshape(3, 3)
        np.testing.assert_array_equal(out[1], current[3:6])
        for i in (0, 2):
            single = CurrentDirectionTurn(configs[i])
            single_context = single.CreateDefaultContext()
            single_context.SetTime(t)
            single.get_input_port().FixValue(single_context, current[3 * i:3 * i + 3])
            np.testing.assert_allclose(out[i], single.get_output_port().Eval(single_context),
                                       rtol=1e-15, atol=1e-17)
    with pytest.raises(TypeError, match="vehicle 1's turn"):
        CurrentDirectionTurn([CurrentTurningConfig(), None])


def test_a_frozen_vehicles_thruster_lag_has_zero_derivatives():
    block = ThrusterDynamics(ThrusterDynamicsConfig(enabled=True), batch_size=3)
    context = block.CreateDefaultContext()
    state = np.arange(12.0)
    context.SetContinuousState(state)
    commanded = 40.0 * np.ones(12)
    block.GetInputPort("commanded_thrust").FixValue(context, commanded)
    block.GetInputPort("active").FixValue(context, [1.0, 0.0, 1.0])
    derivatives = block.EvalTimeDerivatives(context).CopyToVector().reshape(3, 4)
    single = ThrusterDynamics(ThrusterDynamicsConfig(enabled=True))
    np.testing.assert_array_equal(derivatives[1], np.zeros(4))
    for i in (0, 2):
        np.testing.assert_array_equal(
            derivatives[i], single.thrust_derivatives(state[4 * i:4 * i + 4], commanded[:4]))
    np.testing.assert_array_equal(block.GetOutputPort("thrust_shortfall").Eval(context),
                                  commanded - state)


# -- batches against single runs ----------------------------------------------------------------

def paper(seed=None, fault_shift=FAULT_SHIFT):
    return shortened(load_scenario("paper"), DURATION, seed=seed, fault_shift=fault_shift)


def with_turn(scenario, turning, kind=None, constant=None):
    """``scenario`` with its own current turn (and current kind / constant velocity)."""
    scenario = dataclasses.replace(scenario)
    scenario.current = dataclasses.replace(scenario.current, turning=turning)
    if kind is not None:
        scenario.current.kind = kind
    if constant is not None:
        scenario.current.constant_velocity = list(constant)
    return scenario


def turning_batch():
    """turning_current cut to 4 s: its turn (pi/20 rad/s) between 1 s and 3 s; another seed
    with another turn, one without a turn, one constant current that turns from the start."""
    base = shortened(load_scenario(f"{SCENARIOS}/turning_current.yaml"), DURATION,
                     fault_shift=FAULT_SHIFT)
    rate = base.current.turning.rate
    return [
        with_turn(base, CurrentTurningConfig(rate=rate, start_time=1.0, end_time=3.0)),
        with_turn(dataclasses.replace(base, seed=4),
                  CurrentTurningConfig(rate=-0.4, start_time=0.5)),
        with_turn(dataclasses.replace(base, seed=5), CurrentTurningConfig()),
        with_turn(dataclasses.replace(base, seed=6, faults=[]),
                  CurrentTurningConfig(rate=0.3, start_time=0.0, end_time=2.0),
                  kind="constant", constant=[0.3, -0.2, 0.0]),
    ]


def with_thruster_dynamics(scenario, hedge_lag_shortfall=True):
    scenario = dataclasses.replace(scenario)
    scenario.thruster_dynamics = ThrusterDynamicsConfig(enabled=True,
                                                        hedge_lag_shortfall=hedge_lag_shortfall)
    return scenario


def with_command_filter(scenario):
    scenario = dataclasses.replace(scenario)
    scenario.controller = dataclasses.replace(scenario.controller,
                                              command_filter_time_constant=[0.05, 0.05, 0.1])
    return scenario


def with_preset_addons(scenario):
    """What acoustic_10hz sets besides its sensors and EKF: its controller gains and command
    filter, its reference model (natural_frequency 1.5, hedge_feedforward false), thruster lag."""
    scenario = with_command_filter(with_thruster_dynamics(scenario))
    scenario.controller = dataclasses.replace(scenario.controller, Lambda=[2.75, 1.8, 10.0],
                                              k=6.0, command_filter_time_constant=[0.05] * 3)
    scenario.reference = dataclasses.replace(scenario.reference, natural_frequency=1.5,
                                             hedge_feedforward=False)
    return scenario


def varied(change):
    """Three paper runs with ``change``: seeds 0, 3, 7, the last with thruster 3 stuck at 1 s
    instead of thruster 1's ramp."""
    scenarios = [change(paper()), change(paper(seed=3)), change(paper(seed=7))]
    scenarios[2].faults = [FaultConfig(thruster=3, kind="stuck", start_time=1.0,
                                       stuck_value=20.0)]
    return scenarios


BATCHES = {
    "turning_current": turning_batch,
    "thruster_dynamics": lambda: varied(with_thruster_dynamics),
    "thruster_dynamics_no_lag_hedge": lambda: varied(
        lambda s: with_thruster_dynamics(s, hedge_lag_shortfall=False)),
    "command_filter": lambda: varied(with_command_filter),
    "acoustic_10hz_addons": lambda: varied(with_preset_addons),
}


@pytest.mark.parametrize("name", [
    pytest.param(name, marks=pytest.mark.slow) if name == "acoustic_10hz_addons" else name
    for name in BATCHES])  # the combination takes over 20 s; each piece alone less
def test_a_batch_matches_its_single_runs_and_a_batch_of_one_matches_tightly(name):
    scenarios = BATCHES[name]()
    assert all(batch_refusal(s) is None for s in scenarios)
    results = simulate_batch(scenarios, keep_logs=True)
    singles = [run_scenario(s) for s in scenarios]
    for scenario, result, single in zip(scenarios, results, singles):
        label = f"{name} seed {scenario.seed}"
        assert result.metrics["status"] == single.metrics["status"] == "ok", label
        assert_metrics_close(result.metrics, single.metrics, label)
        # The logged current is what the plant got (the turned one), as the single run's.
        samples = min(len(result.log["t"]), len(single.log["t"]))
        np.testing.assert_allclose(result.log["current"][:samples],
                                   single.log["current"][:samples], atol=1e-5, err_msg=label)
        if scenario.thruster_dynamics.enabled:
            np.testing.assert_allclose(result.log["actuator_thrust"][:samples],
                                       single.log["actuator_thrust"][:samples], rtol=0.01,
                                       atol=0.5, err_msg=label)
        else:
            assert "actuator_thrust" not in result.log
    [alone] = simulate_batch(scenarios[:1])
    assert_metrics_close(alone.metrics, singles[0].metrics, f"{name} N=1", rtol=1e-6, atol=1e-9)


def test_the_turns_differ_per_vehicle_within_one_batch():
    scenarios = turning_batch()
    assert len({batch_key(s) for s in scenarios}) == 1
    assert batch_refusal(load_scenario(f"{SCENARIOS}/turning_current.yaml")) is None
    loop = build_batch(scenarios)
    assert loop.current_turn is not None and loop.thruster_dynamics is None
    assert build_batch([paper()]).current_turn is None  # no turn: no block
    # Thruster dynamics are shared (batch_key): a batch cannot mix them.
    assert batch_key(with_thruster_dynamics(paper())) != batch_key(paper())
    with pytest.raises(ValueError, match="scenario 1 .*batch_key"):
        simulate_batch([paper(), with_thruster_dynamics(paper())])


def test_a_frozen_vehicles_thrusters_hold_while_the_others_run():
    base = dataclasses.replace(with_thruster_dynamics(paper()), duration=2.5)
    runaway = diverging(dataclasses.replace(base, seed=9))
    loop = build_batch([base, runaway], keep_logs=True)
    simulator = Simulator(loop.diagram)
    ApplySimulatorConfig(base.simulator, simulator)
    context = simulator.get_mutable_context()
    loop.plant.GetMyMutableContextFromRoot(context).SetContinuousState(np.concatenate(
        [np.concatenate([s.initial_pose, np.zeros(3)]) for s in (base, runaway)]))
    simulator.Initialize()
    simulator.AdvanceTo(base.duration)
    active, divergence_time, _, _ = loop.monitor.divergence(
        loop.monitor.GetMyContextFromRoot(context))
    assert list(active) == [1.0, 0.0] and 1.0 < divergence_time[1] < 2.0
    log = loop.loggers["actuator_thrust"].FindLog(context)
    times, thrust = log.sample_times(), log.data().T
    after = times > divergence_time[1] + 1e-9
    held = thrust[after, 4:8]
    final = loop.thruster_dynamics.delivered_thrust(
        loop.thruster_dynamics.GetMyContextFromRoot(context))
    np.testing.assert_array_equal(held, np.tile(held[0], (len(held), 1)))
    np.testing.assert_array_equal(final[4:8], held[0])
    assert np.ptp(thrust[after, 0:4], axis=0).max() > 1.0  # the other one's thrusters move
    assert math.isfinite(held[0].sum())
