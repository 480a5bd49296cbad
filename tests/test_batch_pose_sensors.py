"""The pose sensors of N vehicles (auv_drake.blocks.pose_sensor: the channels, add_measured_pose)
and a batch of noisy_sensors vehicles (auv_drake.simulation.batch).

Each N-vehicle channel's outputs are checked equal, bit for bit, to N single channels' fed the same
poses (latency zero, whole and fractional, with noise, bias, dropouts and outliers); a batch of
noisy-sensor scenarios against their single runs (assert_metrics_close, with the pose-estimate
metric); the monitor's pose-estimate accumulator against tracking_metrics."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from auv_drake.blocks.faults import FaultConfig
from auv_drake.blocks.pose_sensor import (
    DRAW_WINDOW_BLOCKS,
    SAMPLES_PER_DRAW,
    HeadingSensor,
    MeasurementChannelConfig,
    PositionSensor,
    add_measured_pose,
)
from auv_drake.simulation.batch import batch_refusal, simulate_batch
from auv_drake.simulation.metrics import tracking_metrics
from auv_drake.simulation.run import run_scenario
from auv_drake.simulation.scenario import load_scenario
from tests.test_batch import COMPARED_METRICS, assert_metrics_close, shortened

SCENARIOS = "diagrams/scenarios"
DURATION = 3.0


def poses(N):
    """N linear pose trajectories [x, y, psi](t) (3 N rows), different per vehicle."""
    rng = np.random.default_rng(N)
    start, rate = rng.normal(size=3 * N), 3.0 * rng.normal(size=3 * N)
    return PiecewisePolynomial.FirstOrderHold(
        [0.0, 10.0], np.stack([start, start + 10.0 * rate], axis=1))


def channel_outputs(config, sensor_class, seeds, active=None, duration=DURATION):
    """The N-vehicle channel's and N single channels' outputs (count, time, measurement), each
    (num_reads, N, size), read at the same times (on and between the events)."""
    N = len(seeds)
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(poses(N)))
    batch = builder.AddSystem(sensor_class(config, seed=seeds))
    builder.Connect(source.get_output_port(), batch.GetInputPort("pose"))
    flags = builder.AddSystem(ConstantVectorSource(np.ones(N) if active is None else active))
    builder.Connect(flags.get_output_port(), batch.GetInputPort("active"))
    singles = []
    for i, seed in enumerate(seeds):
        single = builder.AddSystem(sensor_class(config, seed=seed))
        demux = builder.AddSystem(Demultiplexer([3] * N))
        builder.Connect(source.get_output_port(), demux.get_input_port())
        builder.Connect(demux.get_output_port(i), single.get_pose_input_port())
        singles.append(single)
    simulator = Simulator(builder.Build())
    root = simulator.get_mutable_context()
    channel = batch.model.channel
    reads = {"batch": [], "single": []}
    times = np.unique(np.concatenate([np.arange(0.0, duration, 0.0037),
                                      np.arange(0.0, duration, config.sample_period)]))
    for t in times:
        simulator.AdvanceTo(t)
        context = batch.GetMyContextFromRoot(root)
        reads["batch"].append([batch.GetOutputPort(f"{channel}_{what}").Eval(context).reshape(
            N, -1) for what in ("count", "time", "measurement")])
        reads["single"].append([np.array([s.GetOutputPort(f"{channel}_{what}").Eval(
            s.GetMyContextFromRoot(root)) for s in singles]) for what in
            ("count", "time", "measurement")])
    return ([np.array([r[j] for r in reads["batch"]]) for j in range(3)],
            [np.array([r[j] for r in reads["single"]]) for j in range(3)])


def faulty(period, latency, num_components, **fields):
    return MeasurementChannelConfig(
        enabled=True, sample_period=period, latency=latency,
        noise_std=[0.01] * num_components, bias=[0.003] * num_components,
        dropout_probability=0.2, outlier_probability=0.1, outlier_std=[0.5] * num_components,
        **fields)


@pytest.mark.parametrize("latency", [0.0, 0.02, 0.035, 0.3])
@pytest.mark.parametrize("sensor_class, m", [(PositionSensor, 2), (HeadingSensor, 1)])
def test_n_vehicle_channel_outputs_equal_the_single_channels_bit_for_bit(
        latency, sensor_class, m):
    # Period 0.01 s, 3 s: 300 samples cross a draw block (256); latency 0, 2 whole periods, 3.5
    # periods (fractional: deliveries between the sample times), 30 periods (a long buffer).
    seeds = [0, 7, 123456, 2**32 - 1]
    batch, single = channel_outputs(faulty(0.01, latency, m), sensor_class, seeds)
    for name, b, s in zip(("count", "time", "measurement"), batch, single):
        np.testing.assert_array_equal(b, s, err_msg=name)
    count = batch[0][-1, :, 0]
    assert np.all(count > 100) and len(set(count)) > 1  # dropouts differ per vehicle


def test_noise_free_channel_and_duration_beyond_the_drawn_table():
    config = MeasurementChannelConfig(enabled=True, sample_period=0.01, latency=0.015,
                                      bias=[0.1, -0.2])
    batch, single = channel_outputs(config, PositionSensor, [1, 2])
    for b, s in zip(batch, single):
        np.testing.assert_array_equal(b, s)
    # Nothing is drawn at construction; a window of DRAW_WINDOW_BLOCKS blocks from the sample
    # needed, the next window past it, and an earlier sample again (drawn anew): all the single
    # channel's draws.
    builder_config = faulty(0.01, 0.015, 2)
    sensor = PositionSensor(builder_config, seed=[3, 4])
    assert sensor._dropped.shape[1] == 0
    window = DRAW_WINDOW_BLOCKS * SAMPLES_PER_DRAW
    singles = [PositionSensor(builder_config, seed=seed) for seed in (3, 4)]
    for k in (700, 700 + window - 1, 700 + window + 5, 3, 360_000):
        dropped, error = sensor._draw(k)
        assert sensor._dropped.shape[1] == window
        for i, single in enumerate(singles):
            sample = single.sample(k)
            assert dropped[i] == sample.dropped
            np.testing.assert_array_equal(error[i], sample.error)
            mine = sensor.sample(k, vehicle=i)
            assert (mine.dropped, mine.outlier) == (sample.dropped, sample.outlier)
            np.testing.assert_array_equal(mine.error, sample.error)


def test_a_frozen_vehicle_holds_its_channel():
    config = faulty(0.01, 0.035, 1)
    batch, single = channel_outputs(config, HeadingSensor, [1, 2, 3],
                                    active=np.array([1.0, 0.0, 1.0]), duration=0.5)
    for b, s in zip(batch, single):
        np.testing.assert_array_equal(b[:, [0, 2]], s[:, [0, 2]])
    # Vehicle 1 keeps its initialization (count 0, the exact initial pose) throughout.
    assert np.all(batch[0][:, 1] == 0.0)
    np.testing.assert_array_equal(batch[2][:, 1], np.broadcast_to(batch[2][0, 1],
                                                                  batch[2][:, 1].shape))


def test_n_vehicle_channels_reject_bad_seeds_and_configs():
    config = faulty(0.01, 0.0, 2)
    with pytest.raises(ValueError, match=r"position sensor seeds\[1\]"):
        PositionSensor(config, seed=[0, -1])
    with pytest.raises(ValueError, match="position.latency"):
        PositionSensor(dataclasses.replace(config, latency=-1.0), seed=[0])
    with pytest.raises(ValueError, match="batch_size"):
        HeadingSensor(faulty(0.01, 0.0, 1), seed=[])
    single, one = PositionSensor(config, seed=5), PositionSensor(config, seed=[5])
    for sensor in (single, one):  # N = 1: the single channel's ports, no active flag
        assert sensor.batch_size == 1 and sensor.num_input_ports() == 1
    assert PositionSensor(config, seed=[5, 6]).GetInputPort("active").size() == 2


@pytest.mark.parametrize("position, heading", [(True, True), (True, False), (False, True)])
@pytest.mark.parametrize("N", [1, 3])
def test_measured_pose_interleaves_the_channels(position, heading, N):
    """add_measured_pose for N vehicles: each vehicle's held [x, y] and psi (the exact pose's
    for a disabled channel), from Drake's multiplexers (N = 1) or Selector (N > 1)."""
    pose = np.arange(3 * N, dtype=float)
    xy, psi = 100 + np.arange(2 * N, dtype=float), 200 + np.arange(N, dtype=float)
    builder = DiagramBuilder()
    pose_source = builder.AddSystem(ConstantVectorSource(pose))
    sensors = []
    for enabled, value, sensor_class in ((position, xy, PositionSensor),
                                         (heading, psi, HeadingSensor)):
        sensor = None
        if enabled:  # a stand-in whose measurement output is the fixed value
            source = builder.AddSystem(ConstantVectorSource(value))
            source.get_measurement_output_port = source.get_output_port
            sensor = source
        sensors.append(sensor)
    port = add_measured_pose(builder, pose_source.get_output_port(), *sensors, batch_size=N)
    assert port.size() == 3 * N
    if N > 1:  # one Selector with the channels' port names
        selector = port.get_system()
        assert selector.get_name() == "measured_pose"
        assert [selector.get_input_port(i).get_name()
                for i in range(selector.num_input_ports())] == (
            ([] if position and heading else ["pose"])
            + (["position_measurement"] if position else [])
            + (["heading_measurement"] if heading else []))
    builder.ExportOutput(port, "measured_pose")
    diagram = builder.Build()
    expected = pose.reshape(N, 3).copy()
    if position:
        expected[:, :2] = xy.reshape(N, 2)
    if heading:
        expected[:, 2] = psi
    np.testing.assert_array_equal(
        diagram.GetOutputPort("measured_pose").Eval(diagram.CreateDefaultContext()),
        expected.ravel())


