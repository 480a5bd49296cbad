"""The closed-loop diagram: it builds, has no algebraic loop, and each loop edge has the
feedthrough it was designed with."""

import os

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from auv_drake.simulation.diagram import (
    CLOSED_LOOP_LOGGED_SIGNALS,
    OPTIONAL_LOGGED_SIGNALS,
    build_closed_loop,
)
from auv_drake.model.vehicle import VehicleConfig
from auv_drake.simulation.rigs import build_open_loop
from auv_drake.simulation.scenario import CurrentScenarioConfig, paper_scenario
from conftest import feedthrough


@pytest.fixture(scope="module", params=["symbolic", "python"])
def loop(request):
    # Both block implementations (Scenario.block_implementation) must wire the same loop.
    scenario = paper_scenario()
    scenario.block_implementation = request.param
    return build_closed_loop(scenario)


def test_builds_and_evaluates_every_output_without_algebraic_loop(loop):
    # Drake's Build() rejects algebraic loops; evaluating every logged port at t = 0 proves the
    # wiring computes (an algebraic loop would raise while evaluating).
    context = loop.diagram.CreateDefaultContext()
    loop.set_initial_conditions(context)
    for name, logger in loop.loggers.items():
        value = logger.get_input_port().Eval(logger.GetMyContextFromRoot(context))
        assert np.all(np.isfinite(value)), name


# (block, input, output, expected feedthrough): every edge that closes a loop in the diagram.
LOOP_EDGES = [
    ("plant", "thrust", "pose", False),
    ("plant", "thrust", "state", False),
    ("plant", "thrust", "world_velocity", False),
    ("observer", "measured_pose", "world_velocity_estimate", False),
    ("observer", "thrust_command", "world_velocity_estimate", False),
    ("observer", "unknown_dynamics_estimate", "world_velocity_estimate", False),
    ("controller", "measured_pose", "generalized_force", False),
    ("controller", "world_velocity_estimate", "generalized_force", False),
    ("controller", "reference", "generalized_force", False),
    ("controller", "reference", "unknown_dynamics_estimate", False),
    # Feedthrough by design: these blocks are algebraic, and are cut by the controller's hold.
    ("allocation", "generalized_force", "thrust_command", True),
    ("allocation", "generalized_force", "unallocated_force", True),
    ("faults", "commanded_thrust", "delivered_thrust", True),
    ("hedge", "unallocated_force", "hedge_acceleration", True),
    ("reference", "hedge_acceleration", "reference", True),
]


@pytest.mark.parametrize("block,input_name,output_name,expected", LOOP_EDGES)
def test_loop_edge_feedthrough(loop, block, input_name, output_name, expected):
    assert feedthrough(getattr(loop, block), input_name, output_name) is expected


def test_controller_has_no_feedthrough_at_all(loop):
    # The controller's zero-order hold is what cuts every loop of the diagram.
    assert not any(loop.controller.HasDirectFeedthrough(i, o)
                   for i in range(loop.controller.num_input_ports())
                   for o in range(loop.controller.num_output_ports()))


def test_every_logged_signal_is_wired(loop):
    assert set(loop.loggers) == set(CLOSED_LOOP_LOGGED_SIGNALS) | {"pose_estimate"}


def test_open_loop_rig_moves_the_vehicle_forward():
    rig = build_open_loop(VehicleConfig(), [40.0, 0.0, 0.0],
                          current=CurrentScenarioConfig(kind="none"))
    simulator = Simulator(rig.diagram)
    simulator.AdvanceTo(5.0)
    state = rig.plant.GetMyContextFromRoot(simulator.get_context()).get_continuous_state_vector()
    x, y, psi, u, v, r = state.CopyToVector()
    assert x > 0.5 and u > 0.1
    assert abs(y) < 1e-9 and abs(psi) < 1e-9 and abs(v) < 1e-9 and abs(r) < 1e-9


def test_open_loop_rejects_a_malformed_force():
    with pytest.raises(ValueError, match="force_command"):
        build_open_loop(VehicleConfig(), [1.0, 2.0])


def _sensing_scenario(observer_kind, block_implementation="symbolic"):
    from auv_drake.blocks.pose_sensor import MeasurementChannelConfig

    scenario = paper_scenario()
    scenario.block_implementation = block_implementation
    scenario.pose_sensors.position = MeasurementChannelConfig(
        enabled=True, sample_period=0.1, latency=0.1, noise_std=[0.02, 0.02])
    scenario.pose_sensors.heading = MeasurementChannelConfig(
        enabled=True, sample_period=0.02, latency=0.02, noise_std=[0.002])
    scenario.observer_kind = observer_kind
    scenario.thruster_dynamics.enabled = True
    return scenario


