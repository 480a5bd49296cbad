"""Simulate a batch of scenarios as one Drake diagram carrying N vehicles.

A campaign is bound by the cost of each block evaluation (a Python or pybind11 call), not by
arithmetic on a vehicle's few dozen floats. ``simulate_batch`` builds ONE closed loop whose blocks
(the single run's, built for N vehicles: ``auv_drake.blocks.stacked``) each evaluate all N
vehicles in one call, with the N vehicles'
vectors stacked on every port and state, and the single run's error-controlled integrator
settings. Per vehicle: seed (initial weights, current noise, sensor noise, dropouts and outliers),
current (and its turn), fault schedule, path and initial pose; the rest of the scenario is shared
(``batch_key``).

Wiring (the paper's closed loop, ``auv_drake.simulation.diagram``, N-wide)::

    path -> reference -> controller -> allocation -> faults -> plant;  current -> plant
    allocation (thrust_command) -> observer;  allocation (unallocated_force) -> hedge -> reference
    plant (pose) -> observer, controller, hedge;  observer -> controller;  controller -> observer
    monitor (active) -> plant, current, reference, observer, controller, pose sensors

With pose sensors (``pose_sensors``): plant (pose) -> position_sensor, heading_sensor (the
enabled ones, ``auv_drake.blocks.pose_sensor``) -> measured pose (``add_measured_pose``:
the held [x, y, psi], the exact components of a disabled channel from the plant) -> observer,
controller, hedge (as ``build_closed_loop`` wires the paper's observer with sensors); the
observer's pose_estimate -> monitor (``pose_estimate_mean_abs_error``) and, with
``controller_pose_source: estimate``, -> controller, hedge instead of the measured pose.

and, as the single run, when the scenarios have them::

    current -> current turn -> plant      (any vehicle's current.turning; logged "current")
    allocation (thrust_command) -> thruster dynamics (thrust) -> faults, observer
    thruster dynamics (thrust_shortfall) -> hedge    (hedge_lag_shortfall: B shortfall added)
    monitor (active) -> thruster dynamics
    with observer_kind ekf (``ExtendedKalmanFilter`` N wide in the observer slot): position_sensor,
    heading_sensor (measurements, times, counts), the told thrust -> EKF -> controller (velocity;
    pose with controller_pose_source estimate), monitor (pose_estimate; its loss states, as
    effectiveness_estimate or, beside the estimator, observer_effectiveness_estimate) and, with
    estimator_force_feedforward, controller - EKF force -> allocation; with allocation_kind
    fault_aware and no estimator, the EKF's loss states -> allocation
    with effectiveness_estimator.enabled: allocation (thrust_command), plant (pose), observer
    (velocity) -> effectiveness_estimator -> fault-aware allocation (allocation_kind
    fault_aware), observer (observer_uses_estimated_effectiveness: its (1 - k_hat) u instead
    of the command), monitor (its metrics; with faults' effectiveness_loss)

The ``BatchRunMonitor`` (``auv_drake.simulation.batch_monitor``) samples the logged signals at
``log_period``, accumulates each vehicle's metrics and freezes a vehicle that crosses a
divergence bound; full logs are optional (``keep_logs``).

Scenarios whose blocks have no batch form are refused (``batch_refusal`` names the block).
Differences from the single run: float batch math (not the traced C++ blocks), so numbers agree
to rounding and step-size choice, not bit for bit (the error-controlled integrator sees all N
vehicles' states, and steps end on every vehicle's fault switching times); a divergence is
detected at the next ``log_period`` sample rather than after the step (so its time is up to one
``log_period`` later). The monitor's samples see what the single run's loggers see: Drake
handles the update events of an instant after the publish events that end the step there.
"""

import copy
import dataclasses
import time
from typing import List, Optional, Union

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, Gain, LogVectorOutput

