"""Wiring: the paper's closed loop in one DiagramBuilder (open-loop rigs: ``auv_drake.simulation.rigs``).

The closed loop, with the paper's signal names::

    path --desired--> reference model --reference--> controller --generalized_force--> allocation
    allocation --thrust_command--> fault injector --delivered_thrust--> plant
    allocation --thrust_command--> observer      (the observer is not told about faults)
    allocation --unallocated_force--> hedge --hedge_acceleration--> reference model   (Sec. IV)
    plant --pose--> observer, controller, hedge
    observer --world_velocity_estimate--> controller
    controller --unknown_dynamics_estimate (F_hat)--> observer
    current --current--> plant

Every output of the controller comes from its discrete state and no observer or plant output has
direct feedthrough, so the loop has no algebraic loop (``tests/test_diagram.py`` checks each edge).

Variations a scenario selects (the paper's case uses none of them, and is wired exactly as above):

- ``controller_kind``: a baseline of ``auv_drake.blocks.baselines`` in the controller slot (same ports,
  sampled, no feedthrough); the computed-torque bound also reads ``plant --unknown_dynamics-->``.
- ``controller_velocity_source``: the controller's ``world_velocity_estimate`` input from the
  observer (the paper), a ``VelocitySensor`` on ``plant --world_velocity-->``, or the plant's true
  velocity (with the true pose: the oracle).
- ``pose_sensors``: ``plant --pose--> PositionSensor, HeadingSensor`` (``auv_drake.blocks.pose_sensor``:
  each channel with its clock, latency, noise, dropouts and outliers, timestamped). The paper's
  continuous observer then reads the held ``[x, y, psi]`` (a Multiplexer of the two channels); a
  sampled estimator (``observer_kind`` "multirate_sliding_mode" or "ekf") reads the channels'
  ``*_measurement``, ``*_time`` and ``*_count`` ports.
- ``controller_pose_source``: the controller and hedge read the held measured pose (the exact pose
  without sensors) or the observer's ``pose_estimate``.
- ``thruster_dynamics.enabled``: ``allocation --thrust_command--> ThrusterDynamics --thrust-->
  fault injector``, and the hedge reads ``unallocated_force + B thrust_shortfall`` (what the
  thrusters could not deliver, saturation and lag together; only ``unallocated_force`` with
  ``thruster_dynamics.hedge_lag_shortfall: false``).
- ``estimator_force_feedforward`` ("disturbance" or "model"): ``controller --generalized_force-->
  Adder <-- -1 x ekf --disturbance_force_estimate (or model_force_estimate)-->``, the sum into the
  allocation (the EKF's force outputs come from its state: no algebraic loop); logged as
  ``feedforward_force``.
- ``current.turning``: ``current source --> CurrentDirectionTurn --current--> plant``.
- ``effectiveness_estimator.enabled``: ``ThrusterEffectivenessEstimator`` reads what the observer
  is told (``thrust_command``, or the thruster dynamics' ``thrust``), the controller's pose and the
  observer's ``world_velocity_estimate`` (its velocity comes from the pose's differences unless its
  ``velocity_source`` is "observer"); its ``effectiveness_estimate``, ``fault_flags`` and
  ``effectiveness_uncertainty`` are logged. ``allocation_kind: fault_aware`` puts a
  ``FaultAwareAllocation`` in the allocation slot, fed ``effectiveness_estimate`` (never traced);
  ``observer_uses_estimated_effectiveness`` feeds the observer the estimator's
  ``estimated_delivered_thrust`` ((1 - k_hat) u) instead of the command.
- ``ekf.estimate_thruster_loss`` (``observer_kind: ekf``): the EKF's ``effectiveness_estimate``
  is logged (as ``observer_effectiveness_estimate`` beside the estimator's) and, without the
  estimator, feeds a ``fault_aware`` allocation.

One wiring for N >= 1 vehicles: ``build_loop`` builds the loop of a single run
(``build_closed_loop``: traced blocks, C++ LinearSystems, loggers) and of a batch
(``simulation.batch.build_batch``: the per-vehicle current and reference model, a
``BatchRunMonitor`` and its ``active`` flags); they differ in the blocks chosen, not the wiring.

Any block can be swapped for another Drake system with the same port names
(``build_closed_loop(..., block_replacements={"observer": make_my_observer})``; see
``simulation.replacements``: ``CLOSED_LOOP_BLOCK_PORTS``, the ports each slot must have, and
the checks of a replacement).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Dict, List, Mapping, Optional

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, System
from pydrake.systems.primitives import Adder, Gain, LogVectorOutput, MatrixGain, VectorLogSink

from auv_drake.blocks.allocation import ThrusterAllocation
from auv_drake.blocks.baselines import ComputedTorqueController, LqrController, PidController
from auv_drake.blocks.controller import AdaptiveRnnController
from auv_drake.blocks.ekf import ExtendedKalmanFilter
from auv_drake.blocks.current import (
    ConstantCurrentConfig,
    CurrentDirectionTurn,
    OceanCurrent,
    make_current_source,
)
from auv_drake.blocks.fault_aware_allocation import FaultAwareAllocation
from auv_drake.blocks.faults import ThrusterFaultInjector
from auv_drake.blocks.thruster_effectiveness import ThrusterEffectivenessEstimator
from auv_drake.blocks.multirate_observer import MultiRateSlidingModeObserver
from auv_drake.blocks.observer import SlidingModeObserver
from auv_drake.blocks.paths import make_path
from auv_drake.blocks.plant import OdinPlant
from auv_drake.blocks.hedge import HedgeAcceleration
from auv_drake.blocks.reference import ReferenceModel, make_reference_model_linear_system
from auv_drake.simulation.scenario import CurrentScenarioConfig, Scenario, \
    replaced_blocks_refusal
from auv_drake.blocks.pose_sensor import (
    MEASUREMENT_INPUTS,
    HeadingSensor,
    PositionSensor,
    add_measured_pose,
    add_pose_sensors,
)
from auv_drake.blocks.velocity_sensor import VelocitySensor
from auv_drake.blocks.thruster_dynamics import ThrusterDynamics, thrust_scale_of
from auv_drake.simulation.batch_monitor import BatchRunMonitor
from auv_drake.simulation.metrics import FIX_CHANNELS
from auv_drake.simulation.replacements import (
    CLOSED_LOOP_BLOCK_PORTS,
    check_block_replacements,
    recording,
    replace_block,
    symbolic_block_replacements,
)
from auv_drake.simulation.symbolic_blocks import SymbolicBlock
from auv_drake.model.validation import trusted_configs, untrusted
from auv_drake.simulation.plan import ScenarioPlan, plan

#: Signals logged by every closed-loop run: log name -> (block attribute, output port name).
CLOSED_LOOP_LOGGED_SIGNALS = {
    "state": ("plant", "state"),
    "world_velocity": ("plant", "world_velocity"),
    "desired": ("path", "desired"),
    "reference": ("reference", "reference"),
    "thrust_command": ("allocation", "thrust_command"),
    "unallocated_force": ("allocation", "unallocated_force"),
    "delivered_thrust": ("faults", "delivered_thrust"),
    "effectiveness_loss": ("faults", "effectiveness_loss"),
    "current": ("current", "current"),
    "world_velocity_estimate": ("observer", "world_velocity_estimate"),
    "unknown_dynamics_estimate": ("controller", "unknown_dynamics_estimate"),
    "sliding_variable": ("controller", "sliding_variable"),
    "generalized_force": ("controller", "generalized_force"),
}


#: Signals logged only when the run has their block (or the observer has the port).
OPTIONAL_LOGGED_SIGNALS = (
    "pose_estimate",
    "position_measurement", "position_time", "position_count",
    "heading_measurement", "heading_time", "heading_count",
    "measured_velocity", "measured_velocity_valid",
    "actuator_thrust",
    "effectiveness_estimate", "effectiveness_uncertainty", "fault_flags",
    "current_estimate", "disturbance_estimate", "feedforward_force",
    "observer_effectiveness_estimate",
)


#: The estimator output each ``Scenario.estimator_force_feedforward`` kind feeds forward.
FEEDFORWARD_PORTS = {"disturbance": "disturbance_force_estimate", "model": "model_force_estimate"}

#: The measurement inputs of a sampled estimator (``auv_drake.blocks.pose_sensor``'s output ports).
MEASUREMENT_PORTS = tuple(MEASUREMENT_INPUTS)

#: The observer slot's ports per ``Scenario.observer_kind`` (what the wiring connects). The
#: estimators' ``pose_estimate`` output is needed when the controller reads the estimate
#: (``Scenario.pose_source()``), and logged whenever the observer has it.
OBSERVER_SLOT_PORTS = {
    "sliding_mode": CLOSED_LOOP_BLOCK_PORTS["observer"],
    "multirate_sliding_mode": (MEASUREMENT_PORTS + ("thrust_command",
                                                    "unknown_dynamics_estimate"),
                               ("world_velocity_estimate",)),
    "ekf": (MEASUREMENT_PORTS + ("thrust_command",), ("world_velocity_estimate",)),
}


@dataclasses.dataclass
class ClosedLoop:
    """The built diagram and handles on each block and logger.

    Each block is a Drake system with the ports of ``CLOSED_LOOP_BLOCK_PORTS``: with
    ``block_implementation: python`` the plant is an ``OdinPlant``, the observer a
    ``SlidingModeObserver``, and so on; with ``symbolic`` (the default) those six continuous-time
    blocks are ``SymbolicBlock``s traced from them; a ``block_replacements`` entry gives whatever
    its function returned. The current is a ``GaussMarkovCurrentLinearSystem`` (or constant),
    the reference a ``ReferenceModelLinearSystem``, the controller of ``controller_kind``.
    """

    diagram: Diagram
    scenario: Scenario
    plant: System
    current: System
    faults: System
    allocation: System
    path: System
    reference: System
    hedge: System
    observer: System
    controller: System
    loggers: Dict[str, VectorLogSink]
    # The sensors and the thruster dynamics, when the scenario has them (None: the plant's
    # signals, or the allocation's command, are wired directly).
    position_sensor: Optional[PositionSensor] = None
    heading_sensor: Optional[HeadingSensor] = None
    velocity_sensor: Optional[VelocitySensor] = None
    thruster_dynamics: Optional[System] = None
    effectiveness_estimator: Optional[System] = None
    # The N scenarios (``build_loop``; ``[scenario]`` for one run), the batch's monitor (None in
    # a single run), the current's turn and the held measured pose's output port (None: no
    # turn; no pose sensor, the plant's pose wired directly).
    scenarios: Optional[List[Scenario]] = None
    monitor: Optional[BatchRunMonitor] = None
    current_turn: Optional[System] = None
    measured_pose: Optional[object] = None

    def plant_state_context(self, root_context):
        """The context whose continuous state is the plant's [x, y, psi, u, v, r] (for a traced
        plant, its state system's: a SymbolicBlock also holds placeholder states)."""
        context = self.plant.GetMyMutableContextFromRoot(root_context)
        if isinstance(self.plant, SymbolicBlock):
            return self.plant.state_context(context)
        return context

    def set_initial_conditions(self, root_context):
        """Vehicles at rest at their scenarios' poses; reference model at that pose at rest
        (docs/paper.md §4); every traced block (``SymbolicBlock``) at its block's default state
        (e.g. the observer's initial estimate)."""
        for block in (self.plant, self.current, self.faults, self.allocation, self.path,
                      self.reference, self.hedge, self.observer, self.controller,
                      self.thruster_dynamics):
            if isinstance(block, SymbolicBlock):
                block.set_default_state(block.GetMyMutableContextFromRoot(root_context))
        scenarios = self.scenarios or [self.scenario]
        pose = np.asarray(self.scenario.initial_pose, dtype=float)
        self.plant_state_context(root_context).SetContinuousState(np.concatenate(
            [np.concatenate([np.asarray(s.initial_pose, dtype=float), np.zeros(3)])
             for s in scenarios]))
        if hasattr(self.reference, "set_initial_pose"):  # a replacement keeps its own default
            self.reference.set_initial_pose(
                self.reference.GetMyMutableContextFromRoot(root_context), pose)