@pytest.mark.parametrize("observer_kind", ["sliding_mode", "multirate_sliding_mode", "ekf"])
def test_sensors_estimators_and_thruster_dynamics_wire_without_algebraic_loop(observer_kind):
    loop = build_closed_loop(_sensing_scenario(observer_kind))
    context = loop.diagram.CreateDefaultContext()
    loop.set_initial_conditions(context)
    for name, logger in loop.loggers.items():
        value = logger.get_input_port().Eval(logger.GetMyContextFromRoot(context))
        assert np.all(np.isfinite(value)), name
    assert {"position_measurement", "heading_count", "pose_estimate",
            "actuator_thrust"} <= set(loop.loggers)
    # Every logger is a signal of the log format, always or when its block is there.
    assert set(loop.loggers) <= set(CLOSED_LOOP_LOGGED_SIGNALS) | set(OPTIONAL_LOGGED_SIGNALS)
    # The sampled estimators read the channels; the paper's observer the held [x, y, psi].
    observer = loop.observer
    assert observer.HasInputPort("position_time") == (observer_kind != "sliding_mode")
    # The controller reads the estimate for a sampled estimator, the held measurement otherwise.
    connections = {
        (dst_system.get_name(), dst_system.get_input_port(dst_index).get_name()):
        (src_system.get_name(), src_system.get_output_port(src_index).get_name())
        for (dst_system, dst_index), (src_system, src_index)
        in loop.diagram.connection_map().items()}
    pose_source = connections[("controller", "measured_pose")]
    if observer_kind == "sliding_mode":
        assert pose_source[1] != "pose_estimate"
    else:
        assert pose_source == ("observer", "pose_estimate")
    # The observer is told the lagged thrust; the fault injector receives it too.
    assert connections[("observer", "thrust_command")] == ("thruster_dynamics", "thrust")
    assert connections[("faults", "commanded_thrust")] == ("thruster_dynamics", "thrust")
    assert connections[("hedge", "unallocated_force")][0] == "undelivered_force"


def test_the_hedge_sees_saturation_and_lag_together():
    # unallocated_force + B (command - thrust): with the thrusters at rest and the command held,
    # what reaches the hedge is B times the whole command plus what saturation cut.
    scenario = _sensing_scenario("multirate_sliding_mode", block_implementation="python")
    loop = build_closed_loop(scenario)
    context = loop.diagram.CreateDefaultContext()
    loop.set_initial_conditions(context)
    allocation_context = loop.allocation.GetMyContextFromRoot(context)
    command = loop.allocation.GetOutputPort("thrust_command").Eval(allocation_context)
    unallocated = loop.allocation.GetOutputPort("unallocated_force").Eval(allocation_context)
    dynamics_context = loop.thruster_dynamics.GetMyContextFromRoot(context)
    thrust = loop.thruster_dynamics.GetOutputPort("thrust").Eval(dynamics_context)
    hedge_input = loop.hedge.GetInputPort("unallocated_force").Eval(
        loop.hedge.GetMyContextFromRoot(context))
    B = np.asarray(scenario.vehicle.thruster_matrix_array())
    np.testing.assert_allclose(hedge_input, unallocated + B @ (command - thrust), atol=1e-12)


def test_the_thruster_lag_costs_the_integrator_few_steps():
    # The lag's state is the thrust as a fraction of a full-thrust unit, so Drake's error
    # control holds it like the plant's metres: a run with the lag takes about the steps of one
    # without (held in newtons it took 2.8 times as many on this preset).
    import dataclasses
    from auv_drake.simulation.run import run_scenario
    from auv_drake.simulation.scenario import load_scenario
    scenario = load_scenario(os.path.join(os.path.dirname(__file__), "..", "diagrams",
                                          "scenarios", "acoustic_10hz.yaml"))
    scenario.duration = 3.0
    steps = {}
    for lag in (True, False):
        run = dataclasses.replace(scenario, thruster_dynamics=dataclasses.replace(
            scenario.thruster_dynamics, enabled=lag))
        steps[lag] = run_scenario(run, stream=None).metrics["integrator"]["steps_taken"]
    assert steps[True] <= 1.1 * steps[False], steps


def test_a_sampled_estimator_needs_both_pose_channels():
    scenario = paper_scenario()
    scenario.observer_kind = "ekf"
    with pytest.raises(ValueError, match="pose_sensors.position.enabled"):
        build_closed_loop(scenario)


def _edges(diagram):
    """The diagram's connections as (source, output port, destination, input port) names,
    leaving out the loggers and the batch's monitor (what only a batch adds)."""
    edges = set()
    for (destination, input_index), (source, output_index) in diagram.connection_map().items():
        if destination.get_name().startswith("log_") or "monitor" in (
                source.get_name(), destination.get_name()):
            continue
        edges.add((source.get_name(), source.get_output_port(output_index).get_name(),
                   destination.get_name(), destination.get_input_port(input_index).get_name()))
    return edges


@pytest.mark.parametrize("variation", ["paper", "lag_shortfall", "feedforward"])
def test_a_batch_is_the_single_runs_wiring_with_the_batchs_blocks(variation):
    # One wiring for N >= 1 (build_loop): a batch of one and the single run connect the same
    # ports of the same blocks; the batch only adds its monitor.
    import dataclasses
    from auv_drake.simulation.batch import build_batch
    from auv_drake.simulation.scenario import load_scenario
    scenario = paper_scenario()
    if variation == "lag_shortfall":
        scenario = dataclasses.replace(scenario, thruster_dynamics=dataclasses.replace(
            scenario.thruster_dynamics, enabled=True, hedge_lag_shortfall=True))
    elif variation == "feedforward":
        scenario = load_scenario(os.path.join(os.path.dirname(__file__), "..", "diagrams",
                                              "scenarios", "acoustic_10hz.yaml"))
        scenario = dataclasses.replace(scenario, estimator_force_feedforward="disturbance")
    single = build_closed_loop(scenario)
    batch = build_batch([scenario])
    assert single.monitor is None and batch.monitor is not None
    assert _edges(single.diagram) == _edges(batch.diagram)
    if variation != "feedforward":  # (with sensors N > 1 holds the pose in one Selector)
        two = build_batch([scenario, dataclasses.replace(scenario, seed=1)])
        assert _edges(two.diagram) == _edges(batch.diagram)  # and for N = 2