from auv_drake.blocks.allocation import ThrusterAllocation
from auv_drake.blocks.ekf import (
    MAX_BATCH_HISTORY_FLOATS,
    ExtendedKalmanFilter,
    connect_batch_ekf,
    history_floats,
    max_batch_size,
)
from auv_drake.blocks.controller import AdaptiveRnnController
from auv_drake.blocks.current import ConstantCurrentConfig, CurrentDirectionTurn, OceanCurrent
from auv_drake.blocks.fault_aware_allocation import FaultAwareAllocation
from auv_drake.blocks.faults import ThrusterFaultInjector
from auv_drake.blocks.hedge import HedgeAcceleration
from auv_drake.blocks.observer import SlidingModeObserver
from auv_drake.blocks.paths import DesiredPath
from auv_drake.blocks.plant import OdinPlant
from auv_drake.blocks.pose_sensor import HeadingSensor, PositionSensor, add_measured_pose
from auv_drake.blocks.reference import ReferenceModel
from auv_drake.blocks.thruster_dynamics import ThrusterDynamics
from auv_drake.blocks.thruster_effectiveness import ThrusterEffectivenessEstimator
from auv_drake.model.validation import MAX_SEED, check_integer
from auv_drake.simulation.batch_monitor import BatchRunMonitor
from auv_drake.simulation.diagram import FEEDFORWARD_PORTS
from auv_drake.simulation.health import run_health
from auv_drake.simulation.run import MAX_STEP_SLACK, DivergenceLimits, run_settings
from auv_drake.simulation.scenario import NAME_PATTERN, Scenario, check_initial_pose

#: What each closed-loop variation would need that has no batch form: (test, reason).
_REFUSALS = (
    (lambda s: s.controller_kind != "adaptive_rnn",
     lambda s: f"controller_kind {s.controller_kind!r}: its block "
               f"({_CONTROLLER_BLOCKS.get(s.controller_kind, s.controller_kind)}) has no batch "
               f"form (only AdaptiveRnnController)"),
    (lambda s: s.velocity_source() != "observer",
     lambda s: f"the controller's velocity source {s.velocity_source()!r} "
               f"({'VelocitySensor' if s.velocity_source() == 'sensor' else 'the true velocity'})"
               f" has no batch form (only the observer's estimate)"),
    (lambda s: s.observer_kind not in ("sliding_mode", "ekf"),
     lambda s: f"observer_kind {s.observer_kind!r}: its block "
               f"({_OBSERVER_BLOCKS.get(s.observer_kind, s.observer_kind)}) has no batch form"),
    (lambda s: bool(s.replaced_blocks),
     lambda s: f"replaced_blocks {', '.join(s.replaced_blocks)}: a replaced block has no batch "
               f"form (a batch builds only its own blocks)"),
)
_CONTROLLER_BLOCKS = {"pid": "PidController", "computed_torque": "ComputedTorqueController",
                      "lqr": "LqrController", "rnn_measured_velocity": "VelocitySensor"}
_OBSERVER_BLOCKS = {"multirate_sliding_mode": "MultiRateSlidingModeObserver"}


def batch_refusal(scenario: Scenario) -> Optional[str]:
    """Why ``scenario`` cannot go into a batch, naming the block (None: it can)."""
    for refused, reason in _REFUSALS:
        if refused(scenario):
            return reason(scenario)
    return None


#: Scenario fields that may differ within a batch (per-vehicle numbers, or read only afterwards).
PER_VEHICLE_FIELDS = ("name", "description", "seed", "faults", "path", "initial_pose", "current",
                      "health", "block_implementation")


def _frozen(value):
    """A hashable, comparable form of a config value (dataclasses field by field)."""
    if dataclasses.is_dataclass(value):
        return (type(value).__name__,) + tuple(
            (field.name, _frozen(getattr(value, field.name)))
            for field in dataclasses.fields(value))
    if isinstance(value, (list, tuple)):
        return tuple(_frozen(item) for item in value)
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return repr(value)  # Drake configs (SimulatorConfig) print every field


def batch_key(scenario: Scenario):
    """A hashable key: scenarios with equal keys share a structure and may be batched together.

    Every field but ``PER_VEHICLE_FIELDS`` enters the key, and of the current only the
    Gauss-Markov sampling period (one event holds every vehicle's noise sample).
    """
    return tuple((field.name, _frozen(getattr(scenario, field.name)))
                 for field in dataclasses.fields(scenario)
                 if field.name not in PER_VEHICLE_FIELDS) + (
        ("current.gauss_markov.sampling_period", scenario.current.gauss_markov.sampling_period),)