def add_current(builder: DiagramBuilder, config: CurrentScenarioConfig, replace=None):
    """Add the scenario's ocean current; returns the block with output port "current".

    ``replace``: called with the current source, returns the system to add in its place (the turn
    of ``config.turning``, if enabled, then applies to the replacement's current)."""
    if config.kind == "gauss_markov":
        block = make_current_source(config.gauss_markov)
    elif config.kind == "constant":
        block = make_current_source(ConstantCurrentConfig(list(config.constant_velocity)))
    else:
        block = make_current_source(None)
    if replace is not None:
        block = replace(block)
    if config.turning.enabled:
        # The source, then the turn of its direction (CurrentTurningConfig); the turn is "current".
        block.set_name("current_source")
        source = builder.AddSystem(block)
        turn = builder.AddNamedSystem("current", CurrentDirectionTurn(config.turning))
        builder.Connect(current_output_port(source), turn.GetInputPort("current"))
        return turn
    block.set_name("current")
    return builder.AddSystem(block)


def current_output_port(block):
    """The "current" output (3, world, m/s) of the block ``add_current`` made."""
    return block.GetOutputPort("current")


def make_controller(scenario: Scenario, controller_config=None):
    """The controller of ``scenario.controller_kind`` (not yet added to a builder).

    ``controller_config``: the seeded AdaptiveRnnControllerConfig (``seeded_controller``), or
    a list of N (one per vehicle).
    """
    kind = scenario.controller_kind
    vehicle = scenario.vehicle
    if kind in ("adaptive_rnn", "rnn_measured_velocity"):
        if controller_config is None:
            controller_config = scenario.seeded_controller()
        return AdaptiveRnnController(vehicle, controller_config)
    if kind == "pid":
        return PidController(vehicle, scenario.baselines.pid)
    if kind == "computed_torque":
        return ComputedTorqueController(vehicle, scenario.baselines.computed_torque,
                                        faults=list(scenario.faults),
                                        thrust_limits=scenario.allocation.thrust_limits,
                                        reverse_thrust_limits=(
                                            scenario.allocation.reverse_thrust_limits))
    if kind == "lqr":
        return LqrController(vehicle, scenario.baselines.lqr)
    raise ValueError(f"scenario.controller_kind {kind!r} is not a known controller")


