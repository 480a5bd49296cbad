"""The thruster-effectiveness estimator and the fault-aware allocation N wide (issue 14):
each row of a batch block is the single block's, and batches of the *_estimated scenarios match
their single runs, effectiveness metrics and fault-flag events included."""


import numpy as np
import pytest

from auv_drake.blocks.allocation import ThrusterAllocationConfig
from auv_drake.blocks.fault_aware_allocation import FaultAwareAllocation, FaultAwareAllocationConfig
from auv_drake.blocks.thruster_effectiveness import (
    ThrusterEffectivenessEstimator,
    ThrusterEffectivenessEstimatorConfig,
)
from auv_drake.model.vehicle import VehicleConfig, plant_state_derivatives, world_velocity
from auv_drake.simulation.batch import batch_key, batch_refusal, simulate_batch
from auv_drake.simulation.batch_monitor import BatchRunMonitor
from auv_drake.simulation.metrics import fault_flag_events, tracking_metrics
from auv_drake.simulation.run import DivergenceLimits, run_scenario
from auv_drake.simulation.scenario import load_scenario
from tests.test_batch import SCENARIOS, assert_metrics_close, shortened

ESTIMATED = ("paper_estimated", "paper_no_fault_estimated", "thruster2_lost_estimated")
#: How much earlier each scenario's fault is moved so that it falls in a 10 s run, after the
#: estimator's detection start (5 s): the ramp to 6 s, the total loss to 7 s.
FAULT_SHIFT = {"paper_estimated": 14.0, "paper_no_fault_estimated": 0.0,
               "thruster2_lost_estimated": 23.0}


def estimated(name, duration=10.0, seed=None):
    return shortened(load_scenario(f"{SCENARIOS}/{name}.yaml"), duration, seed=seed,
                     fault_shift=FAULT_SHIFT[name])


def assert_effectiveness_metrics_close(batch_metrics, single_metrics, label, rtol=0.01,
                                       atol=1e-6):
    """The estimator's metrics: the flag events (thrusters exactly, times to one sample) and the
    estimates' (1 % or 1e-6)."""
    batch_flags, single_flags = batch_metrics["fault_flags"], single_metrics["fault_flags"]
    assert [e["thruster"] for e in batch_flags] == [e["thruster"] for e in single_flags], label
    np.testing.assert_allclose([e["time"] for e in batch_flags],
                               [e["time"] for e in single_flags], atol=1e-9, err_msg=label)
    for name in ("effectiveness_estimate_final", "effectiveness_loss_final",
                 "effectiveness_mean_abs_error"):
        np.testing.assert_allclose(batch_metrics[name], single_metrics[name], rtol=rtol,
                                   atol=atol, err_msg=f"{label}: {name}")
    assert "fault_flags_dropped" not in batch_metrics


# -- the blocks, row by row --------------------------------------------------------------------

def synthetic_motion(N, duration, losses, seed=0):
    """Commands, exact poses and world velocities of N vehicles of the nominal plant (Eq. 1,
    a constant current), sampled every 0.01 s: sinusoidal commands per thruster, delivered as
    (1 - k(t)) u with ``losses(t)`` (N, 4)."""
    vehicle = VehicleConfig()
    rng = np.random.default_rng(seed)
    phase, frequency = rng.uniform(0, 2 * np.pi, (N, 4)), rng.uniform(0.2, 0.6, (N, 4))
    current = np.zeros((N, 3))
    current[:, 0] = rng.uniform(0.1, 0.3, N)
    state = np.zeros((N, 6))
    h, per_sample = 0.0025, 4
    samples = []
    for k in range(int(round(duration / 0.01)) + 1):
        t = 0.01 * k
        command = 40.0 * np.sin(2 * np.pi * frequency * t + phase)
        samples.append((t, command, state[:, :3].copy(), world_velocity(state)))
        for j in range(per_sample):  # the command held over the period, Heun's RK2
            tj = t + j * h
            thrust = (1.0 - losses(tj)) * command
            k1 = plant_state_derivatives(vehicle, state, thrust, current)
            k2 = plant_state_derivatives(vehicle, state + h * k1, thrust, current)
            state = state + 0.5 * h * (k1 + k2)
    return vehicle, samples


