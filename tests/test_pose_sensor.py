"""The position and heading channels (auv_drake.blocks.pose_sensor): sample times, delivery after the
latency (zero, fractional, whole periods), timestamps and counts against hand calculation;
dropouts, outliers, noise and bias of the stated size; seeded determinism; bad configurations
rejected with the field named; the builder helpers."""

import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from auv_drake.blocks.pose_sensor import (
    HeadingSensor,
    MeasurementChannelConfig,
    PoseSensorsConfig,
    PositionSensor,
    SampledPoseChannel,
    add_measured_pose,
    add_pose_sensors,
)

#: The test pose: pose(t) = POSE_0 + POSE_RATE * t (m, m, rad): linear, so a delay is visible.
POSE_0 = np.array([0.3, -0.1, 0.2])
POSE_RATE = np.array([1.0, -2.0, 5.0])


def true_pose(t):
    """The pose at time(s) t: shape (3,) or (len(t), 3)."""
    return POSE_0 + np.asarray(t, dtype=float)[..., None] * POSE_RATE


def pose_source(builder, duration=100.0):
    values = np.array([true_pose(0.0), true_pose(duration)]).T
    return builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, duration], values)))


def run_channel(sensor, times):
    """Simulate ``sensor`` alone, fed the linear pose; returns (count, time, measurement) read at
    each of the increasing ``times``."""
    builder = DiagramBuilder()
    source = pose_source(builder)
    builder.AddSystem(sensor)
    builder.Connect(source.get_output_port(), sensor.get_pose_input_port())
    simulator = Simulator(builder.Build())
    context = sensor.GetMyContextFromRoot(simulator.get_mutable_context())
    counts, stamps, values = [], [], []
    for t in times:
        simulator.AdvanceTo(t)
        counts.append(sensor.get_count_output_port().Eval(context)[0])
        stamps.append(sensor.get_time_output_port().Eval(context)[0])
        values.append(sensor.get_measurement_output_port().Eval(context).copy())
    return np.array(counts), np.array(stamps), np.array(values)


def channel(**fields):
    fields.setdefault("enabled", True)
    return MeasurementChannelConfig(**fields)


def mid_period_times(period, num):
    """Times half way between sample times (never on an event when the latency is a multiple of
    period / 2 away from it)."""
    return (np.arange(num) + 0.5) * period


@pytest.mark.parametrize("latency", [0.0, 0.03, 0.1, 0.13, 0.2])
def test_delivery_after_the_latency_matches_hand_calculation(latency):
    period = 0.1
    # Read every 7 ms, skipping reads within 1e-6 s of a sample or a delivery time.
    times = [t for t in 0.0005 + 0.007 * np.arange(120)
             if min(abs(t / period - round(t / period)),
                    abs((t - latency) / period - round((t - latency) / period))) > 1e-5]
    counts, stamps, values = run_channel(
        PositionSensor(channel(sample_period=period, latency=latency)), times)
    for t, count, stamp, value in zip(times, counts, stamps, values):
        # Sample k (taken at k T) is delivered at k T + L: count = #{k >= 0: k T + L < t}.
        expected_count = math.floor((t - latency) / period) + 1 if t > latency else 0
        assert count == expected_count, t
        if expected_count == 0:
            # Before the first delivery: the exact initial pose, taken at t = 0, count 0.
            assert stamp == 0.0
            np.testing.assert_allclose(value, true_pose(0.0)[:2], atol=1e-12)
        else:
            taken = (expected_count - 1) * period
            assert stamp == pytest.approx(taken, abs=1e-12)
            np.testing.assert_allclose(value, true_pose(taken)[:2], atol=1e-12)


def test_buffer_capacity_follows_the_latency():
    capacities = [PositionSensor(channel(sample_period=0.1, latency=latency)).capacity
                  for latency in (0.0, 0.03, 0.1, 0.13, 0.2, 0.25)]
    assert capacities == [1, 1, 1, 2, 2, 3]


@pytest.mark.parametrize("num_pending", [3.0, -5.0, math.nan])
def test_a_discrete_state_with_a_pending_count_outside_the_buffer_is_refused(num_pending):
    sensor = PositionSensor(channel(sample_period=0.01, latency=0.02))  # a buffer of 2
    context = sensor.CreateDefaultContext()
    sensor.get_pose_input_port().FixValue(context, true_pose(0.0))
    bookkeeping = sensor._bookkeeping_index
    context.SetDiscreteState(bookkeeping, [num_pending, 1.0])
    context.SetTime(0.01)
    with pytest.raises(RuntimeError, match=rf"position: discrete state at t = 0.01 has "
                                           rf"{num_pending:g} pending samples, expected 0 to 2"):
        sensor.EvalUniquePeriodicDiscreteUpdate(context)