@dataclasses.dataclass
class BatchRunResult:
    """One vehicle's result from :func:`simulate_batch`."""

    # The single run's metrics.json keys of the tracking and effort families (``tracking_metrics``)
    # plus scenario, status ("ok" / "diverged"), message, seed, duration_s, simulated_time_s,
    # sim_wall_time_s (the batch's wall time over N), build_time_s (likewise), real_time_factor,
    # integrator (the batch's), controller_period_s, log_period_s, samples, health,
    # health_reasons, batch_size.
    metrics: dict
    diverged: bool
    # Simulated time of the sample at which the vehicle was found diverged, s (None: it did not).
    divergence_time: Optional[float] = None
    # The signal and what it did, as the single run's DivergenceMonitor words it after "at t =
    # ... s: " (the whole sentence is metrics["message"]); None: ok.
    divergence_reason: Optional[str] = None
    # With keep_logs: the single run's log arrays for this vehicle (None otherwise).
    log: Optional[dict] = None


@dataclasses.dataclass
class BatchLoop:
    """The built batch diagram and its blocks (``build_batch``)."""

    diagram: object
    scenarios: List[Scenario]
    plant: OdinPlant
    current: OceanCurrent
    faults: ThrusterFaultInjector
    allocation: Union[ThrusterAllocation, FaultAwareAllocation]
    path: DesiredPath
    reference: ReferenceModel
    hedge: HedgeAcceleration
    observer: object  # SlidingModeObserver, or ExtendedKalmanFilter (observer_kind ekf)
    controller: AdaptiveRnnController
    monitor: BatchRunMonitor
    loggers: dict
    # The turn of the currents when any vehicle's current turns (its output is the plant's and
    # the logged "current"); the thruster dynamics when the scenarios have them. None: absent.
    current_turn: Optional[CurrentDirectionTurn] = None
    thruster_dynamics: Optional[ThrusterDynamics] = None
    # The pose sensors' channels (None: no such channel) and the held measured pose's output
    # port (add_measured_pose; None without sensors: the plant's pose is wired directly).
    position_sensor: Optional[PositionSensor] = None
    heading_sensor: Optional[HeadingSensor] = None
    measured_pose: Optional[object] = None
    # With effectiveness_estimator.enabled (None otherwise).
    effectiveness_estimator: Optional[ThrusterEffectivenessEstimator] = None


def _same(a, b) -> bool:
    """Field equality of two config values (Drake configs, which compare by identity, by their
    printed fields)."""
    if dataclasses.is_dataclass(a) or isinstance(a, (list, tuple, str, int, float, bool)):
        return a == b
    return repr(a) == repr(b)


def _difference(a, b, name: str) -> Optional[str]:
    """The dotted name of the first field in which config values ``a`` and ``b`` differ (``name``
    itself for unequal non-dataclass values), or None if they are equal."""
    if dataclasses.is_dataclass(a) and type(a) is type(b):
        for field in dataclasses.fields(a):
            found = _difference(getattr(a, field.name), getattr(b, field.name),
                                f"{name}.{field.name}")
            if found is not None:
                return found
        return None
    return None if _same(a, b) else name


def _structure_difference(scenario: Scenario, first: Scenario) -> Optional[str]:
    """The first shared field (dotted) in which ``scenario`` differs from ``first``, None when
    ``batch_key(scenario) == batch_key(first)`` (compared field by field: cheaper)."""
    for field in dataclasses.fields(scenario):
        if field.name in PER_VEHICLE_FIELDS:
            continue
        found = _difference(getattr(scenario, field.name), getattr(first, field.name),
                            field.name)
        if found is not None:
            return found
    if (scenario.current.gauss_markov.sampling_period
            != first.current.gauss_markov.sampling_period):
        return "current.gauss_markov.sampling_period"
    return None


def _validate_per_vehicle(scenario: Scenario, first: Scenario) -> None:
    """``scenario.validate()`` for a scenario whose shared fields equal those of ``first`` (a
    validated one): the checks of the per-vehicle fields only, skipping a part equal to
    ``first``'s (``Scenario.validate_vehicle_fields``)."""
    scenario.validate_vehicle_fields(like=first)


