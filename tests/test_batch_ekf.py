"""The EKF N wide: N one-vehicle ExtendedKalmanFilter blocks and one built for N vehicles
fed identical inputs (per vehicle its own pose, thrust and measurements: dropouts and outliers on
some vehicles only, a latency that forces replays, a fix older than the history) agree at every
update, state and outputs; a frozen vehicle holds; bad configs raise."""

import os

import numpy as np
import pytest

from auv_drake.blocks.ekf import (
    MAX_BATCH_HISTORY_FLOATS,
    ExtendedKalmanFilter,
    ExtendedKalmanFilterConfig,
)
from auv_drake.model.vehicle import VehicleConfig
from auv_drake.simulation.scenario import load_scenario

SCENARIOS = os.path.join(os.path.dirname(__file__), "..", "diagrams", "scenarios")
MEASUREMENTS = ("position_measurement", "position_time", "position_count",
                "heading_measurement", "heading_time", "heading_count")


def preset(name):
    scenario = load_scenario(os.path.join(SCENARIOS, f"{name}.yaml"))
    return scenario.ekf, scenario.pose_sensors


class Channel:
    """A sampled channel as the pose sensors deliver it: sample j taken at j period, delivered
    at j period + latency unless dropped; the newest delivery's value, time and count."""

    def __init__(self, period, latency, noise, drop, outlier, components, rng):
        self.period, self.latency, self.noise = period, latency, noise
        self.drop, self.outlier, self.components, self.rng = drop, outlier, components, rng
        self.next_sample, self.count = 0, 0
        self.value, self.time = np.zeros(len(components)), 0.0

    def at(self, t, pose_of):
        while self.next_sample * self.period + self.latency <= t + 1e-9:
            taken = self.next_sample * self.period
            self.next_sample += 1
            noise = self.noise * self.rng.standard_normal(len(self.components))
            if self.rng.uniform() < self.drop:
                continue
            if self.rng.uniform() < self.outlier:
                noise = noise + 0.5
            self.value = pose_of(taken)[list(self.components)] + noise
            self.time, self.count = taken, self.count + 1
        return self.value, self.time, self.count


def input_sequences(sensors, num_vehicles, steps, period, seed=0):
    """Per update k and vehicle i the inputs {port: value} (the single filter's sizes)."""
    rng = np.random.default_rng(seed)
    sequences = []
    for vehicle in range(num_vehicles):
        phase, speed = rng.uniform(0, 2 * np.pi), rng.uniform(0.2, 0.6)

        def pose_of(t, phase=phase, speed=speed):
            return np.array([2 * np.sin(speed * t + phase), np.cos(2 * speed * t), 0.3 * t + phase])

        # Vehicle 0 clean; the others with dropouts (1 from the start: a late initialisation)
        # and outliers of their own.
        drop = (0.0, 0.5, 0.2, 0.3)[vehicle % 4]
        outlier = (0.0, 0.0, 0.1, 0.05)[vehicle % 4]
        channels = [Channel(getattr(sensors, name).sample_period, getattr(sensors, name).latency,
                            noise, drop, outlier, components, rng)
                    for name, noise, components in (("position", 0.01, (0, 1)),
                                                    ("heading", 0.002, (2,)))]
        steps_inputs = []
        for k in range(steps):
            t = k * period
            inputs = {"thrust_command": rng.uniform(-60, 60, 4)}
            for name, channel in zip(("position", "heading"), channels):
                value, taken, count = channel.at(t, pose_of)
                inputs[f"{name}_measurement"] = value.copy()
                inputs[f"{name}_time"] = np.array([taken])
                inputs[f"{name}_count"] = np.array([float(count)])
            if vehicle == 3 and k == steps // 2:  # a fix older than the history: dropped
                inputs["heading_time"] = np.array([t - 10.0])
                inputs["heading_count"] = inputs["heading_count"] + 100.0
            steps_inputs.append(inputs)
        sequences.append(steps_inputs)
    return sequences