@pytest.mark.parametrize("N", [1, 2])
def test_a_sample_for_a_full_buffer_raises_naming_the_vehicle(N):
    """A (hand-set) full buffer of samples not yet due: the next sample to buffer overflows it
    and the update raises, naming the vehicle in a batch (nothing written past the buffer)."""
    config = channel(sample_period=0.01, latency=0.02)  # a buffer of 2
    sensor = PositionSensor(config, seed=list(range(N)) if N > 1 else 0)
    context = sensor.CreateDefaultContext()
    sensor.get_pose_input_port().FixValue(context, np.tile(true_pose(0.0), N))
    if N > 1:
        sensor.GetInputPort("active").FixValue(context, np.ones(N))
    full = N - 1  # the last vehicle's buffer is full
    pending = np.zeros((N, 2, 3))
    pending[full] = [[5.0, 0.1, 0.2], [6.0, 0.3, 0.4]]
    bookkeeping = np.tile([0.0, 1.0], (N, 1))
    bookkeeping[full, 0] = 2.0
    context.SetDiscreteState(sensor._pending_index, pending.reshape(-1))
    context.SetDiscreteState(sensor._bookkeeping_index, bookkeeping.reshape(-1))
    context.SetTime(0.01)
    which = r" \(vehicle 1\)" if N > 1 else ""
    with pytest.raises(RuntimeError, match=rf"position: pending-sample buffer overflow at "
                                           rf"t = 0.01{which} \(capacity 2\)"):
        sensor.EvalUniquePeriodicDiscreteUpdate(context)


def test_heading_channel_measures_psi_unwrapped():
    period, latency = 0.02, 0.005
    sensor = HeadingSensor(channel(sample_period=period, latency=latency))
    assert [sensor.get_output_port(i).get_name() for i in range(3)] == [
        "heading_measurement", "heading_time", "heading_count"]
    assert sensor.get_measurement_output_port().size() == 1
    times = mid_period_times(period, 60)  # psi reaches 0.2 + 5 * 1.17 > pi: never wrapped
    counts, stamps, values = run_channel(sensor, times)
    taken = np.floor((times - latency) / period) * period
    np.testing.assert_array_equal(counts, np.floor((times - latency) / period) + 1)
    np.testing.assert_allclose(stamps, taken, atol=1e-12)
    np.testing.assert_allclose(values[:, 0], true_pose(taken)[:, 2], atol=1e-12)
    assert values[-1, 0] > math.pi


def test_ports_and_no_direct_feedthrough():
    sensor = PositionSensor(channel(sample_period=0.1, latency=0.03))
    assert sensor.get_pose_input_port().get_name() == "pose"
    assert sensor.get_pose_input_port().size() == 3
    names = [(sensor.get_output_port(i).get_name(), sensor.get_output_port(i).size())
             for i in range(sensor.num_output_ports())]
    assert names == [("position_measurement", 2), ("position_time", 1), ("position_count", 1)]
    assert not sensor.HasAnyDirectFeedthrough()


def test_dropped_samples_are_never_delivered_and_their_fraction_is_the_probability():
    period, latency, probability, num = 0.01, 0.023, 0.3, 2000
    sensor = PositionSensor(channel(sample_period=period, latency=latency,
                                    dropout_probability=probability), seed=4)
    times = mid_period_times(period, num)
    counts, stamps, values = run_channel(sensor, times)
    # At read i the newest deliverable sample is j = floor((t_i - L) / T) (= i - 2 here).
    newest = np.floor((times - latency) / period).astype(int)
    steps = np.diff(np.concatenate(([0.0], counts)))
    assert set(np.unique(steps)) <= {0.0, 1.0}
    dropped = steps == 0.0
    for j, step, stamp, value in zip(newest, steps, stamps, values):
        if step == 1.0:  # sample j arrived, with its own timestamp and value
            assert stamp == pytest.approx(j * period, abs=1e-12)
            np.testing.assert_allclose(value, true_pose(j * period)[:2], atol=1e-12)
    # The reads with no step are exactly the samples the sensor's draws drop (sample j = i - 2).
    np.testing.assert_array_equal(dropped[newest >= 0],
                                  [sensor.sample(j).dropped for j in newest[newest >= 0]])
    # Fraction within 4 binomial standard deviations (0.010) of 0.3.
    fraction = 1.0 - counts[-1] / (newest[-1] + 1)
    assert abs(fraction - probability) < 4 * math.sqrt(probability * (1 - probability) / num)
    # The held value stays the last delivered one through a dropout.
    for i in np.flatnonzero(dropped[1:]) + 1:
        assert stamps[i] == stamps[i - 1]


