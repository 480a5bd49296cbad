"""Tests of the ocean-current sources (Eq. 36): statistics against the discrete-time theory,
determinism, ports and configuration errors."""

import dataclasses
import math

import numpy as np
import pytest

from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from auv_drake.blocks.current import (
    ConstantCurrent,
    ConstantCurrentConfig,
    GaussMarkovCurrentConfig,
    GaussMarkovCurrentLinearSystem,
    OceanCurrent,
    gauss_markov_matrices,
    make_current_source,
    noise_sample,
)

# Error-controlled RK3, as the paper scenario uses.
RK3 = SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-4, max_step_size=0.1)


def simulate_speed(config: GaussMarkovCurrentConfig, duration: float):
    """Simulates the current alone; returns the speed V_c and the held noise logged every h."""
    builder = DiagramBuilder()
    current = builder.AddSystem(GaussMarkovCurrentLinearSystem(config))
    speed_log = builder.AddSystem(VectorLogSink(1, publish_period=config.sampling_period))
    noise_log = builder.AddSystem(VectorLogSink(1, publish_period=config.sampling_period))
    builder.Connect(current.get_speed_output_port(), speed_log.get_input_port())
    builder.Connect(current.get_noise_output_port(), noise_log.get_input_port())
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(RK3, simulator)
    simulator.AdvanceTo(duration)
    speed = speed_log.FindLog(simulator.get_context())
    noise = noise_log.FindLog(simulator.get_context())
    return speed.sample_times(), speed.data()[0], noise.data()[0]


def test_config_defaults_are_the_papers():
    config = GaussMarkovCurrentConfig()
    config.validate()
    assert (config.mu, config.noise_mean, config.noise_variance) == (3.0, -1.5, 1.0)
    assert config.direction == pytest.approx(math.pi / 4)
    assert config.sampling_period == 0.1
    assert config.seed == 0
    # The initial speed is the stationary mean -1.5 / 3.
    assert config.initial_speed == pytest.approx(config.noise_mean / config.mu)
    assert not config.noise_variance_is_intensity


def test_stationary_variance_matches_a_direct_sum():
    # Independent of the closed form: V_inf = sum_j a^j (1-a)/mu (w_j - mean), so
    # Var = sigma^2 ((1-a)/mu)^2 sum_j a^(2j).
    config = GaussMarkovCurrentConfig()
    a = math.exp(-config.mu * config.sampling_period)
    gain = (1 - a) / config.mu
    direct = config.noise_variance * gain**2 * sum(a ** (2 * j) for j in range(2000))
    assert config.stationary_variance() == pytest.approx(direct, rel=1e-12)
    assert config.stationary_variance() == pytest.approx(0.016542781513702, rel=1e-9)
    assert config.stationary_mean() == pytest.approx(-0.5)


def test_intensity_reading_tends_to_q_over_two_mu():
    config = GaussMarkovCurrentConfig(noise_variance_is_intensity=True)
    assert config.held_sample_variance() == pytest.approx(1.0 / 0.1)
    assert config.stationary_variance() == pytest.approx(0.16542781513702, rel=1e-9)
    fine = dataclasses.replace(config, sampling_period=1e-4)
    assert fine.stationary_variance() == pytest.approx(1.0 / (2 * 3.0), rel=1e-6)


def test_noise_sample_is_a_pure_function_of_seed_and_index():
    config = GaussMarkovCurrentConfig()
    forwards = [noise_sample(config, k) for k in range(50)]
    backwards = [noise_sample(config, k) for k in reversed(range(50))][::-1]
    assert forwards == backwards
    other = [noise_sample(dataclasses.replace(config, seed=1), k) for k in range(50)]
    assert forwards != other
    assert len(set(forwards)) == 50


@pytest.mark.slow
@pytest.mark.parametrize("is_intensity", [False, True])
def test_long_run_statistics_match_discrete_time_theory(is_intensity):
    config = GaussMarkovCurrentConfig(noise_variance_is_intensity=is_intensity)
    duration = 3000.0
    t, speed, _ = simulate_speed(config, duration)
    assert t[-1] == pytest.approx(duration)
    n = speed.size
    a = config.discrete_pole()
    variance = config.stationary_variance()
    # AR(1) with pole a: the sample mean has variance Var/N (1+a)/(1-a) (N/6.7 effective samples)
    # and the sample variance has variance 2 Var^2/N (1+a^2)/(1-a^2). Allow 4 standard deviations.
    mean_sd = math.sqrt(variance / n * (1 + a) / (1 - a))
    variance_sd = variance * math.sqrt(2.0 / n * (1 + a**2) / (1 - a**2))
    assert abs(speed.mean() - config.stationary_mean()) < 4 * mean_sd
    assert abs(speed.var() - variance) < 4 * variance_sd
    # Lag-one autocorrelation a, standard deviation about sqrt((1 - a^2) / N).
    lag_one = np.corrcoef(speed[:-1], speed[1:])[0, 1]
    assert abs(lag_one - a) < 4 * math.sqrt((1 - a**2) / n)