def make_observer(scenario: Scenario, batch_size: int = 1, ekf_config=None):
    """The estimator of ``scenario.observer_kind`` (not yet added to a builder), for
    ``batch_size`` vehicles (the sliding-mode observer and the EKF; ``ekf_config``: the EKF's
    config, ``scenario.ekf_config()`` by default)."""
    kind = scenario.observer_kind
    if kind == "sliding_mode":
        return SlidingModeObserver(scenario.vehicle, scenario.observer, batch_size=batch_size)
    if kind == "multirate_sliding_mode":
        return MultiRateSlidingModeObserver(scenario.vehicle, scenario.multirate_observer)
    if kind == "ekf":
        return ExtendedKalmanFilter(scenario.vehicle, ekf_config or scenario.ekf_config(),
                                    batch_size=batch_size)
    raise ValueError(f"scenario.observer_kind {kind!r} is not a known estimator")


def build_closed_loop(scenario: Scenario, visualization: Optional[Callable] = None,
                      block_replacements: Optional[Mapping[str, Callable]] = None) -> ClosedLoop:
    """Build the paper's closed loop for ``scenario`` (a Scenario, validated here, or its
    ``ScenarioPlan``, not validated again); loggers on every signal of the log format
    (``build_loop`` of one vehicle, as a single run builds it).

    ``visualization``: ``f(builder, blocks, scenario)``, called before the diagram is built to
    add systems that draw the loop (``blocks``: the blocks by name, each with its named ports),
    such as ``auv_drake.viewer.live.closed_loop_visualization(meshcat)``; None adds nothing (no
    SceneGraph, no server: analysis and campaigns pay nothing for visualisation).
    ``block_replacements``: block name -> callable taking the default block (built from the
    scenario) and returning the Drake system to use instead, with the ports of
    ``CLOSED_LOOP_BLOCK_PORTS`` (e.g. a wrapped, traced or rewritten block). Checked before
    anything is built; a replacement without a needed port raises ValueError naming it.
    """
    scenario_plan = plan(scenario)  # validated once (a plan: not again)
    scenario = scenario_plan.scenario
    check_block_replacements(block_replacements)
    missing = [name for name in scenario.replaced_blocks if name not in (block_replacements or {})]
    if missing:
        raise ValueError(replaced_blocks_refusal(
            dataclasses.replace(scenario, replaced_blocks={
                name: scenario.replaced_blocks[name] for name in missing}),
            f"scenario {scenario.name!r}"))
    replaced = {}  # what the caller's replacements returned, for scenario.replaced_blocks
    with trusted_configs():  # the plan's configs; a caller's replacement still validates its own
        loop = build_loop(scenario_plan, visualization=visualization, block_replacements={
            name: recording(name, untrusted(replace), replaced)
            for name, replace in (block_replacements or {}).items()})
    if replaced:
        loop.scenario = dataclasses.replace(scenario, replaced_blocks=replaced)
        loop.scenarios = [loop.scenario]
    return loop