def test_outliers_have_the_stated_fraction_and_size():
    period, probability, num = 0.01, 0.2, 2000
    outlier_std = np.array([0.5, 2.0])
    sensor = PositionSensor(channel(sample_period=period, noise_std=[1e-4, 1e-4],
                                    outlier_probability=probability,
                                    outlier_std=list(outlier_std)), seed=7)
    counts, stamps, values = run_channel(sensor, mid_period_times(period, num))
    assert counts[-1] == num
    errors = values - true_pose(stamps)[:, :2]
    # Noise is 1e-4; an outlier's error is N(0, 0.5^2) or N(0, 2^2): 1 cm separates them (an
    # outlier under 1 cm on both axes has probability ~ 1e-4).
    flagged = np.any(np.abs(errors) > 0.01, axis=1)
    np.testing.assert_array_equal(flagged, [sensor.sample(k).outlier for k in range(num)])
    assert abs(flagged.mean() - probability) < 4 * math.sqrt(probability * (1 - probability) / num)
    # Size: the outliers' standard deviation within 15 % (about 400 outliers: 3.5 % standard
    # error); the other samples carry only the 1e-4 noise.
    np.testing.assert_allclose(errors[flagged].std(axis=0), outlier_std, rtol=0.15)
    assert np.all(np.abs(errors[~flagged]) < 1e-3)


def test_every_sample_is_an_outlier_at_probability_one():
    sensor = PositionSensor(channel(outlier_probability=1.0, outlier_std=[1.0, 1.0]))
    assert all(sensor.sample(k).outlier for k in range(200))
    assert not any(PositionSensor(channel()).sample(k).outlier for k in range(200))


def test_bias_is_added_to_every_sample():
    period, latency, bias = 0.05, 0.05, np.array([0.1, -0.2])
    sensor = PositionSensor(channel(sample_period=period, latency=latency, bias=list(bias)))
    counts, stamps, values = run_channel(sensor, mid_period_times(period, 40))
    delivered = counts > 0
    np.testing.assert_allclose(
        values[delivered] - true_pose(stamps[delivered])[:, :2],
        np.tile(bias, (delivered.sum(), 1)), atol=1e-12)


def test_noise_has_the_stated_size():
    period, num, std = 0.01, 2000, np.array([0.01, 0.02])
    sensor = PositionSensor(channel(sample_period=period, noise_std=list(std)), seed=11)
    counts, stamps, values = run_channel(sensor, mid_period_times(period, num))
    errors = values - true_pose(stamps)[:, :2]
    # Mean within 4 standard errors of zero; std within 7 % (1.6 % standard error).
    assert np.all(np.abs(errors.mean(axis=0)) < 4 * std / math.sqrt(num))
    np.testing.assert_allclose(errors.std(axis=0), std, rtol=0.07)


def noisy_config():
    return channel(sample_period=0.01, latency=0.015, noise_std=[0.01, 0.01],
                   dropout_probability=0.1, outlier_probability=0.1, outlier_std=[0.3, 0.3])


def test_same_seed_same_measurements_other_seed_different():
    times = mid_period_times(0.01, 300)
    first = run_channel(PositionSensor(noisy_config(), seed=5), times)
    second = run_channel(PositionSensor(noisy_config(), seed=5), times)
    other = run_channel(PositionSensor(noisy_config(), seed=6), times)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[2], other[2])
    assert not np.array_equal(first[0], other[0])


def test_draws_are_a_pure_function_of_seed_stream_and_index():
    sensor = PositionSensor(noisy_config(), seed=5)
    forward = [sensor.sample(k) for k in range(50)]
    backward = [sensor.sample(k) for k in reversed(range(50))][::-1]
    for a, b in zip(forward, backward):
        assert a.dropped == b.dropped and a.outlier == b.outlier
        np.testing.assert_array_equal(a.error, b.error)
    # The position and heading channels use different streams: independent noise.
    heading = HeadingSensor(channel(noise_std=[0.01]), seed=5)
    position = PositionSensor(channel(noise_std=[0.01, 0.01]), seed=5)
    assert heading.sample(3).error[0] != position.sample(3).error[0]
    assert heading.stream != position.stream