def test_simulation_follows_the_exact_discrete_recursion():
    # V_{k+1} = a V_k + (1-a)/mu w_k with w_k = noise_sample(config, k): checks that sample k is
    # held on [k h, (k+1) h) and that the integrator steps on the sample times. A one-sample
    # misalignment would give errors of order (1-a)/mu * sigma = 0.09 m/s.
    config = GaussMarkovCurrentConfig(seed=3)
    t, speed, logged_noise = simulate_speed(config, 200.0)
    k = np.round(t / config.sampling_period).astype(int)
    noise = np.array([noise_sample(config, i) for i in k])
    a = config.discrete_pole()
    predicted = a * speed[:-1] + (1 - a) / config.mu * noise[:-1]
    assert np.max(np.abs(predicted - speed[1:])) < 1e-4
    # The logger publishes at k h before that time's discrete update: it sees w_{k-1}.
    np.testing.assert_array_equal(logged_noise[1:], noise[:-1])


def test_same_seed_same_trajectory_bit_for_bit():
    config = GaussMarkovCurrentConfig(seed=7)
    _, first, _ = simulate_speed(config, 100.0)
    _, second, _ = simulate_speed(config, 100.0)
    np.testing.assert_array_equal(first, second)
    _, different, _ = simulate_speed(dataclasses.replace(config, seed=8), 100.0)
    assert not np.array_equal(first, different)


def test_current_output_is_speed_along_the_direction():
    config = GaussMarkovCurrentConfig(direction=0.3, initial_speed=0.7)
    current = GaussMarkovCurrentLinearSystem(config)
    context = current.CreateDefaultContext()
    np.testing.assert_allclose(current.get_current_output_port().Eval(context),
                               [0.7 * math.cos(0.3), 0.7 * math.sin(0.3), 0.0])
    np.testing.assert_allclose(current.get_speed_output_port().Eval(context), [0.7])
    assert [current.get_output_port(i).get_name() for i in range(current.num_output_ports())] == [
        "current", "speed", "noise"]
    assert current.GetOutputPort("current").get_index() == (
        current.get_current_output_port().get_index())
    assert current.num_input_ports() == 0
    # The current reads the continuous state only: changing the held noise does not change it.
    context.get_mutable_discrete_state(0).SetAtIndex(0, 123.0)
    np.testing.assert_allclose(current.get_current_output_port().Eval(context)[0],
                               0.7 * math.cos(0.3))
    # Eq. 36: V_c_dot = w - mu V_c, so d(V_c_dot)/dV_c = -mu.
    derivatives = current.EvalTimeDerivatives(context).CopyToVector()
    assert derivatives[0] == pytest.approx(123.0 - 3.0 * 0.7)
    context.SetContinuousState([0.2])
    assert current.EvalTimeDerivatives(context).CopyToVector()[0] == pytest.approx(123.0 - 0.6)


def test_initialization_holds_the_sample_of_the_start_time():
    config = GaussMarkovCurrentConfig()
    current = GaussMarkovCurrentLinearSystem(config)
    assert current.config == config and current.sample_index(12.34) == 123
    simulator = Simulator(current)
    simulator.get_mutable_context().SetTime(12.34)
    simulator.Initialize()
    held = simulator.get_context().get_discrete_state(0).GetAtIndex(0)
    assert held == noise_sample(config, 123)
    assert current.get_noise_output_port().Eval(simulator.get_context())[0] == held
    default_context = current.CreateDefaultContext()
    assert default_context.get_discrete_state(0).GetAtIndex(0) == noise_sample(config, 0)


@pytest.mark.parametrize("field, value, message", [
    ("sampling_period", 0.0, "GaussMarkovCurrentConfig.sampling_period must be > 0"),
    ("sampling_period", -0.1, "GaussMarkovCurrentConfig.sampling_period must be > 0"),
    ("noise_variance", -1.0, "GaussMarkovCurrentConfig.noise_variance must be >= 0"),
    ("mu", 0.0, "GaussMarkovCurrentConfig.mu must be > 0"),
    ("mu", -3.0, "GaussMarkovCurrentConfig.mu must be > 0"),
    ("seed", -1, "GaussMarkovCurrentConfig.seed"),
    ("direction", math.nan, "GaussMarkovCurrentConfig.direction"),
])
def test_bad_config_names_the_field(field, value, message):
    config = dataclasses.replace(GaussMarkovCurrentConfig(), **{field: value})
    with pytest.raises(ValueError, match=message):
        config.validate()
    with pytest.raises(ValueError, match=message):
        GaussMarkovCurrentLinearSystem(config)


def test_yaml_loading():
    config = yaml_load_typed(schema=GaussMarkovCurrentConfig,
                             data="mu: 2.0\nseed: 5\nnoise_variance_is_intensity: true\n")
    assert (config.mu, config.seed, config.noise_variance_is_intensity) == (2.0, 5, True)
    assert config.noise_mean == -1.5
    with pytest.raises(RuntimeError, match="sampling_perod"):
        yaml_load_typed(schema=GaussMarkovCurrentConfig, data="sampling_perod: 0.1\n")