def batch_size_limit(scenario: Scenario) -> Optional[int]:
    """The most vehicles of ``scenario``'s structure one batch may carry, None for no limit: with
    observer_kind ekf, the EKF histories' cap (``blocks.ekf.max_batch_size``: 1342
    acoustic_10hz vehicles). ValueError if the EKF's config is invalid."""
    if scenario.observer_kind == "ekf":
        scenario.ekf_config().validate()
        return max_batch_size(scenario.ekf_config())
    return None


def check_batch(scenarios: List[Scenario]) -> None:
    """Raise ValueError, naming the scenario index, if ``scenarios`` cannot share one batch: a
    scenario that is invalid, refused (``batch_refusal``) or of another structure than the
    first (``batch_key``), or more scenarios than the structure allows (``batch_size_limit``,
    checked once scenario 0 is valid, before the others are)."""
    if not scenarios:
        raise ValueError("simulate_batch: no scenarios")
    first = scenarios[0]
    for index, scenario in enumerate(scenarios):
        label = f"simulate_batch: scenario {index} ({scenario.name})"
        reason = batch_refusal(scenario)
        if reason is not None:
            raise ValueError(f"{label} cannot be batched: {reason}")
        difference = _structure_difference(scenario, first) if index else None
        if difference is not None:
            raise ValueError(f"{label} has a structure (batch_key) different from scenario 0's "
                             f"({first.name}): its {difference} differs; only the seed, faults, "
                             f"current, path and initial pose may differ within a batch")
        try:
            scenario.validate() if index == 0 else _validate_per_vehicle(scenario, first)
        except ValueError as error:
            raise ValueError(f"{label} is invalid: {error}") from None
        limit = batch_size_limit(scenario) if index == 0 else None
        if limit is not None and len(scenarios) > limit:
            ekf = scenario.ekf_config()
            raise ValueError(
                f"{label}: a batch of {len(scenarios)} vehicles is more than the {limit} its "
                f"EKF histories allow (each {ekf.history_capacity()} rows, ekf.history_length "
                f"{ekf.history_length:g} s / prediction_period {ekf.prediction_period:g} s, of "
                f"{history_floats(ekf) // ekf.history_capacity()} floats; at most "
                f"{MAX_BATCH_HISTORY_FLOATS} floats in all): use a batch of at most {limit} or a "
                "shorter ekf.history_length")


def _current_config(scenario: Scenario):
    current = scenario.seeded_current()
    if current.kind == "gauss_markov":
        return current.gauss_markov
    if current.kind == "constant":
        return ConstantCurrentConfig(list(current.constant_velocity))
    return None


#: Logged signals of a batch with keep_logs: log name -> (block attribute, port, size). The
#: "current" is the current turn's output when the batch has one (as the single run logs the
#: turned current).
BATCH_LOGGED_SIGNALS = {
    "state": ("plant", "state", 6), "world_velocity": ("plant", "world_velocity", 3),
    "desired": ("path", "desired", 9), "reference": ("reference", "reference", 9),
    "thrust_command": ("allocation", "thrust_command", 4),
    "unallocated_force": ("allocation", "unallocated_force", 3),
    "delivered_thrust": ("faults", "delivered_thrust", 4),
    "effectiveness_loss": ("faults", "effectiveness_loss", 4),
    "current": ("current", "current", 3),
    "world_velocity_estimate": ("observer", "world_velocity_estimate", 3),
    "unknown_dynamics_estimate": ("controller", "unknown_dynamics_estimate", 3),
    "sliding_variable": ("controller", "sliding_variable", 3),
    "generalized_force": ("controller", "generalized_force", 3),
    # Logged when the batch has the block (the single run's OPTIONAL_LOGGED_SIGNALS).
    "pose_estimate": ("observer", "pose_estimate", 3),
    "position_measurement": ("position_sensor", "position_measurement", 2),
    "position_time": ("position_sensor", "position_time", 1),
    "position_count": ("position_sensor", "position_count", 1),
    "heading_measurement": ("heading_sensor", "heading_measurement", 1),
    "heading_time": ("heading_sensor", "heading_time", 1),
    "heading_count": ("heading_sensor", "heading_count", 1),
    "actuator_thrust": ("thruster_dynamics", "thrust", 4),
    # The EKF's optional states (and "feedforward_force", its force port when the allocation
    # reads it, 3 per vehicle).
    "current_estimate": ("observer", "current_estimate", 2),
    "disturbance_estimate": ("observer", "disturbance_estimate", 3),
    # Only when the scenarios have the effectiveness estimator (the single run's optional logs).
    "effectiveness_estimate": ("effectiveness_estimator", "effectiveness_estimate", 4),
    "effectiveness_uncertainty": ("effectiveness_estimator", "effectiveness_uncertainty", 4),
    "fault_flags": ("effectiveness_estimator", "fault_flags", 4),
}