def test_batch_estimator_rows_are_the_single_estimators_updates():
    N, duration = 3, 7.3

    def losses(t):  # vehicle 1 loses thruster 2 at 6 s, vehicle 2 half of thruster 1 at 6.5 s
        k = np.zeros((N, 4))
        k[1, 1] = 1.0 if t >= 6.0 else 0.0
        k[2, 0] = 0.5 if t >= 6.5 else 0.0
        return k

    vehicle, samples = synthetic_motion(N, duration, losses)
    config = ThrusterEffectivenessEstimatorConfig(enabled=True)
    batch = ThrusterEffectivenessEstimator(vehicle, config, batch_size=N)
    singles = [ThrusterEffectivenessEstimator(vehicle, config) for _ in range(N)]
    batch_context = batch.CreateDefaultContext()
    contexts = [single.CreateDefaultContext() for single in singles]
    batch.active_input_port.FixValue(batch_context, np.ones(N))
    flagged = np.zeros((N, 4), dtype=bool)
    for t, command, pose, velocity in samples:
        batch_context.SetTime(t)
        batch.thrust_command_input_port.FixValue(batch_context, command.ravel())
        batch.pose_input_port.FixValue(batch_context, pose.ravel())
        batch.world_velocity_estimate_input_port.FixValue(batch_context, velocity.ravel())
        update = batch.EvalUniquePeriodicDiscreteUpdate(batch_context)
        batch_context.SetDiscreteState(update.get_vector(0).CopyToVector())
        rows = batch.states(batch_context)
        for i, (single, context) in enumerate(zip(singles, contexts)):
            context.SetTime(t)
            single.thrust_command_input_port.FixValue(context, command[i])
            single.pose_input_port.FixValue(context, pose[i])
            single.world_velocity_estimate_input_port.FixValue(context, velocity[i])
            context.SetDiscreteState(
                single.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).CopyToVector())
            np.testing.assert_allclose(rows[i], context.get_discrete_state_vector().value(),
                                       rtol=0, atol=1e-12, err_msg=f"vehicle {i}, t = {t}")
        flagged |= batch.flags_of(rows) > 0.5
        if round(t / 0.01) % 10:
            continue  # the outputs every 0.1 s
        for name in ("effectiveness_estimate", "fault_flags", "estimated_delivered_thrust"):
            batch_out = batch.GetOutputPort(name).Eval(batch_context)
            single_out = np.concatenate([single.GetOutputPort(name).Eval(context)
                                         for single, context in zip(singles, contexts)])
            np.testing.assert_allclose(batch_out, single_out, rtol=0, atol=1e-12)
    # The paths were exercised: the lost thruster flagged and estimated dead, no false flag.
    assert flagged[1, 1] and not flagged[0].any()
    assert batch.estimate_of(rows)[1, 1] == pytest.approx(1.0, abs=0.05)

    # A frozen vehicle holds its state; the others go on.
    batch.active_input_port.FixValue(batch_context, np.array([1.0, 0.0, 1.0]))
    batch_context.SetTime(duration + 0.01)
    update = batch.EvalUniquePeriodicDiscreteUpdate(batch_context).get_vector(0).CopyToVector()
    after = update.reshape(N, -1)
    np.testing.assert_array_equal(after[1], rows[1])
    assert not np.array_equal(after[0], rows[0])


