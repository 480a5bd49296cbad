"""ThrusterDynamics: the config, the lag's step response and rate limit against hand calculation,
ports and feedthrough, scalar conversion and the traced (SymbolicVectorSystem) form."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from auv_drake.simulation.symbolic_blocks import SymbolicBlock, to_symbolic_vector_system
from auv_drake.blocks.thruster_dynamics import ThrusterDynamics, ThrusterDynamicsConfig


def test_config_defaults_yaml_and_validation():
    config = ThrusterDynamicsConfig()
    assert config.enabled is False
    assert config.time_constant == [0.15] * 4 and config.rate_limit == [400.0] * 4
    loaded = yaml_load_typed(schema=ThrusterDynamicsConfig, data="""
enabled: true
time_constant: [0.1, 0.2, 0.3, 0.4]
rate_limit: [100, 200, 300, 400]
""")
    loaded.validate()
    assert loaded.enabled and loaded.time_constant == [0.1, 0.2, 0.3, 0.4]
    for kwargs, field in [(dict(time_constant=[0.15] * 3), "time_constant"),
                          (dict(time_constant=[0.15, 0.0, 0.15, 0.15]), "time_constant"),
                          (dict(rate_limit=[400, 400, -1, 400]), "rate_limit"),
                          (dict(rate_limit=[400, math.inf, 400, 400]), "rate_limit"),
                          (dict(enabled=1), "enabled")]:
        with pytest.raises(ValueError, match=f"ThrusterDynamicsConfig.{field}"):
            ThrusterDynamicsConfig(**kwargs).validate()
    with pytest.raises(ValueError, match="time_constant"):
        ThrusterDynamics(ThrusterDynamicsConfig(time_constant=[-1.0] * 4))


def _step_response(command, config, times):
    """Delivered thrust at ``times`` for a constant command from zero thrust (RK3, tight)."""
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(command))
    lag = builder.AddSystem(ThrusterDynamics(config))
    builder.Connect(source.get_output_port(), lag.GetInputPort("commanded_thrust"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    simulator.get_mutable_integrator().set_maximum_step_size(1e-3)
    context = simulator.get_mutable_context()
    lag_context = lag.GetMyContextFromRoot(context)
    values = []
    for t in times:
        simulator.AdvanceTo(t)
        values.append(lag.GetOutputPort("thrust").Eval(lag_context).copy())
    return np.array(values)


def test_step_response_and_rate_limit_by_hand():
    tau, rate = 0.15, 400.0
    config = ThrusterDynamicsConfig(time_constant=[tau] * 4, rate_limit=[rate] * 4)
    times = [0.05, 0.1, 0.25, 0.5]
    # Thruster 1: 30 N, below rate * tau = 60 N: a pure first-order lag from the start.
    # Thruster 2: 100 N: slews at 400 N/s until 100 - u = 60 N (u = 40 N at t = 0.1 s), then the
    # lag, u = 100 - 60 exp(-(t - 0.1) / tau). Thrusters 3, 4: the mirror images.
    response = _step_response([30.0, 100.0, -30.0, -100.0], config, times)
    for k, t in enumerate(times):
        small = 30.0 * (1.0 - math.exp(-t / tau))
        large = rate * t if t <= 0.1 else 100.0 - 60.0 * math.exp(-(t - 0.1) / tau)
        np.testing.assert_allclose(response[k], [small, large, -small, -large], atol=1e-6,
                                   err_msg=f"t = {t}")
    assert response[0, 1] == pytest.approx(20.0, abs=1e-6)  # 400 N/s * 0.05 s


def test_per_thruster_parameters():
    config = ThrusterDynamicsConfig(time_constant=[0.1, 0.2, 0.4, 0.8],
                                    rate_limit=[1000.0, 1000.0, 1000.0, 10.0])
    response = _step_response([10.0] * 4, config, [0.2])[0]
    expected = [10.0 * (1.0 - math.exp(-0.2 / tau)) for tau in (0.1, 0.2, 0.4)] + [10.0 * 0.2]
    np.testing.assert_allclose(response, expected, atol=1e-6)


def test_ports_feedthrough_and_shortfall():
    lag = ThrusterDynamics(ThrusterDynamicsConfig())
    assert [lag.get_output_port(i).get_name() for i in range(lag.num_output_ports())] == [
        "thrust", "thrust_shortfall"]
    command = lag.GetInputPort("commanded_thrust").get_index()
    assert not lag.HasDirectFeedthrough(command, lag.GetOutputPort("thrust").get_index())
    assert lag.HasDirectFeedthrough(command, lag.GetOutputPort("thrust_shortfall").get_index())
    context = lag.CreateDefaultContext()
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector(), 0.0)
    context.SetContinuousState([10.0, -20.0, 5.0, 0.0])
    lag.GetInputPort("commanded_thrust").FixValue(context, [40.0, -20.0, -50.0, 100.0])
    np.testing.assert_array_equal(lag.GetOutputPort("thrust").Eval(context), [10, -20, 5, 0])
    np.testing.assert_array_equal(lag.GetOutputPort("thrust_shortfall").Eval(context),
                                  [30.0, 0.0, -55.0, 100.0])
    # (40 - 10) / 0.15 = 200; 0; -55 / 0.15 = -366.7; 100 / 0.15 = 666.7 -> 400.
    np.testing.assert_allclose(lag.EvalTimeDerivatives(context).CopyToVector(),
                               [200.0, 0.0, -55.0 / 0.15, 400.0], rtol=1e-14)


def test_autodiff_gradient_is_the_lag_or_zero_when_rate_limited():
    lag = ThrusterDynamics(ThrusterDynamicsConfig()).ToAutoDiffXd()
    context = lag.CreateDefaultContext()
    state = InitializeAutoDiff(np.array([10.0, 0.0, 0.0, 0.0]))
    context.SetContinuousState(state[:, 0])
    lag.GetInputPort("commanded_thrust").FixValue(
        context, np.array([AutoDiffXd(v) for v in [40.0, 1.0, -1.0, 100.0]]))
    derivatives = lag.EvalTimeDerivatives(context).CopyToVector()
    gradient = ExtractGradient(derivatives)
    # d(u_dot)/du = -1/tau where the lag acts, 0 where the rate limit holds (thruster 4).
    np.testing.assert_allclose(gradient, np.diag([-1 / 0.15, -1 / 0.15, -1 / 0.15, 0.0]))


def test_traced_block_matches_the_python_block():
    config = ThrusterDynamicsConfig(time_constant=[0.1, 0.15, 0.3, 0.05],
                                    rate_limit=[400.0, 100.0, 1000.0, 50.0])
    lag = ThrusterDynamics(config)
    traced = to_symbolic_vector_system(lag, output_names=["thrust", "thrust_shortfall"])
    assert isinstance(traced, SymbolicBlock)
    command = traced.GetInputPort("commanded_thrust").get_index()
    assert not traced.HasDirectFeedthrough(command, traced.GetOutputPort("thrust").get_index())
    assert traced.HasDirectFeedthrough(command,
                                       traced.GetOutputPort("thrust_shortfall").get_index())
    rng = np.random.default_rng(12)
    context = lag.CreateDefaultContext()
    traced_context = traced.CreateDefaultContext()
    for _ in range(50):
        state = rng.normal(scale=60.0, size=4)
        commanded = rng.normal(scale=60.0, size=4)
        context.SetContinuousState(state)
        traced.state_context(traced_context).SetContinuousState(state)
        lag.get_input_port(0).FixValue(context, commanded)
        traced.get_input_port(0).FixValue(traced_context, commanded)
        expected = lag.EvalTimeDerivatives(context).CopyToVector()
        got = traced.EvalTimeDerivatives(traced_context).CopyToVector()
        np.testing.assert_allclose(got[:4], expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(got[4:], 0.0)  # placeholders
        for name in ("thrust", "thrust_shortfall"):
            np.testing.assert_allclose(traced.GetOutputPort(name).Eval(traced_context),
                                       lag.GetOutputPort(name).Eval(context), rtol=1e-12)


def test_n_vehicles_give_the_rows_of_n_single_blocks():
    config = ThrusterDynamicsConfig(time_constant=[0.1, 0.15, 0.3, 0.05],
                                    rate_limit=[400.0, 100.0, 1000.0, 50.0])
    single = ThrusterDynamics(config)
    assert single.num_input_ports() == 1  # N = 1: no active port
    N = 3
    lag = ThrusterDynamics(config, batch_size=N)
    assert [lag.get_input_port(i).get_name() for i in range(lag.num_input_ports())] == [
        "commanded_thrust", "active"]
    assert lag.GetInputPort("active").size() == N
    assert lag.GetOutputPort("thrust_shortfall").size() == 4 * N
    rng = np.random.default_rng(5)
    state, commanded = rng.normal(scale=60.0, size=4 * N), rng.normal(scale=60.0, size=4 * N)
    context = lag.CreateDefaultContext()
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector(), 0.0)
    context.SetContinuousState(state)
    lag.GetInputPort("commanded_thrust").FixValue(context, commanded)
    lag.GetInputPort("active").FixValue(context, np.ones(N))
    derivatives = lag.EvalTimeDerivatives(context).CopyToVector()
    shortfall = lag.GetOutputPort("thrust_shortfall").Eval(context)
    single_context = single.CreateDefaultContext()
    for i in range(N):
        rows = slice(4 * i, 4 * i + 4)
        single_context.SetContinuousState(state[rows])
        single.GetInputPort("commanded_thrust").FixValue(single_context, commanded[rows])
        np.testing.assert_array_equal(
            derivatives[rows], single.EvalTimeDerivatives(single_context).CopyToVector())
        np.testing.assert_array_equal(
            shortfall[rows], single.GetOutputPort("thrust_shortfall").Eval(single_context))
    for bad in (0, 1.5):
        with pytest.raises(ValueError, match="batch_size"):
            ThrusterDynamics(config, batch_size=bad)


def test_the_state_is_the_thrust_in_units_of_its_scale():
    from auv_drake.blocks.thruster_dynamics import thrust_scale_of
    scale = thrust_scale_of([100.0, 51.5, math.inf, 0.3], [-100.0, -40.2, -math.inf, -1.0])
    np.testing.assert_array_equal(scale, [128.0, 64.0, 1.0, 1.0])
    config = ThrusterDynamicsConfig(time_constant=[0.1, 0.15, 0.3, 0.05],
                                    rate_limit=[400.0, 100.0, 1000.0, 50.0])
    in_newtons, scaled = ThrusterDynamics(config), ThrusterDynamics(config, thrust_scale=scale)
    traced = to_symbolic_vector_system(scaled, output_names=["thrust", "thrust_shortfall"])
    rng = np.random.default_rng(3)
    contexts = [block.CreateDefaultContext() for block in (in_newtons, scaled)]
    traced_context = traced.CreateDefaultContext()
    for _ in range(20):
        thrust, commanded = rng.normal(scale=60.0, size=4), rng.normal(scale=60.0, size=4)
        contexts[0].SetContinuousState(thrust)
        scaled.set_delivered_thrust(contexts[1], thrust)
        np.testing.assert_array_equal(contexts[1].get_continuous_state_vector().CopyToVector(),
                                      thrust / scale)
        traced.state_context(traced_context).SetContinuousState(thrust / scale)
        for block, context in zip((in_newtons, scaled, traced), contexts + [traced_context]):
            block.get_input_port(0).FixValue(context, commanded)
        # A power-of-two unit: the scaled block's numbers are the newton block's, exactly.
        for name in ("thrust", "thrust_shortfall"):
            np.testing.assert_array_equal(scaled.GetOutputPort(name).Eval(contexts[1]),
                                          in_newtons.GetOutputPort(name).Eval(contexts[0]))
            np.testing.assert_allclose(traced.GetOutputPort(name).Eval(traced_context),
                                       in_newtons.GetOutputPort(name).Eval(contexts[0]),
                                       rtol=1e-12, atol=1e-12)
        newton_rate = in_newtons.EvalTimeDerivatives(contexts[0]).CopyToVector()
        np.testing.assert_array_equal(
            scaled.EvalTimeDerivatives(contexts[1]).CopyToVector() * scale, newton_rate)
        np.testing.assert_allclose(
            traced.EvalTimeDerivatives(traced_context).CopyToVector()[:4] * scale, newton_rate,
            rtol=1e-12, atol=1e-9)
    for bad in ([128.0] * 3, [128.0, 0.0, 128.0, 128.0], [128.0, -1.0, 128.0, 128.0],
                [1e-320] * 4, [math.inf] * 4):
        with pytest.raises(ValueError, match="thrust_scale"):
            ThrusterDynamics(config, thrust_scale=bad)