def step(system, context):
    """One periodic update of ``system`` at the context's time, written into the context."""
    discrete_state = context.get_discrete_state().Clone()
    system._update(context, discrete_state)
    context.SetDiscreteState(discrete_state)


def outputs(system, context):
    return {system.get_output_port(i).get_name():
            np.array(system.get_output_port(i).Eval(context))
            for i in range(system.num_output_ports())}


def run_both(params, sensors, num_vehicles=4, steps=80, active=None):
    """Drive N singles and one batch with the same inputs; yields (k, singles, batch) states
    and outputs after each update (outputs at half a period later)."""
    vehicle = VehicleConfig()
    singles = [ExtendedKalmanFilter(vehicle, params) for _ in range(num_vehicles)]
    single_contexts = [single.CreateDefaultContext() for single in singles]
    batch = ExtendedKalmanFilter(vehicle, params, batch_size=num_vehicles)
    batch_context = batch.CreateDefaultContext()
    h = params.prediction_period
    sequences = input_sequences(sensors, num_vehicles, steps, h)
    flags = np.ones(num_vehicles) if active is None else np.asarray(active, float)
    batch.GetInputPort("active").FixValue(batch_context, flags)
    for k in range(steps):
        for name in MEASUREMENTS + ("thrust_command",):
            batch.GetInputPort(name).FixValue(batch_context, np.concatenate(
                [sequences[i][k][name] for i in range(num_vehicles)]))
            for i, (single, context) in enumerate(zip(singles, single_contexts)):
                single.GetInputPort(name).FixValue(context, sequences[i][k][name])
        for system, context in [(batch, batch_context)] + list(zip(singles, single_contexts)):
            context.SetTime(k * h)
            step(system, context)
            context.SetTime((k + 0.5) * h)
        yield k, singles, single_contexts, batch, batch_context


def assert_batch_equals_singles(params, sensors, num_vehicles=4, steps=80):
    dropped_total = None
    for k, singles, single_contexts, batch, batch_context in run_both(
            params, sensors, num_vehicles, steps):
        batch_outputs = outputs(batch, batch_context)
        for i, (single, context) in enumerate(zip(singles, single_contexts)):
            for group in range(4):
                expected = np.array(context.get_discrete_state(group).get_value())
                got = np.array(batch_context.get_discrete_state(group).get_value()).reshape(
                    num_vehicles, -1)[i]
                np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15,
                                           err_msg=f"step {k}, vehicle {i}, group {group}")
            for name, value in outputs(single, context).items():
                np.testing.assert_allclose(
                    batch_outputs[name].reshape(num_vehicles, -1)[i], value, rtol=1e-12,
                    atol=1e-15, err_msg=f"step {k}, vehicle {i}, output {name}")
        bookkeeping = np.array(batch_context.get_discrete_state(1).get_value()).reshape(
            num_vehicles, 8)
        dropped_total = bookkeeping[:, 3]
    # The inputs did exercise what they were meant to: per-vehicle drops of a stale fix.
    assert dropped_total[3] >= 1 and dropped_total[0] == 0
    assert set(batch_outputs) == set(outputs(singles[0], single_contexts[0]))


@pytest.mark.parametrize("name", ["acoustic_10hz", "tank_mocap"])
def test_batch_equals_singles_on_the_presets(name):
    params, sensors = preset(name)
    assert_batch_equals_singles(params, sensors)


def test_batch_equals_singles_on_the_default_config():
    _, sensors = preset("acoustic_10hz")
    assert_batch_equals_singles(ExtendedKalmanFilterConfig(), sensors, num_vehicles=5,
                                steps=60)


def test_batch_equals_singles_with_the_loss_states_alone_and_no_initialisation():
    params = ExtendedKalmanFilterConfig(estimate_thruster_loss=True,
                                        initialize_from_first_measurement=False,
                                        thruster_loss_noise_density=2.0)  # variance cap reached
    _, sensors = preset("tank_mocap")
    assert_batch_equals_singles(params, sensors, num_vehicles=4, steps=60)