def _add_current(builder: DiagramBuilder, scenarios, batch: bool, replace):
    """The current of ``scenarios``: ``(current, plant_current, current_turn)``, the source
    block, the block whose "current" the plant reads (and the log records) and the turn (None
    without one). One run: ``add_current`` (C++ LinearSystem; with a turn, that turn is
    "current" and the source "current_source"). A batch: ``OceanCurrent`` of every vehicle
    (with its ``active`` input), then a ``CurrentDirectionTurn`` ("current_turn") if any
    vehicle's current turns."""
    if not batch:
        current = add_current(builder, scenarios[0].seeded_current(), replace=replace)
        turn = current if scenarios[0].current.turning.enabled else None
        return current, current, turn
    configs = []
    for scenario in scenarios:
        config = scenario.seeded_current()
        configs.append(config.gauss_markov if config.kind == "gauss_markov" else
                       ConstantCurrentConfig(list(config.constant_velocity))
                       if config.kind == "constant" else None)
    current = builder.AddNamedSystem("current", OceanCurrent(
        configs, duration=scenarios[0].duration, active_input=True))
    if not any(s.current.turning.enabled for s in scenarios):
        return current, current, None
    turn = builder.AddNamedSystem("current_turn", CurrentDirectionTurn(
        [s.current.turning for s in scenarios]))
    builder.Connect(current.GetOutputPort("current"), turn.GetInputPort("current"))
    return current, turn, turn


def _one_or_each(values: list):
    """The one vehicle's value (N = 1) or the list of the N vehicles' (a block's per-vehicle
    argument)."""
    return values[0] if len(values) == 1 else list(values)