def allocation_cases(rng, N):
    """Forces from small (the minimum-norm path) to far beyond the limits (the QP), and losses
    healthy, partial, dead (below dead_effectiveness) and mixed."""
    force = rng.normal(size=(N, 3)) * np.array([60.0, 60.0, 20.0])
    force *= rng.choice([0.3, 1.0, 3.0, 10.0], size=(N, 1))
    k_hat = rng.choice([0.0, 0.2, 0.5, 0.7, 1.0], size=(N, 4), p=[0.5, 0.15, 0.15, 0.1, 0.1])
    k_hat[: N // 4] = 0.0
    k_hat[N // 4: N // 2] += rng.uniform(0, 0.05, size=(N // 2 - N // 4, 4))
    return force, np.clip(k_hat, 0.0, 1.0)


def test_batch_allocation_rows_are_the_single_allocations():
    rng = np.random.default_rng(3)
    N = 400
    vehicle, limits = VehicleConfig(), ThrusterAllocationConfig()
    batch = FaultAwareAllocation(vehicle, limits, FaultAwareAllocationConfig(), batch_size=N)
    problem = batch.problem
    force, k_hat = allocation_cases(rng, N)
    context = batch.CreateDefaultContext()
    batch.generalized_force_input_port.FixValue(context, force.ravel())
    batch.effectiveness_estimate_input_port.FixValue(context, k_hat.ravel())
    u = batch.thrust_command_output_port.Eval(context).reshape(N, 4)
    unallocated = batch.unallocated_force_output_port.Eval(context).reshape(N, 3)
    saturated = 0
    for i in range(N):
        u_i, _ = problem.solve(force[i], k_hat[i])
        np.testing.assert_allclose(u[i], u_i, rtol=1e-12, atol=1e-12, err_msg=f"row {i}")
        np.testing.assert_allclose(unallocated[i],
                                   problem.unallocated_force(force[i], k_hat[i], u_i),
                                   rtol=1e-12, atol=1e-10, err_msg=f"row {i}")
        saturated += bool(np.any(np.abs(u_i) >= np.asarray(limits.thrust_limits) - 1e-9))
    assert 0.2 * N < saturated < 0.9 * N  # both paths are exercised
    # A row with a non-finite force gets NaN thrust; the others are unchanged.
    force[5] = np.nan
    u_nan, _ = problem.solve_batch(force, k_hat)
    assert np.all(np.isnan(u_nan[5]))
    np.testing.assert_array_equal(np.delete(u_nan, 5, axis=0), np.delete(u, 5, axis=0))



def test_allocation_of_n_vehicles_equals_n_one_vehicle_blocks():
    rng = np.random.default_rng(5)
    N = 12
    vehicle, limits = VehicleConfig(), ThrusterAllocationConfig()
    force, k_hat = allocation_cases(rng, N)
    wide = FaultAwareAllocation(vehicle, limits, FaultAwareAllocationConfig(), batch_size=N)
    context = wide.CreateDefaultContext()
    wide.GetInputPort("generalized_force").FixValue(context, force.ravel())
    wide.GetInputPort("effectiveness_estimate").FixValue(context, k_hat.ravel())
    for name, size in (("thrust_command", 4), ("unallocated_force", 3)):
        got = wide.GetOutputPort(name).Eval(context).reshape(N, size)
        for i in range(N):
            one = FaultAwareAllocation(vehicle, limits, FaultAwareAllocationConfig())
            one_context = one.CreateDefaultContext()
            assert one.GetInputPort("generalized_force").size() == 3
            one.GetInputPort("generalized_force").FixValue(one_context, force[i])
            one.GetInputPort("effectiveness_estimate").FixValue(one_context, k_hat[i])
            np.testing.assert_allclose(got[i], one.GetOutputPort(name).Eval(one_context),
                                       rtol=1e-12, atol=1e-10, err_msg=f"{name}, row {i}")

# -- the monitor's optional accumulators -------------------------------------------------------

def test_monitor_effectiveness_and_flag_accumulators_give_tracking_metrics():
    """Random signals fed to the monitor sample by sample give tracking_metrics' effectiveness
    keys and fault_flag_events' events (also with the "observer_" prefix, and on overflow)."""
    N, samples, period = 3, 700, 0.01
    rng = np.random.default_rng(11)
    monitor = BatchRunMonitor(N, period, [100.0] * 4, DivergenceLimits(),
                              effectiveness_estimates=("observer_effectiveness_estimate",
                                                       "effectiveness_estimate"),
                              fault_flags=True, fault_flag_capacity=40)
    context = monitor.CreateDefaultContext()
    sizes = dict(state=6, reference=9, desired=9, world_velocity=3, world_velocity_estimate=3,
                 thrust_command=4, generalized_force=3)
    log = {name: 0.1 * rng.normal(size=(samples, N, size)) for name, size in sizes.items()}
    log["thrust_command"] *= 500.0
    for name in ("effectiveness_estimate", "observer_effectiveness_estimate",
                 "effectiveness_loss"):
        log[name] = rng.uniform(size=(samples, N, 4))
    # Flags: vehicle 0 none, vehicle 1 a few rises (one up from the first sample), vehicle 2
    # chattering past the capacity of 40 events.
    flags = np.zeros((samples, N, 4))
    flags[:, 1, 2] = 1.0
    flags[300:400, 1, 0] = 1.0
    flags[350:, 1, 3] = 1.0
    flags[100:, 2, :] = (rng.uniform(size=(samples - 100, 4)) < 0.3)
    log["fault_flags"] = flags
    t = period * np.arange(samples)
    for k in range(samples):
        context.SetTime(t[k])
        for name in list(sizes) + ["effectiveness_estimate", "observer_effectiveness_estimate",
                                   "effectiveness_loss", "fault_flags"]:
            monitor.GetInputPort(name).FixValue(context, log[name][k].ravel())
        update = monitor.EvalUniquePeriodicDiscreteUpdate(context)
        for index in range(update.num_groups()):
            context.SetDiscreteState(index, update.get_vector(index).CopyToVector())
    accumulators = monitor.accumulators(context)
    for i in range(N):
        single_log = {name: values[:, i] for name, values in log.items()}
        single_log.update(t=t, thrust_limits=np.full(4, 100.0))
        single = tracking_metrics(single_log)
        batch = monitor.metrics(accumulators[i])
        for name in ("effectiveness_estimate_final", "effectiveness_loss_final",
                     "effectiveness_mean_abs_error", "observer_effectiveness_estimate_final",
                     "observer_effectiveness_mean_abs_error"):
            np.testing.assert_allclose(batch[name], single[name], rtol=1e-12, err_msg=name)
        assert "observer_effectiveness_loss_final" not in batch
        # Every key of the run's metrics, the same numbers (one finishing, metrics_from_sums).
        assert set(batch) - {"fault_flags_dropped"} == set(single)
        for name, value in single.items():
            if name != "fault_flags":
                np.testing.assert_allclose(batch[name], value, rtol=1e-9, err_msg=name)
        events = fault_flag_events(t, flags[:, i])
        if i < 2:
            assert batch["fault_flags"] == events and "fault_flags_dropped" not in batch
        else:
            assert len(events) > 40
            assert batch["fault_flags"] == events[:40]
            assert batch["fault_flags_dropped"] == len(events) - 40
    assert monitor.metrics(accumulators[1])["fault_flags"][:1] == [{"thruster": 3, "time": 0.0}]
    with pytest.raises(ValueError, match="effectiveness_estimate"):
        BatchRunMonitor(N, period, [100.0] * 4, DivergenceLimits(),
                        effectiveness_estimates=("pose_estimate",))


# -- what a batch may hold ---------------------------------------------------------------------

def test_estimated_scenarios_share_a_batch():
    keys = {batch_key(load_scenario(f"{SCENARIOS}/{name}.yaml")) for name in ESTIMATED}
    assert len(keys) == 1
    for name in ESTIMATED:
        assert batch_refusal(load_scenario(f"{SCENARIOS}/{name}.yaml")) is None, name


# -- batches against single runs ---------------------------------------------------------------

def test_batch_of_one_estimated_scenario_equals_the_single_run():
    scenario = estimated("thruster2_lost_estimated", duration=9.0)
    single = run_scenario(scenario)
    [result] = simulate_batch([scenario], keep_logs=True)
    assert result.metrics["status"] == single.metrics["status"] == "ok"
    assert single.metrics["fault_flags"], "the fault must be flagged within the run"
    assert_metrics_close(result.metrics, single.metrics, "N=1", rtol=1e-6, atol=1e-9)
    assert_effectiveness_metrics_close(result.metrics, single.metrics, "N=1", rtol=1e-6,
                                       atol=1e-9)
    # The logged signals under the single run's names; the events are fault_flag_events'.
    log = result.log
    assert result.metrics["fault_flags"] == fault_flag_events(log["t"], log["fault_flags"])
    for name in ("effectiveness_estimate", "effectiveness_uncertainty", "fault_flags"):
        np.testing.assert_allclose(log[name], single.log[name], rtol=1e-5, atol=1e-7,
                                   err_msg=name)


@pytest.mark.slow
def test_batch_of_estimated_scenarios_matches_their_single_runs():
    scenarios = [estimated(name, seed=seed) for seed in (0, 3) for name in ESTIMATED]
    results = simulate_batch(scenarios)
    flagged = 0
    for scenario, result in zip(scenarios, results):
        single = run_scenario(scenario)
        label = f"{scenario.name} seed {scenario.seed}"
        assert result.metrics["status"] == single.metrics["status"] == "ok", label
        assert_metrics_close(result.metrics, single.metrics, label)
        assert_effectiveness_metrics_close(result.metrics, single.metrics, label)
        flagged += bool(single.metrics["fault_flags"])
    assert flagged >= 2  # thruster 2's loss is flagged in both of its runs


def test_enumerated_box_qp_equals_the_active_set():
    from auv_drake.model.box_qp import solve_box_qp, solve_box_qp_enumerated
    rng = np.random.default_rng(5)
    M, n = 300, 4
    root = rng.normal(size=(M, n, n))
    Q = root @ np.swapaxes(root, 1, 2) + 1e-3 * np.eye(n)
    b = 10.0 * rng.normal(size=(M, n))
    upper = rng.uniform(0.1, 2.0, size=(M, n))
    upper[rng.uniform(size=(M, n)) < 0.1] = 0.0  # pinned (a dead thruster)
    x, found = solve_box_qp_enumerated(Q, b, -upper, upper)
    assert found.all()
    for i in range(M):
        np.testing.assert_allclose(x[i], solve_box_qp(Q[i], b[i], -upper[i], upper[i]),
                                   rtol=1e-10, atol=1e-12, err_msg=f"row {i}")
    Q[3] = -np.eye(n)  # not positive definite: not served, for solve_box_qp to name it
    b[4, 0] = np.nan
    _, found = solve_box_qp_enumerated(Q, b, -upper, upper)
    assert not found[3] and not found[4] and found[5:].all()


#: Thruster 2 lost under the estimator, with the thrusters' lag and 10 ms of pose latency (both
#: outside the estimator's model, which differentiates the pose): 10 s, the loss at 7 s.
LAG_LATENCY_LOSS = """
name: lag_latency_loss
duration: 10.0
faults:
  - {thruster: 2, kind: total, start_time: 7.0}
effectiveness_estimator: {enabled: true}
observer_uses_estimated_effectiveness: true
allocation_kind: fault_aware
thruster_dynamics: {enabled: true}
pose_sensors:
  position: {enabled: true, sample_period: 0.01, latency: 0.01, noise_std: [0.0, 0.0]}
  heading: {enabled: true, sample_period: 0.01, latency: 0.01, noise_std: [0.0]}
"""
#: The batch's tolerance on this scenario's estimates before its first decision (docs/campaigns.md,
#: "How close a batch is to the runs alone"), absolute: the loss's time, s, and the tolerance.
LAG_LATENCY_LOSS_TIME = 7.0
LAG_LATENCY_ESTIMATE_ATOL = 0.01


@pytest.mark.slow
def test_batch_with_thruster_lag_and_pose_latency_matches_to_the_estimators_resolution():
    """A batch of one, or of identical vehicles, is the single run; vehicles that differ share
    one step sequence, which the estimator (its model lacks the lag and the latency) carries
    into its estimates: before the loss they agree to 0.01, the isolation (thruster and time)
    exactly; what the estimator decides after it is not compared (docs/campaigns.md)."""
    from auv_drake.simulation.scenario import load_scenario_text

    def scenario(seed):
        loaded = load_scenario_text(LAG_LATENCY_LOSS)
        loaded.seed = seed
        return loaded

    singles = {seed: run_scenario(scenario(seed)) for seed in (0, 3)}
    [alone] = simulate_batch([scenario(0)])
    assert alone.metrics["status"] == singles[0].metrics["status"] == "ok"
    for label, results in (("N=1", [alone]), ("twins", simulate_batch([scenario(0)] * 2))):
        for result in results:  # the single run's steps: the same run, to rounding
            assert result.metrics["integrator"] == singles[0].metrics["integrator"], label
            # The traced single blocks and the numpy batch round differently, and the
            # estimator's decisions carry that rounding to about 1e-6.
            assert_metrics_close(result.metrics, singles[0].metrics, label, rtol=1e-5,
                                 atol=1e-9)
            assert_effectiveness_metrics_close(result.metrics, singles[0].metrics, label,
                                               rtol=1e-5, atol=1e-6)
    for result, seed in zip(simulate_batch([scenario(0), scenario(3)], keep_logs=True), (0, 3)):
        single = singles[seed]
        assert result.metrics["status"] == "ok"
        assert single.metrics["fault_flags"][0] == {"thruster": 2, "time": pytest.approx(7.27)}
        assert result.metrics["fault_flags"][0] == single.metrics["fault_flags"][0], seed
        before = single.log["t"] < LAG_LATENCY_LOSS_TIME
        np.testing.assert_array_equal(result.log["t"][before], single.log["t"][before])
        np.testing.assert_allclose(result.log["effectiveness_estimate"][before],
                                   single.log["effectiveness_estimate"][before], rtol=0,
                                   atol=LAG_LATENCY_ESTIMATE_ATOL, err_msg=f"seed {seed}")


def test_one_vehicle_estimator_has_the_single_ports_and_state():
    estimator = ThrusterEffectivenessEstimator(VehicleConfig(),
                                               ThrusterEffectivenessEstimatorConfig(enabled=True))
    assert estimator.batch_size == 1 and estimator.active_input_port is None
    assert {estimator.get_input_port(i).get_name(): estimator.get_input_port(i).size()
            for i in range(estimator.num_input_ports())} == {
        "thrust_command": 4, "pose": 3, "world_velocity_estimate": 3}
    context = estimator.CreateDefaultContext()
    np.testing.assert_array_equal(estimator.states(context), estimator.initial_state())
    wide = ThrusterEffectivenessEstimator(VehicleConfig(),
                                          ThrusterEffectivenessEstimatorConfig(enabled=True),
                                          batch_size=3)
    np.testing.assert_array_equal(wide.states(wide.CreateDefaultContext()),
                                  np.tile(estimator.initial_state(), (3, 1)))
    assert wide.GetInputPort("active").size() == 3