def test_a_frozen_vehicle_holds_its_state_and_outputs():
    params, sensors = preset("acoustic_10hz")
    runs = list(zip(range(40), run_both(params, sensors, num_vehicles=3, steps=40,
                                        active=[1.0, 0.0, 1.0])))
    _, (_, singles, single_contexts, batch, batch_context) = runs[-1]
    initial = batch.CreateDefaultContext()
    for group in range(4):
        held = np.array(batch_context.get_discrete_state(group).get_value()).reshape(3, -1)
        start = np.array(initial.get_discrete_state(group).get_value()).reshape(3, -1)
        np.testing.assert_array_equal(held[1], start[1])
        for i in (0, 2):  # the running ones are unaffected
            np.testing.assert_allclose(
                held[i], single_contexts[i].get_discrete_state(group).get_value(), rtol=1e-12,
                atol=1e-15)
    pose = np.array(batch.GetOutputPort("pose_estimate").Eval(batch_context)).reshape(3, 3)
    np.testing.assert_array_equal(pose[1], params.initial_estimate[:3])


def test_a_vehicle_held_then_run_again_continues_as_a_filter_that_skipped_the_held_updates():
    """Vehicle 1 held for updates 10 to 19 (its history then spans fewer, older rows than the
    others'): afterwards it equals, bit for bit, a one-vehicle filter fed its inputs and not
    updated over the hold; the others equal their single runs."""
    params, sensors = preset("tank_mocap")
    num_vehicles, steps, h = 3, 40, params.prediction_period
    sequences = input_sequences(sensors, num_vehicles, steps, h)
    batch = ExtendedKalmanFilter(VehicleConfig(), params, batch_size=num_vehicles)
    batch_context = batch.CreateDefaultContext()
    singles = [ExtendedKalmanFilter(VehicleConfig(), params) for _ in range(num_vehicles)]
    single_contexts = [single.CreateDefaultContext() for single in singles]
    for k in range(steps):
        active = np.array([1.0, 0.0 if 10 <= k < 20 else 1.0, 1.0])
        batch.GetInputPort("active").FixValue(batch_context, active)
        for name in MEASUREMENTS + ("thrust_command",):
            batch.GetInputPort(name).FixValue(batch_context, np.concatenate(
                [sequences[i][k][name] for i in range(num_vehicles)]))
            for i, (single, context) in enumerate(zip(singles, single_contexts)):
                single.GetInputPort(name).FixValue(context, sequences[i][k][name])
        batch_context.SetTime(k * h)
        step(batch, batch_context)
        for i, (single, context) in enumerate(zip(singles, single_contexts)):
            if active[i]:
                context.SetTime(k * h)
                step(single, context)
    for group in range(4):
        got = np.array(batch_context.get_discrete_state(group).get_value()).reshape(
            num_vehicles, -1)
        for i, context in enumerate(single_contexts):
            np.testing.assert_array_equal(got[i], context.get_discrete_state(group).get_value(),
                                          err_msg=f"vehicle {i}, group {group}")


def test_a_vehicle_whose_log_overflows_raises_naming_it_and_leaves_the_others():
    """Updates repeated at one time with new fixes for vehicle 0 only: its log fills, and the
    update raises naming it instead of writing into vehicle 1's log."""
    params = ExtendedKalmanFilterConfig()
    batch = ExtendedKalmanFilter(VehicleConfig(), params, batch_size=2)
    context = batch.CreateDefaultContext()
    batch.GetInputPort("active").FixValue(context, np.ones(2))
    for name in MEASUREMENTS + ("thrust_command",):
        batch.GetInputPort(name).FixValue(context, np.zeros(batch.GetInputPort(name).size()))
    batch.GetInputPort("position_time").FixValue(context, [0.05, 0.0])
    batch.GetInputPort("heading_time").FixValue(context, [0.05, 0.0])
    context.SetTime(0.05)
    capacity = params.history_capacity()
    with pytest.raises(RuntimeError, match=rf"measurement log overflow at t = 0.05 \(vehicle 0\) "
                                           rf"\(capacity {2 * capacity}:"):
        for count in range(1, capacity + 2):
            for channel in ("position", "heading"):
                batch.GetInputPort(f"{channel}_count").FixValue(context, [count, 0.0])
            step(batch, context)
    log = np.array(context.get_discrete_state(3).get_value()).reshape(2, -1)
    np.testing.assert_array_equal(log[1], 0.0)
    assert np.count_nonzero(log[0].reshape(-1, 5)[:, 0] == 0.05) == 2 * capacity