def build_loop(scenarios, *, batch: bool = False, visualization: Optional[Callable] = None,
               block_replacements: Optional[Mapping[str, Callable]] = None,
               keep_logs: bool = True, log_period: Optional[float] = None,
               limits=None) -> ClosedLoop:
    """The closed loop of a ``ScenarioPlan`` of N >= 1 vehicles (``build_closed_loop`` and
    ``simulation.batch.build_batch`` make the plan), every block N wide; the pose and velocity
    sources and the EKF's config are the plan's.

    The wiring is the same for every N; what ``batch`` chooses is blocks. ``batch`` False (one
    vehicle, the single run): the current and reference model are C++ LinearSystems, the
    continuous blocks traced (``block_implementation: symbolic``), ``block_replacements``
    applied, and ``visualization`` called. ``batch`` True: the per-vehicle current and
    reference model (``OceanCurrent``, ``ReferenceModel``), and a ``BatchRunMonitor``
    ("monitor", ``limits``: a ``DivergenceLimits``) that samples the signals, accumulates the
    metrics and drives every stateful block's ``active`` input. ``keep_logs``: loggers (at
    ``log_period``, the scenario's by default) on every signal of the log format.
    """
    if not isinstance(scenarios, ScenarioPlan):
        raise TypeError(f"build_loop takes a ScenarioPlan (simulation.plan.plan), got "
                        f"{type(scenarios).__name__}")
    scenario_plan, scenarios = scenarios, list(scenarios.scenarios)
    first = scenarios[0]
    N = len(scenarios)
    if not batch and N != 1:
        raise ValueError(f"build_loop: a single run has one vehicle, got {N} scenarios")
    block_replacements = dict(block_replacements or {})
    vehicle = first.vehicle
    sampled_observer = first.observer_kind != "sliding_mode"
    # The controller first: whether it reads the plant's unknown_dynamics decides what a traced
    # plant must output.
    controller_block = replace_block(
        "controller", make_controller(first, _one_or_each(
            [s.seeded_controller() for s in scenarios])), block_replacements)
    if not batch and first.block_implementation == "symbolic":
        traced = symbolic_block_replacements(
            plant_unknown_dynamics=controller_block.HasInputPort("unknown_dynamics"),
            trace_observer=not sampled_observer)
        if first.allocation_kind == "fault_aware":
            del traced["allocation"]  # a QP per sample: not traced (a user's replacement stays)
        block_replacements = {**traced, **block_replacements}
    builder = DiagramBuilder()

    def add(name, default, ports=None):
        block = (default if name == "controller"
                 else replace_block(name, default, block_replacements, ports))
        block.set_name(name)
        return builder.AddSystem(block)

    plant = add("plant", OdinPlant(vehicle, batch_size=N, active_input=True if batch else None))
    current, plant_current, current_turn = _add_current(
        builder, scenarios, batch, replace=lambda source: replace_block(
            "current", source, block_replacements))
    faults = add("faults", ThrusterFaultInjector(_one_or_each([list(s.faults)
                                                                for s in scenarios]),
                                                 vehicle.num_thrusters(),
                                                 deadband=vehicle.thruster_deadbands()))
    if first.allocation_kind == "fault_aware":
        allocation = add("allocation", FaultAwareAllocation(
            vehicle, first.allocation, first.fault_aware_allocation, batch_size=N))
    else:
        allocation = add("allocation", ThrusterAllocation(vehicle, first.allocation,
                                                          batch_size=N))
    path = add("path", make_path(_one_or_each([s.path for s in scenarios])))
    if batch:
        reference = add("reference", ReferenceModel(
            first.reference, [s.initial_pose for s in scenarios], active_input=True))
    else:
        reference = add("reference", make_reference_model_linear_system(
            first.reference, initial_pose=first.initial_pose))
    hedge = add("hedge", HedgeAcceleration(vehicle, batch_size=N))
    observer_inputs, observer_outputs = OBSERVER_SLOT_PORTS[first.observer_kind]
    if scenario_plan.pose_source == "estimate":  # the controller reads the estimated pose
        observer_outputs = tuple(observer_outputs) + ("pose_estimate",)
    if first.estimator_force_feedforward != "none":  # the allocation reads its force
        observer_outputs = tuple(observer_outputs) + (FEEDFORWARD_PORTS[
            first.estimator_force_feedforward],)
    if first.allocation_kind == "fault_aware" and not first.effectiveness_estimator.enabled:
        observer_outputs = tuple(observer_outputs) + ("effectiveness_estimate",)  # EKF's losses
    observer = add("observer", make_observer(first, batch_size=N, ekf_config=scenario_plan.ekf),
                   (observer_inputs, observer_outputs))
    controller = add("controller", controller_block)
    thruster_dynamics = None
    if first.thruster_dynamics.enabled:
        allocation_config = first.allocation
        thruster_dynamics = add("thruster_dynamics", ThrusterDynamics(
            first.thruster_dynamics, num_thrusters=len(allocation_config.thrust_limits),
            batch_size=N, thrust_scale=thrust_scale_of(
                allocation_config.upper_limits(), allocation_config.lower_limits())))

    connect = builder.Connect
    # The pose sensors (position and heading channels), when the scenario has them; the held
    # [x, y, psi] of their latest measurements is the "measured" pose (exact without sensors).
    position_sensor, heading_sensor = add_pose_sensors(
        builder, plant.GetOutputPort("pose"), first.pose_sensors,
        seed=_one_or_each([s.seed for s in scenarios]))
    measured_pose_port = add_measured_pose(builder, plant.GetOutputPort("pose"),
                                           position_sensor, heading_sensor, batch_size=N)
    if sampled_observer:
        for sensor in (position_sensor, heading_sensor):
            for port_name in MEASUREMENT_PORTS:
                if sensor is not None and sensor.HasOutputPort(port_name):
                    connect(sensor.GetOutputPort(port_name), observer.GetInputPort(port_name))
    else:
        connect(measured_pose_port, observer.GetInputPort("measured_pose"))
    # The controller's (and hedge's) pose: the measured pose or the observer's estimate.
    pose_port = (observer.GetOutputPort("pose_estimate")
                 if scenario_plan.pose_source == "estimate"
                 else measured_pose_port)
    # The controller's velocity: the observer's estimate (the paper), a velocity sensor, or the
    # truth (then the true pose as well: the oracle of the computed-torque bound).
    controller_pose_port = pose_port
    velocity_sensor = None
    velocity_source = scenario_plan.velocity_source
    if velocity_source == "observer":
        velocity_port = observer.GetOutputPort("world_velocity_estimate")
    elif velocity_source == "sensor":
        velocity_sensor = builder.AddNamedSystem(
            "velocity_sensor", VelocitySensor(first.velocity_sensor, seed=first.seed))
        connect(plant.GetOutputPort("world_velocity"),
                velocity_sensor.GetInputPort("world_velocity"))
        velocity_port = velocity_sensor.GetOutputPort("measured_velocity")
    else:
        velocity_port = plant.GetOutputPort("world_velocity")
        controller_pose_port = plant.GetOutputPort("pose")
    if controller.HasInputPort("unknown_dynamics"):
        connect(plant.GetOutputPort("unknown_dynamics"),
                controller.GetInputPort("unknown_dynamics"))
    connect(path.GetOutputPort("desired"), reference.GetInputPort("desired"))
    connect(reference.GetOutputPort("reference"), controller.GetInputPort("reference"))
    connect(controller_pose_port, controller.GetInputPort("measured_pose"))
    connect(pose_port, hedge.GetInputPort("pose"))
    connect(velocity_port, controller.GetInputPort("world_velocity_estimate"))
    feedforward_port = None
    if first.estimator_force_feedforward == "none":
        connect(controller.GetOutputPort("generalized_force"),
                allocation.GetInputPort("generalized_force"))
    else:
        # tau - F_ff: the controller's force less the EKF's estimate of the forces its nominal
        # model lacks ("disturbance") or of all non-thrust forces ("model").
        feedforward_port = observer.GetOutputPort(
            FEEDFORWARD_PORTS[first.estimator_force_feedforward])
        negate = builder.AddNamedSystem("feedforward_negation", Gain(-1.0, 3 * N))
        total = builder.AddNamedSystem("feedforward_sum", Adder(2, 3 * N))
        connect(feedforward_port, negate.get_input_port())
        connect(controller.GetOutputPort("generalized_force"), total.get_input_port(0))
        connect(negate.get_output_port(), total.get_input_port(1))
        connect(total.get_output_port(), allocation.GetInputPort("generalized_force"))
    if observer.HasInputPort("unknown_dynamics_estimate"):
        connect(controller.GetOutputPort("unknown_dynamics_estimate"),
                observer.GetInputPort("unknown_dynamics_estimate"))
    # The observer is told the thrust before any fault: the command, or with thruster dynamics
    # what the modelled lag and rate limit make of it (it is never told about faults).
    told_thrust_port = (allocation.GetOutputPort("thrust_command") if thruster_dynamics is None
                        else thruster_dynamics.GetOutputPort("thrust"))
    effectiveness_estimator = None
    if first.effectiveness_estimator.enabled:
        # The estimator reads what the observer would be told, the controller's pose and the
        # observer's velocity estimate; its outputs are all discrete state (no loop).
        effectiveness_estimator = builder.AddNamedSystem(
            "effectiveness_estimator", ThrusterEffectivenessEstimator(
                vehicle, first.effectiveness_estimator, batch_size=N))
        connect(told_thrust_port, effectiveness_estimator.GetInputPort("thrust_command"))
        connect(pose_port, effectiveness_estimator.GetInputPort("pose"))
        connect(observer.GetOutputPort("world_velocity_estimate"),
                effectiveness_estimator.GetInputPort("world_velocity_estimate"))
        if first.allocation_kind == "fault_aware":
            connect(effectiveness_estimator.GetOutputPort("effectiveness_estimate"),
                    allocation.GetInputPort("effectiveness_estimate"))
        if first.observer_uses_estimated_effectiveness:
            told_thrust_port = effectiveness_estimator.GetOutputPort(
                "estimated_delivered_thrust")
    if first.allocation_kind == "fault_aware" and effectiveness_estimator is None:
        # The EKF's loss states (ekf.estimate_thruster_loss; from state, so no loop).
        connect(observer.GetOutputPort("effectiveness_estimate"),
                allocation.GetInputPort("effectiveness_estimate"))
    connect(told_thrust_port, observer.GetInputPort("thrust_command"))
    if thruster_dynamics is None:
        connect(allocation.GetOutputPort("thrust_command"),
                faults.GetInputPort("commanded_thrust"))
        connect(allocation.GetOutputPort("unallocated_force"),
                hedge.GetInputPort("unallocated_force"))
    elif not first.thruster_dynamics.hedge_lag_shortfall:
        # The hedge sees only what saturation cut (ThrusterDynamicsConfig.hedge_lag_shortfall).
        connect(allocation.GetOutputPort("thrust_command"),
                thruster_dynamics.GetInputPort("commanded_thrust"))
        connect(thruster_dynamics.GetOutputPort("thrust"),
                faults.GetInputPort("commanded_thrust"))
        connect(allocation.GetOutputPort("unallocated_force"),
                hedge.GetInputPort("unallocated_force"))
    else:
        connect(allocation.GetOutputPort("thrust_command"),
                thruster_dynamics.GetInputPort("commanded_thrust"))
        connect(thruster_dynamics.GetOutputPort("thrust"),
                faults.GetInputPort("commanded_thrust"))
        # The hedge sees what the thrusters could not deliver: what saturation cut,
        # tau - B sat(u), plus what the lag and rate limit held back, B (sat(u) - thrust)
        # (each vehicle's B: block diagonal for N).
        lag_force = builder.AddNamedSystem("thrust_shortfall_force", MatrixGain(
            np.kron(np.eye(N), vehicle.thruster_matrix_array())))
        undelivered = builder.AddNamedSystem("undelivered_force", Adder(2, 3 * N))
        connect(thruster_dynamics.GetOutputPort("thrust_shortfall"), lag_force.get_input_port())
        connect(allocation.GetOutputPort("unallocated_force"), undelivered.get_input_port(0))
        connect(lag_force.get_output_port(), undelivered.get_input_port(1))
        connect(undelivered.get_output_port(), hedge.GetInputPort("unallocated_force"))
    connect(hedge.GetOutputPort("hedge_acceleration"),
            reference.GetInputPort("hedge_acceleration"))
    connect(faults.GetOutputPort("delivered_thrust"), plant.GetInputPort("thrust"))
    connect(current_output_port(plant_current), plant.GetInputPort("current"))

    blocks = dict(plant=plant, current=current, faults=faults, allocation=allocation, path=path,
                  reference=reference, hedge=hedge, observer=observer, controller=controller)
    # Signals logged only when the scenario has their block.
    optional_ports = {}
    if observer.HasOutputPort("pose_estimate"):
        optional_ports["pose_estimate"] = observer.GetOutputPort("pose_estimate")
    for name in ("current_estimate", "disturbance_estimate"):
        if observer.HasOutputPort(name):
            optional_ports[name] = observer.GetOutputPort(name)
    if feedforward_port is not None:
        optional_ports["feedforward_force"] = feedforward_port
    for name, sensor in (("position", position_sensor), ("heading", heading_sensor)):
        if sensor is not None:
            for what in ("measurement", "time", "count"):
                optional_ports[f"{name}_{what}"] = sensor.GetOutputPort(f"{name}_{what}")
    if velocity_sensor is not None:
        optional_ports["measured_velocity"] = velocity_sensor.GetOutputPort("measured_velocity")
        optional_ports["measured_velocity_valid"] = velocity_sensor.GetOutputPort("valid")
    if thruster_dynamics is not None:
        optional_ports["actuator_thrust"] = thruster_dynamics.GetOutputPort("thrust")
    if effectiveness_estimator is not None:
        for name in ("effectiveness_estimate", "effectiveness_uncertainty", "fault_flags"):
            optional_ports[name] = effectiveness_estimator.GetOutputPort(name)
    if observer.HasOutputPort("effectiveness_estimate"):
        # The EKF's loss states (ekf.estimate_thruster_loss): under the estimator's log name
        # unless the effectiveness estimator has it.
        optional_ports["observer_effectiveness_estimate" if effectiveness_estimator is not None
                       else "effectiveness_estimate"] = observer.GetOutputPort(
                           "effectiveness_estimate")
    monitor = None
    if batch:
        monitor = _add_monitor(builder, first, N, limits, dict(
            blocks, current_turn=current_turn, position_sensor=position_sensor,
            heading_sensor=heading_sensor, effectiveness_estimator=effectiveness_estimator,
            thruster_dynamics=thruster_dynamics), optional_ports)
    loggers = {}
    if keep_logs:
        logged = {}
        for log_name, (block_name, port_name) in CLOSED_LOOP_LOGGED_SIGNALS.items():
            block = plant_current if block_name == "current" else blocks[block_name]
            logged[log_name] = block.GetOutputPort(port_name)
        logged.update(optional_ports)
        # A single run's metrics come from its log: never decimated (its samples are capped).
        period = log_period or (decimated_log_period(
            first, sum(port.size() for port in logged.values())) if batch else first.log_period)
        for log_name, port in logged.items():
            loggers[log_name] = LogVectorOutput(port, builder, period)
            loggers[log_name].set_name(f"log_{log_name}")

    if visualization is not None:
        visualization(builder, blocks, first)

    diagram = builder.Build()
    diagram.set_name(f"batch_of_{N}" if batch else f"closed_loop_{first.name}")
    return ClosedLoop(diagram=diagram, scenario=first, scenarios=scenarios, loggers=loggers,
                      position_sensor=position_sensor, heading_sensor=heading_sensor,
                      velocity_sensor=velocity_sensor, thruster_dynamics=thruster_dynamics,
                      effectiveness_estimator=effectiveness_estimator, monitor=monitor,
                      current_turn=current_turn,
                      measured_pose=(None if position_sensor is None and heading_sensor is None
                                     else measured_pose_port),
                      **blocks)