# -- a batch of noisy-sensor vehicles against single runs ---------------------------------------

def noisy(duration, seed, **position_fields):
    scenario = shortened(load_scenario(f"{SCENARIOS}/noisy_sensors.yaml"), duration, seed=seed)
    scenario.pose_sensors.position = dataclasses.replace(scenario.pose_sensors.position,
                                                         **position_fields)
    return scenario


BATCH_METRICS = COMPARED_METRICS + ("pose_estimate_mean_abs_error", "position_fixes",
                                     "position_fix_gap_s", "heading_fixes", "heading_fix_gap_s")


def test_noisy_sensors_is_batched_and_a_batch_of_one_equals_the_single_run():
    scenario = noisy(2.0, seed=3)
    assert batch_refusal(scenario) is None
    single = run_scenario(scenario)
    [result] = simulate_batch([scenario], keep_logs=True)
    assert result.metrics["status"] == single.metrics["status"] == "ok"
    assert set(result.metrics) >= set(single.metrics) - {"health_reasons"}
    assert_metrics_close(result.metrics, single.metrics, "noisy_sensors N=1", rtol=1e-6,
                         atol=1e-9)
    np.testing.assert_allclose(result.metrics["pose_estimate_mean_abs_error"],
                               single.metrics["pose_estimate_mean_abs_error"], rtol=1e-6,
                               atol=1e-9)
    for name in ("position_fixes", "position_fix_gap_s", "heading_fixes", "heading_fix_gap_s"):
        assert result.metrics[name] == single.metrics[name], name
    # The batch's log has the single run's sensor signals, and its metrics follow from it.
    for name in ("pose_estimate", "position_measurement", "position_time", "position_count",
                 "heading_measurement", "heading_time", "heading_count"):
        assert result.log[name].shape == single.log[name].shape, name
    np.testing.assert_array_equal(result.log["position_count"], single.log["position_count"])
    np.testing.assert_allclose(result.log["position_measurement"],
                               single.log["position_measurement"], atol=1e-6)
    from_log = tracking_metrics(result.log)
    np.testing.assert_allclose(from_log["pose_estimate_mean_abs_error"],
                               result.metrics["pose_estimate_mean_abs_error"], rtol=1e-9)