def build_batch(scenarios: List[Scenario], keep_logs: bool = False,
                log_period: Optional[float] = None,
                limits: Optional[DivergenceLimits] = None) -> BatchLoop:
    """The batch diagram of ``scenarios`` (checked by :func:`check_batch`)."""
    check_batch(scenarios)
    limits = limits or DivergenceLimits()
    first = scenarios[0]
    vehicle, N = first.vehicle, len(scenarios)
    builder = DiagramBuilder()
    add = builder.AddNamedSystem
    plant = add("plant", OdinPlant(vehicle, batch_size=N, active_input=True))
    current = add("current", OceanCurrent([_current_config(s) for s in scenarios],
                                          duration=first.duration, active_input=True))
    faults = add("faults", ThrusterFaultInjector([list(s.faults) for s in scenarios]))
    if first.allocation_kind == "fault_aware":
        allocation = add("allocation", FaultAwareAllocation(
            vehicle, first.allocation, first.fault_aware_allocation, batch_size=N))
    else:
        allocation = add("allocation", ThrusterAllocation(vehicle, first.allocation, batch_size=N))
    path = add("path", DesiredPath([s.path for s in scenarios]))
    reference = add("reference", ReferenceModel(first.reference,
                                                [s.initial_pose for s in scenarios],
                                                active_input=True))
    lag_shortfall = first.thruster_dynamics.enabled and first.thruster_dynamics.hedge_lag_shortfall
    hedge = add("hedge", HedgeAcceleration(vehicle, batch_size=N, thrust_shortfall=lag_shortfall))
    uses_ekf = first.observer_kind == "ekf"
    observer = add("observer", ExtendedKalmanFilter(vehicle, first.ekf_config(), batch_size=N)
                   if uses_ekf else SlidingModeObserver(vehicle, first.observer, batch_size=N))
    controller = add("controller", AdaptiveRnnController(
        vehicle, [s.seeded_controller() for s in scenarios]))
    sensors = first.pose_sensors
    has_sensors = sensors.position.enabled or sensors.heading.enabled
    effectiveness_estimator = None
    if first.effectiveness_estimator.enabled:
        effectiveness_estimator = add("effectiveness_estimator",
                                      ThrusterEffectivenessEstimator(
                                          vehicle, first.effectiveness_estimator, batch_size=N))
    # The losses' estimates the metrics take: the estimator's, and the EKF's loss states (under
    # the prefix "observer_" beside the estimator's), as build_closed_loop logs them.
    ekf_losses = uses_ekf and first.ekf_estimates_thruster_loss()
    estimates = (("effectiveness_estimate",) if effectiveness_estimator is not None else ()) + (
        (("observer_effectiveness_estimate" if effectiveness_estimator is not None
          else "effectiveness_estimate"),) if ekf_losses else ())
    monitor = add("monitor", BatchRunMonitor(
        N, first.log_period, first.allocation.thrust_limits, limits, pose_estimate=has_sensors,
        effectiveness_estimates=estimates, fault_flags=effectiveness_estimator is not None,
        fix_channels=[channel for channel in ("position", "heading")
                      if getattr(sensors, channel).enabled]))
    current_turn = thruster_dynamics = None
    if any(s.current.turning.enabled for s in scenarios):
        current_turn = add("current_turn", CurrentDirectionTurn(
            [s.current.turning for s in scenarios]))
    if first.thruster_dynamics.enabled:
        thruster_dynamics = add("thruster_dynamics", ThrusterDynamics(
            first.thruster_dynamics, num_thrusters=len(first.allocation.thrust_limits),
            batch_size=N))
    connect = builder.Connect
    port = lambda block, name: block.GetOutputPort(name)  # noqa: E731
    into = lambda block, name: block.GetInputPort(name)  # noqa: E731
    # The pose sensors (add_pose_sensors) and the held measured pose (add_measured_pose): the
    # observer's, controller's and hedge's pose (the plant's without sensors).
    seeds = [s.seed for s in scenarios]
    position_sensor = heading_sensor = None
    if sensors.position.enabled:
        position_sensor = add("position_sensor", PositionSensor(sensors.position, seed=seeds))
    if sensors.heading.enabled:
        heading_sensor = add("heading_sensor", HeadingSensor(sensors.heading, seed=seeds))
    for channel, sensor in (("position", position_sensor), ("heading", heading_sensor)):
        if sensor is not None:
            connect(port(plant, "pose"), into(sensor, "pose"))
            if sensor.HasInputPort("active"):  # N = 1: the single ports
                connect(port(monitor, "active"), into(sensor, "active"))
            connect(port(sensor, f"{channel}_count"), into(monitor, f"{channel}_count"))
    measured_pose_port = add_measured_pose(builder, port(plant, "pose"), position_sensor,
                                           heading_sensor, batch_size=N)
    if has_sensors:
        connect(port(observer, "pose_estimate"), into(monitor, "pose_estimate"))
    connect(port(path, "desired"), into(reference, "desired"))
    connect(port(reference, "reference"), into(controller, "reference"))
    # The controller's (and hedge's) pose: the measured pose or the observer's estimate.
    pose_port = (port(observer, "pose_estimate") if first.pose_source() == "estimate"
                 else measured_pose_port)
    connect(pose_port, into(controller, "measured_pose"))
    connect(pose_port, into(hedge, "pose"))
    if not uses_ekf:  # the paper's continuous observer reads the (held) pose and F_hat
        connect(measured_pose_port, into(observer, "measured_pose"))
        connect(port(controller, "unknown_dynamics_estimate"),
                into(observer, "unknown_dynamics_estimate"))
    connect(port(observer, "world_velocity_estimate"), into(controller, "world_velocity_estimate"))
    feedforward_port = None
    if first.estimator_force_feedforward == "none":
        connect(port(controller, "generalized_force"), into(allocation, "generalized_force"))
    else:  # tau - F_ff, as build_closed_loop (Gain(-1) is its MatrixGain(-I), N-wide)
        feedforward_port = port(observer, FEEDFORWARD_PORTS[first.estimator_force_feedforward])
        negate = add("feedforward_negation", Gain(-1.0, 3 * N))
        total = add("feedforward_sum", Adder(2, 3 * N))
        connect(feedforward_port, negate.get_input_port())
        connect(port(controller, "generalized_force"), total.get_input_port(0))
        connect(negate.get_output_port(), total.get_input_port(1))
        connect(total.get_output_port(), into(allocation, "generalized_force"))
    # The observer is told the thrust before any fault: the command, or with thruster dynamics
    # what their lag and rate limit make of it (as the single run), or with
    # observer_uses_estimated_effectiveness the estimator's (1 - k_hat) of that.
    if thruster_dynamics is None:
        told_thrust = port(allocation, "thrust_command")
    else:
        connect(port(allocation, "thrust_command"), into(thruster_dynamics, "commanded_thrust"))
        told_thrust = port(thruster_dynamics, "thrust")
        if lag_shortfall:  # the hedge adds B thrust_shortfall to the unallocated force
            connect(port(thruster_dynamics, "thrust_shortfall"), into(hedge, "thrust_shortfall"))
    connect(told_thrust, into(faults, "commanded_thrust"))
    if effectiveness_estimator is not None:
        # The estimator reads what the observer would be told, the controller's pose and the
        # observer's velocity estimate; its outputs are all discrete state (no loop).
        connect(told_thrust, into(effectiveness_estimator, "thrust_command"))
        connect(pose_port, into(effectiveness_estimator, "pose"))
        connect(port(observer, "world_velocity_estimate"),
                into(effectiveness_estimator, "world_velocity_estimate"))
        if first.allocation_kind == "fault_aware":
            connect(port(effectiveness_estimator, "effectiveness_estimate"),
                    into(allocation, "effectiveness_estimate"))
        if first.observer_uses_estimated_effectiveness:
            told_thrust = port(effectiveness_estimator, "estimated_delivered_thrust")
        if effectiveness_estimator.active_input_port is not None:  # N > 1
            connect(port(monitor, "active"), effectiveness_estimator.active_input_port)
        connect(port(effectiveness_estimator, "effectiveness_estimate"),
                into(monitor, "effectiveness_estimate"))
        connect(port(effectiveness_estimator, "fault_flags"), into(monitor, "fault_flags"))
    elif first.allocation_kind == "fault_aware":  # the EKF's loss states (from its state)
        connect(port(observer, "effectiveness_estimate"),
                into(allocation, "effectiveness_estimate"))
    if ekf_losses:
        connect(port(observer, "effectiveness_estimate"), into(monitor, estimates[-1]))
    if estimates:
        connect(port(faults, "effectiveness_loss"), into(monitor, "effectiveness_loss"))
    if uses_ekf:  # the six measurement ports, the told thrust and the active flag
        connect_batch_ekf(builder, observer, [position_sensor, heading_sensor], told_thrust,
                          port(monitor, "active"))
    else:
        connect(told_thrust, into(observer, "thrust_command"))
    connect(port(allocation, "unallocated_force"), into(hedge, "unallocated_force"))
    connect(port(hedge, "hedge_acceleration"), into(reference, "hedge_acceleration"))
    connect(port(faults, "delivered_thrust"), into(plant, "thrust"))
    plant_current = current
    if current_turn is not None:
        connect(port(current, "current"), into(current_turn, "current"))
        plant_current = current_turn
    connect(port(plant_current, "current"), into(plant, "current"))
    for block in (plant, current, reference, None if uses_ekf else observer, controller,
                  thruster_dynamics):
        if block is not None and block.HasInputPort("active"):  # N = 1: the single ports
            connect(port(monitor, "active"), into(block, "active"))
    for block, name in ((plant, "state"), (reference, "reference"), (path, "desired"),
                        (plant, "world_velocity"), (observer, "world_velocity_estimate"),
                        (allocation, "thrust_command"), (controller, "generalized_force")):
        connect(port(block, name), into(monitor, name))
    blocks = dict(plant=plant, current=current, faults=faults, allocation=allocation, path=path,
                  reference=reference, hedge=hedge, observer=observer, controller=controller,
                  position_sensor=position_sensor, heading_sensor=heading_sensor,
                  effectiveness_estimator=effectiveness_estimator)
    loggers = {}
    if keep_logs:
        period = first.log_period if log_period is None else log_period
        logged = dict(blocks, current=plant_current, thruster_dynamics=thruster_dynamics)
        for name, (block_name, output, _) in BATCH_LOGGED_SIGNALS.items():
            block = logged.get(block_name)
            if block is not None and block.HasOutputPort(output):
                loggers[name] = LogVectorOutput(port(block, output), builder, period)
        if feedforward_port is not None:
            loggers["feedforward_force"] = LogVectorOutput(feedforward_port, builder, period)
        if ekf_losses:  # the EKF's loss states, under the single run's log name
            loggers[estimates[-1]] = LogVectorOutput(port(observer, "effectiveness_estimate"),
                                                     builder, period)
    diagram = builder.Build()
    diagram.set_name(f"batch_of_{N}")
    return BatchLoop(diagram=diagram, scenarios=list(scenarios), monitor=monitor, loggers=loggers,
                     measured_pose=measured_pose_port if has_sensors else None,
                     current_turn=current_turn,
                     thruster_dynamics=thruster_dynamics, **blocks)