#: The most floats the loggers of one loop keep (400 MB): a larger batch's logs are decimated.
MAX_LOGGED_FLOATS = 50_000_000


def decimated_log_period(scenario: Scenario, floats_per_sample: int) -> float:
    """The loggers' period: ``scenario.log_period``, or the smallest whole multiple of it at
    which ``duration / period`` samples of ``floats_per_sample`` (every vehicle's signals
    together) fit in ``MAX_LOGGED_FLOATS``."""
    samples = scenario.duration / scenario.log_period + 1
    return scenario.log_period * max(1, math.ceil(samples * floats_per_sample
                                                  / MAX_LOGGED_FLOATS))


def _add_monitor(builder: DiagramBuilder, first: Scenario, N: int, limits, blocks: dict,
                 optional_ports: dict) -> BatchRunMonitor:
    """The ``BatchRunMonitor`` of a batch of N vehicles of ``first``'s structure, fed the
    logged signals its metrics take, its ``active`` flags driving every block's ``active``."""
    estimates = tuple(name for name in ("effectiveness_estimate",
                                        "observer_effectiveness_estimate")
                      if name in optional_ports)
    channels = [channel for channel in FIX_CHANNELS if blocks[f"{channel}_sensor"] is not None]
    estimator = blocks["effectiveness_estimator"]
    monitor = builder.AddNamedSystem("monitor", BatchRunMonitor(
        N, first.log_period, first.allocation.thrust_limits, limits,
        pose_estimate=bool(channels), effectiveness_estimates=estimates,
        fault_flags=estimator is not None, fix_channels=channels,
        reverse_thrust_limits=first.allocation.reverse_thrust_limits))
    connect = builder.Connect
    for block in blocks.values():
        if block is not None and block.HasInputPort("active"):  # N = 1: the single ports
            connect(monitor.GetOutputPort("active"), block.GetInputPort("active"))
    for block_name, name in (("plant", "state"), ("reference", "reference"), ("path", "desired"),
                             ("plant", "world_velocity"), ("observer", "world_velocity_estimate"),
                             ("allocation", "thrust_command"),
                             ("controller", "generalized_force")):
        connect(blocks[block_name].GetOutputPort(name), monitor.GetInputPort(name))
    wanted = [f"{channel}_count" for channel in channels] + list(estimates) + (
        ["pose_estimate"] if channels else []) + (["fault_flags"] if estimator is not None else [])
    for name in wanted:
        connect(optional_ports[name], monitor.GetInputPort(name))
    if estimates:
        connect(blocks["faults"].GetOutputPort("effectiveness_loss"),
                monitor.GetInputPort("effectiveness_loss"))
    return monitor