@pytest.mark.slow
def test_batch_of_noisy_sensor_vehicles_matches_their_single_runs():
    duration = 4.0
    faults = [FaultConfig(thruster=2, kind="stuck", start_time=1.5, stuck_value=20.0)]
    scenarios = [noisy(duration, seed=seed, latency=latency, dropout_probability=dropout,
                       outlier_probability=outlier, outlier_std=[0.02, 0.02])
                 for seed, latency, dropout, outlier in
                 ((0, 0.025, 0.1, 0.05), (1, 0.025, 0.1, 0.05), (2, 0.025, 0.1, 0.05))]
    scenarios[1].faults = faults
    scenarios[2].faults = []
    scenarios[2].initial_pose = [0.1, -0.05, 0.2]
    results = simulate_batch(scenarios)
    for scenario, result in zip(scenarios, results):
        single = run_scenario(scenario)
        assert result.metrics["status"] == single.metrics["status"] == "ok", scenario.name
        for name in BATCH_METRICS:
            assert name in result.metrics, name
        assert_metrics_close(result.metrics, single.metrics, f"seed {scenario.seed}")
        np.testing.assert_allclose(result.metrics["pose_estimate_mean_abs_error"],
                                   single.metrics["pose_estimate_mean_abs_error"], rtol=0.01,
                                   atol=1e-6, err_msg=f"seed {scenario.seed}")


def test_a_position_channel_that_delivers_nothing_is_a_health_reason_single_and_batch():
    """Every position fix dropped: the EKF runs on its prediction and the heading alone."""
    scenario = noisy(1.0, seed=2, sample_period=0.1, dropout_probability=0.9999999)
    scenario.observer_kind = "ekf"
    single = run_scenario(scenario)
    [result] = simulate_batch([scenario])
    for metrics in (single.metrics, result.metrics):
        assert metrics["position_fixes"] == 0 and metrics["heading_fixes"] > 90
        assert metrics["position_fix_gap_s"] == pytest.approx(1.0)
        assert metrics["health"] == "degraded"
        assert "no position fix received in the whole run (1 s)" in metrics["health_reasons"]
        assert not any("heading fix" in reason for reason in metrics["health_reasons"])


def test_controller_pose_source_estimate_is_wired_as_the_single_run():
    scenario = noisy(1.5, seed=4)
    scenario.controller_pose_source = "estimate"
    assert batch_refusal(scenario) is None
    single = run_scenario(scenario)
    [result] = simulate_batch([scenario])
    assert result.metrics["status"] == single.metrics["status"] == "ok"
    for name in BATCH_METRICS:
        np.testing.assert_allclose(np.asarray(result.metrics[name], dtype=float),
                                   np.asarray(single.metrics[name], dtype=float), rtol=1e-6,
                                   atol=1e-9, err_msg=name)