def test_constant_current():
    zero = ConstantCurrent()
    np.testing.assert_array_equal(zero.get_current_output_port().Eval(zero.CreateDefaultContext()),
                                  np.zeros(3))
    current = ConstantCurrent([0.3, -0.2, 0.0])
    context = current.CreateDefaultContext()
    np.testing.assert_array_equal(current.GetOutputPort("current").Eval(context), [0.3, -0.2, 0.0])
    context.get_mutable_numeric_parameter(0).SetFromVector([1.0, 2.0, 0.0])
    np.testing.assert_array_equal(current.get_current_output_port().Eval(context), [1.0, 2.0, 0.0])
    symbolic = current.ToSymbolic()
    value = symbolic.get_current_output_port().Eval(symbolic.CreateDefaultContext())
    assert [v.Evaluate() for v in value] == [0.3, -0.2, 0.0]
    with pytest.raises(ValueError, match="ConstantCurrentConfig.velocity_world must have 3"):
        ConstantCurrent([1.0, 2.0])
    with pytest.raises(ValueError, match=r"ConstantCurrentConfig.velocity_world\[1\]"):
        ConstantCurrent([1.0, math.inf, 0.0])


def test_make_current_source():
    assert isinstance(make_current_source(GaussMarkovCurrentConfig()),
                      GaussMarkovCurrentLinearSystem)
    constant = make_current_source(ConstantCurrentConfig(velocity_world=[0.1, 0.0, 0.0]))
    np.testing.assert_array_equal(
        constant.get_current_output_port().Eval(constant.CreateDefaultContext()), [0.1, 0.0, 0.0])
    zero = make_current_source(None)
    np.testing.assert_array_equal(zero.GetOutputPort("current").Eval(zero.CreateDefaultContext()),
                                  np.zeros(3))
    with pytest.raises(TypeError, match="make_current_source"):
        make_current_source(3.0)


# -- N vehicles' currents in one system ---------------------------------------------------------

def test_n_vehicle_current_equals_one_current_per_vehicle():
    configs = [GaussMarkovCurrentConfig(seed=3), ConstantCurrentConfig([0.2, -0.1, 0.0]), None,
               GaussMarkovCurrentConfig(seed=5, direction=1.0, mu=2.0, initial_speed=0.3)]
    N = len(configs)
    block = OceanCurrent(configs, duration=1.0)
    assert block.GetInputPort("active").size() == N
    assert block.get_current_output_port().size() == 3 * N
    np.testing.assert_array_equal(block.CreateDefaultContext().get_continuous_state_vector()
                                  .CopyToVector(), [-0.5, 0.0, 0.0, 0.3])
    simulator = Simulator(block)
    context = simulator.get_mutable_context()
    block.GetInputPort("active").FixValue(context, [1.0, 1.0, 1.0, 0.0])
    context.SetTime(0.73)
    speeds = np.array([0.11, 0.0, 0.0, -0.27])
    context.SetContinuousState(speeds)
    simulator.Initialize()  # holds sample k = 7 (and k = 20 beyond the drawn table)
    noise = context.get_discrete_state(0).CopyToVector()
    derivatives = block.EvalTimeDerivatives(context).CopyToVector()
    current = block.get_current_output_port().Eval(context).reshape(N, 3)
    for i in (0, 3):
        single = GaussMarkovCurrentLinearSystem(configs[i])
        one = single.CreateDefaultContext()
        single.GetMutableSubsystemContext(single.linear_system, one).SetContinuousState(
            [speeds[i]])
        assert noise[i] == noise_sample(configs[i], 7)
        np.testing.assert_allclose(current[i], single.get_current_output_port().Eval(one),
                                   rtol=1e-15, atol=1e-17)
        A, B, _, _ = gauss_markov_matrices(configs[i])
        expected = A[0, 0] * speeds[i] + B[0, 0] * noise[i]
        assert derivatives[i] == (expected if i == 0 else 0.0)  # vehicle 3 is frozen
    np.testing.assert_array_equal(current[1], [0.2, -0.1, 0.0])
    np.testing.assert_array_equal(current[2], np.zeros(3))
    assert noise[1] == noise[2] == 0.0
    context.SetTime(2.05)  # beyond the samples drawn at construction
    simulator.Initialize()
    assert context.get_discrete_state(0).CopyToVector()[3] == noise_sample(configs[3], 20)


def test_n_vehicle_current_refuses_mixed_periods_and_other_configs():
    with pytest.raises(ValueError, match="share sampling_period"):
        OceanCurrent([GaussMarkovCurrentConfig(), GaussMarkovCurrentConfig(sampling_period=0.2)])
    with pytest.raises(TypeError, match="vehicle 1's current"):
        OceanCurrent([None, "calm"])
    assert not OceanCurrent([GaussMarkovCurrentConfig()]).HasInputPort("active")