def test_bad_configs_raise():
    vehicle = VehicleConfig()
    with pytest.raises(ValueError, match="history_length"):
        ExtendedKalmanFilter(vehicle, ExtendedKalmanFilterConfig(history_length=0.001),
                             batch_size=2)
    with pytest.raises(ValueError, match="batch_size"):
        ExtendedKalmanFilter(vehicle, ExtendedKalmanFilterConfig(), batch_size=0)
    big = ExtendedKalmanFilterConfig(history_length=20.0, estimate_current=True,
                                     estimate_disturbance=True, estimate_thruster_loss=True)
    rows = big.history_capacity() * (5 + 15 + 225)
    with pytest.raises(ValueError, match="smaller batch"):
        ExtendedKalmanFilter(vehicle, big, batch_size=MAX_BATCH_HISTORY_FLOATS // rows + 1)


def test_ports_are_the_single_filters_n_wide():
    params, _ = preset("acoustic_10hz")
    single = ExtendedKalmanFilter(VehicleConfig(), params)
    batch = ExtendedKalmanFilter(VehicleConfig(), params, batch_size=7)
    for kind in ("input", "output"):
        count = getattr(single, f"num_{kind}_ports")()
        sizes = {getattr(single, f"get_{kind}_port")(i).get_name():
                 getattr(single, f"get_{kind}_port")(i).size() for i in range(count)}
        batch_count = getattr(batch, f"num_{kind}_ports")()
        batch_sizes = {getattr(batch, f"get_{kind}_port")(i).get_name():
                       getattr(batch, f"get_{kind}_port")(i).size() for i in range(batch_count)}
        if kind == "input":
            assert batch_sizes.pop("active") == 7
        assert batch_sizes == {name: 7 * size for name, size in sizes.items()}


def test_one_vehicle_has_the_single_ports_and_no_active_input():
    params, _ = preset("acoustic_10hz")
    ekf = ExtendedKalmanFilter(VehicleConfig(), params)
    assert ekf.batch_size == 1 and ekf.active_input_port is None
    assert [ekf.get_input_port(i).get_name() for i in range(ekf.num_input_ports())] == list(
        MEASUREMENTS) + ["thrust_command"]
    assert [ekf.get_output_port(i).get_name() for i in range(ekf.num_output_ports())] == [
        "pose_estimate", "world_velocity_estimate", "covariance_diagonal",
        "dropped_measurement_count", "current_estimate", "disturbance_estimate",
        "model_force_estimate", "disturbance_force_estimate", "effectiveness_estimate"]
    x, P = ekf.estimate(ekf.CreateDefaultContext())
    assert x.shape == (params.state_size(),) and P.shape == (params.state_size(),) * 2


def test_a_batch_of_one_ekf_vehicle_runs_as_the_single_run():
    """One vehicle's filter has no active input: the batch wiring builds without it."""
    from auv_drake.simulation.batch import simulate_batch
    from auv_drake.simulation.run import run_scenario

    scenario = load_scenario(os.path.join(SCENARIOS, "tank_mocap.yaml"))
    scenario.duration = 0.5
    batch = simulate_batch([scenario], keep_logs=True)[0]
    single = run_scenario(scenario)
    for name in ("pose_estimate", "world_velocity_estimate", "current_estimate"):
        np.testing.assert_allclose(batch.log[name], single.log[name], rtol=0, atol=1e-9)