def _vehicle_logs(loop: BatchLoop, root_context, until) -> List[dict]:
    """Each vehicle's log (the single run's arrays), cut at its divergence time if any."""
    N = len(loop.scenarios)
    logs = [dict() for _ in range(N)]
    times = None
    for name, logger in loop.loggers.items():
        samples = logger.FindLog(root_context)
        data = samples.data().T
        times = samples.sample_times().copy() if times is None else times
        size = data.shape[1] // N  # the signal's width per vehicle
        for i in range(N):
            logs[i][name] = data[:len(times), i * size:(i + 1) * size].copy()
    for i, scenario in enumerate(loop.scenarios):
        keep = times <= until[i] if until[i] is not None else np.ones(len(times), dtype=bool)
        for name in list(logs[i]):
            logs[i][name] = logs[i][name][keep]
        logs[i]["t"] = times[keep]
        logs[i]["thrust_limits"] = np.asarray(scenario.allocation.thrust_limits, dtype=float)
    return logs


def simulate_batch(scenarios: List[Scenario], *, keep_logs: bool = False,
                   log_period: Optional[float] = None,
                   limits: Optional[DivergenceLimits] = None) -> List[BatchRunResult]:
    """Simulate ``scenarios`` (N of them, one structure: equal ``batch_key``) as one diagram with
    the first scenario's integrator settings, and return one :class:`BatchRunResult` per scenario,
    in order. Raises ValueError up front, naming the scenario index and the reason, if they cannot
    share a batch. ``keep_logs``: also return each vehicle's log (decimated to ``log_period``, the
    scenario's by default). ``limits``: the divergence bounds (``DivergenceLimits()``).
    """
    build_start = time.perf_counter()
    loop = build_batch(scenarios, keep_logs=keep_logs, log_period=log_period, limits=limits)
    first = scenarios[0]
    N = len(scenarios)
    simulator = Simulator(loop.diagram)
    config = copy.copy(first.simulator)
    config.target_realtime_rate = 0.0
    ApplySimulatorConfig(config, simulator)
    if config.use_error_control:  # as build_run: let a full step land on the next event
        simulator.get_mutable_integrator().set_maximum_step_size(
            config.max_step_size * (1.0 + MAX_STEP_SLACK))
    root_context = simulator.get_mutable_context()
    plant_context = loop.plant.GetMyMutableContextFromRoot(root_context)
    plant_context.SetContinuousState(np.concatenate(
        [np.concatenate([np.asarray(s.initial_pose, dtype=float), np.zeros(3)])
         for s in scenarios]))
    build_time = time.perf_counter() - build_start
    failure = None
    wall_start = time.perf_counter()
    try:
        simulator.Initialize()
        simulator.AdvanceTo(first.duration)
    except Exception as error:  # the whole batch stopped: every running vehicle reports it
        failure = (f"simulation stopped at t = {root_context.get_time():.4f} s: the batch "
                   f"raised {type(error).__name__}: {error}")
    wall_time = time.perf_counter() - wall_start
    monitor_context = loop.monitor.GetMyContextFromRoot(root_context)
    reached = float(root_context.get_time())
    accumulators = loop.monitor.final_accumulators(monitor_context)
    active, divergence_time, code, values = loop.monitor.divergence(monitor_context)
    integrator = simulator.get_integrator()
    until = [None if active[i] else float(divergence_time[i]) for i in range(N)]
    logs = _vehicle_logs(loop, root_context, until) if keep_logs else [None] * N
    results = []
    for i, scenario in enumerate(scenarios):
        metrics = loop.monitor.metrics(accumulators[i])
        reason = None
        if not active[i]:
            signal, message = loop.monitor.divergence_message(float(divergence_time[i]),
                                                              int(code[i]), values[i])
            reason, status, simulated = message, "diverged", float(divergence_time[i])
        elif failure is not None:
            reason, status, simulated = failure, "diverged", reached
        else:
            status, simulated = "ok", reached
        metrics.update({
            "scenario": scenario.name,
            "status": status,
            "message": reason or "",
            "seed": int(scenario.seed),
            "duration_s": float(scenario.duration),
            "simulated_time_s": simulated,
            "sim_wall_time_s": wall_time / N,
            "build_time_s": build_time / N,
            "real_time_factor": simulated * N / wall_time if wall_time > 0 else float("inf"),
            **run_settings(scenario, integrator),
            "samples": int(accumulators[i][loop.monitor.columns["count"]][0]),
            "batch_size": N,
        })
        health, reasons = run_health(metrics, scenario.health)
        metrics["health"], metrics["health_reasons"] = health, reasons
        results.append(BatchRunResult(
            metrics=metrics, diverged=status == "diverged",
            divergence_time=None if active[i] else float(divergence_time[i]),
            divergence_reason=(reason.split(": ", 1)[-1] if reason and not active[i]
                               else reason),
            log=logs[i]))
    return results