@pytest.mark.parametrize("fields, num_components, message", [
    ({"latency": -0.1}, 2, "position.latency must be >= 0, got -0.1"),
    ({"latency": 6.0}, 2, "position.latency must be <= max_latency (5.0), got 6.0"),
    ({"latency": 0.5, "max_latency": 0.2}, 2, "position.latency must be <= max_latency (0.2)"),
    ({"max_latency": -1.0}, 2, "position.max_latency must be >= 0"),
    ({"latency": float("nan")}, 2, "position.latency must be a finite number"),
    ({"outlier_probability": 1.5}, 2, "position.outlier_probability must be in [0, 1], got 1.5"),
    ({"outlier_probability": -0.1}, 2, "position.outlier_probability must be in [0, 1], got -0.1"),
    ({"dropout_probability": 1.0}, 2, "position.dropout_probability must be in [0, 1), got 1.0"),
    ({"dropout_probability": -0.2}, 2, "position.dropout_probability must be in [0, 1), got -0.2"),
    ({"sample_period": 0.0}, 2, "position.sample_period must be > 0, got 0.0"),
    ({"sample_period": -0.1}, 2, "position.sample_period must be > 0"),
    ({"sample_period": float("inf")}, 2, "position.sample_period must be a finite number"),
    ({"noise_std": [0.1]}, 2, "position.noise_std must have 2 entries"),
    ({"bias": [0.0, 0.0, 0.0]}, 2, "position.bias must have 2 entries"),
    ({"outlier_std": [0.1, 0.1]}, 1, "position.outlier_std must have 1 entries"),
    ({"noise_std": [float("nan"), 0.0]}, 2, "position.noise_std[0] must be a finite number"),
    ({"noise_std": [0.0, -0.01]}, 2, "position.noise_std[1] must be >= 0"),
    ({"outlier_std": [-1.0, 0.0]}, 2, "position.outlier_std[0] must be >= 0"),
    ({"bias": [0.0, float("inf")]}, 2, "position.bias[1] must be a finite number"),
    ({"enabled": "yes"}, 2, "position.enabled must be true or false"),
])
def test_bad_configurations_are_rejected_with_the_field_named(fields, num_components, message):
    config = channel(**fields)
    with pytest.raises(ValueError) as error:
        config.validate(num_components, "position")
    assert message in str(error.value)


def test_good_configurations_pass_and_the_systems_validate():
    channel(latency=5.0, outlier_probability=1.0, noise_std=[0.0, 0.1]).validate(2, "position")
    with pytest.raises(ValueError, match="heading.latency must be >= 0"):
        HeadingSensor(channel(latency=-1.0))
    config = PoseSensorsConfig()
    config.validate()
    config.heading.outlier_probability = 2.0
    with pytest.raises(ValueError, match=r"pose_sensors\.heading\.outlier_probability"):
        config.validate("pose_sensors")
    with pytest.raises(ValueError, match="components"):
        SampledPoseChannel(channel(), "bad", (3,))


def test_config_loads_from_yaml_with_independent_channels():
    config = yaml_load_typed(schema=PoseSensorsConfig, data="""
position: {enabled: true, sample_period: 0.1, latency: 0.1, noise_std: [0.02, 0.02],
           dropout_probability: 0.05, outlier_probability: 0.01, outlier_std: [0.5, 0.5]}
heading: {enabled: true, sample_period: 0.02, latency: 0.02, noise_std: [0.002]}
""")
    config.validate()
    assert config.position.latency == 0.1 and config.position.outlier_std == [0.5, 0.5]
    assert config.heading.sample_period == 0.02 and config.heading.noise_std == [0.002]
    assert config.heading.bias == [0.0] and config.heading.max_latency == 5.0
    assert not PoseSensorsConfig().position.enabled and not PoseSensorsConfig().heading.enabled


def test_add_pose_sensors_and_the_measured_pose():
    period = 0.1

    def measured_at(t, config):
        builder = DiagramBuilder()
        source = pose_source(builder)
        position, heading = add_pose_sensors(builder, source.get_output_port(), config, seed=1)
        port = add_measured_pose(builder, source.get_output_port(), position, heading)
        diagram = builder.Build()
        simulator = Simulator(diagram)
        simulator.AdvanceTo(t)
        return position, heading, port.Eval(port.get_system().GetMyContextFromRoot(
            simulator.get_context()))

    config = PoseSensorsConfig()
    config.position = channel(sample_period=period, noise_std=[0.0, 0.0])
    position, heading, pose = measured_at(0.245, config)
    assert heading is None and position.get_name() == "position_sensor"
    # Held position of sample 2 (t = 0.2), exact heading at t = 0.245.
    np.testing.assert_allclose(pose, np.append(true_pose(0.2)[:2], true_pose(0.245)[2]),
                               atol=1e-12)

    config.heading = channel(sample_period=0.04, latency=0.01)
    position, heading, pose = measured_at(0.245, config)
    assert heading.get_name() == "heading_sensor"
    # Heading sample 5 (taken at 0.2) was delivered at 0.21; sample 6 (0.24) arrives at 0.25.
    np.testing.assert_allclose(pose, np.append(true_pose(0.2)[:2], true_pose(0.2)[2]),
                               atol=1e-12)

    builder = DiagramBuilder()
    source = pose_source(builder)
    assert add_pose_sensors(builder, source.get_output_port(), PoseSensorsConfig()) == (None, None)
    assert add_measured_pose(builder, source.get_output_port(), None, None) is \
        source.get_output_port()
