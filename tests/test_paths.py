"""Tests of auv_drake.blocks.paths: hand values, finite differences, ports, scalar conversion, configs."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.yaml import yaml_load_typed
from pydrake.symbolic import Expression, Variable
from pydrake.symbolic import sin as symbolic_sin

from auv_drake.blocks.paths import (
    CirclePathConfig,
    DesiredPath,
    FigureEightPathConfig,
    PathConfig,
    StraightLinePathConfig,
    circle,
    figure_eight,
    make_path,
    straight_line,
)

SQRT2 = math.sqrt(2.0)

# Each case: a pure function and keyword arguments (non-default ones where they matter).
PATH_CASES = [
    (figure_eight, {}),
    (figure_eight, dict(x_amplitude=3.0, x_frequency=0.7, y_amplitude=1.5, y_frequency=0.3,
                        yaw_rate=-0.2)),
    (circle, {}),
    (circle, dict(radius=3.0, angular_rate=-0.4, centre=[1.0, -2.0], initial_angle=0.3)),
    (circle, dict(radius=1.5, angular_rate=0.3, heading_mode="constant", heading=0.7)),
    (straight_line, {}),
    (straight_line, dict(start=[1.0, 2.0], direction=2.0, speed=0.8, heading_mode="constant",
                         heading=-1.0)),
]


def test_figure_eight_by_hand():
    # Eq. 40 at t = 0: x = 0, y = -2, psi = 0; x_dot = 2 * 0.5 = 1, y_dot = 0, psi_dot = 0.1;
    # x_ddot = 0, y_ddot = 2 * 0.25^2 = 0.125, psi_ddot = 0.
    np.testing.assert_allclose(figure_eight(0.0),
                               [0, -2, 0, 1, 0, 0.1, 0, 0.125, 0], atol=1e-15)
    # At t = pi: x = 2 sin(pi/2) = 2, y = -2 cos(pi/4) = -sqrt2, psi = 0.1 pi,
    # x_dot = cos(pi/2) = 0, y_dot = 0.5 sin(pi/4) = sqrt2/4, x_ddot = -0.5 sin(pi/2) = -0.5,
    # y_ddot = 0.125 cos(pi/4) = sqrt2/16.
    np.testing.assert_allclose(
        figure_eight(math.pi),
        [2, -SQRT2, 0.1 * math.pi, 0, SQRT2 / 4, 0.1, -0.5, SQRT2 / 16, 0], atol=1e-15)
    # At t = 2 pi: x = 2 sin(pi) = 0, y = -2 cos(pi/2) = 0, x_dot = cos(pi) = -1, y_dot = 0.5.
    np.testing.assert_allclose(
        figure_eight(2 * math.pi),
        [0, 0, 0.2 * math.pi, -1, 0.5, 0.1, 0, 0, 0], atol=1e-15)


def test_circle_by_hand():
    # Counter-clockwise from angle 0: at (R, 0) moving +y, heading pi/2; centripetal -x.
    np.testing.assert_allclose(
        circle(0.0, radius=2.0, angular_rate=0.25, centre=[1.0, 1.0]),
        [3, 1, math.pi / 2, 0, 0.5, 0.25, -0.125, 0, 0], atol=1e-15)
    # Clockwise, a quarter turn later (theta = -pi/2): at (0, -R) moving -x, heading -pi.
    np.testing.assert_allclose(
        circle(math.pi, radius=2.0, angular_rate=-0.5),
        [0, -2, -math.pi, -1, 0, -0.5, 0, 0.5, 0], atol=1e-15)
    np.testing.assert_allclose(
        circle(4.0, radius=2.0, heading_mode="constant", heading=0.3)[[2, 5, 8]], [0.3, 0, 0])


def test_straight_line_by_hand():
    # Along 60 degrees at 2 m/s from (1, 2), after 3 s: 6 m along the line.
    np.testing.assert_allclose(
        straight_line(3.0, start=[1.0, 2.0], direction=math.pi / 3, speed=2.0),
        [1 + 3, 2 + 3 * math.sqrt(3), math.pi / 3, 1, math.sqrt(3), 0, 0, 0, 0], atol=1e-14)
    np.testing.assert_allclose(
        straight_line(3.0, heading_mode="constant", heading=-0.4)[2], -0.4)


@pytest.mark.parametrize("function, kwargs", PATH_CASES)
def test_derivatives_match_central_differences(function, kwargs):
    h = 1e-5
    for t in [0.0, 0.7, 3.1, 12.4, 41.0]:
        value = function(t, **kwargs)
        plus, minus = function(t + h, **kwargs), function(t - h, **kwargs)
        difference = (plus - minus) / (2 * h)
        # Velocity from positions, acceleration from velocities; error O(h^2) + O(eps/h).
        np.testing.assert_allclose(difference[:3], value[3:6], atol=1e-8)
        np.testing.assert_allclose(difference[3:6], value[6:9], atol=1e-8)
        # Acceleration also from second differences of the positions.
        second = (plus[:3] - 2 * value[:3] + minus[:3]) / h**2
        np.testing.assert_allclose(second, value[6:9], atol=2e-4)


@pytest.mark.parametrize("kind, function", [
    ("figure_eight", figure_eight),
    ("circle", circle),
    ("straight_line", straight_line),
])
def test_source_port_follows_time(kind, function):
    source = DesiredPath(PathConfig(kind=kind))
    assert source.num_input_ports() == 0
    assert source.num_continuous_states() == 0
    assert source.num_discrete_state_groups() == 0
    port = source.get_desired_output_port()
    assert port is source.GetOutputPort("desired")
    assert port.size() == 9
    context = source.CreateDefaultContext()
    for t in [0.0, 2.5, 17.0]:
        context.SetTime(t)  # the cached value must be invalidated by time
        np.testing.assert_array_equal(port.Eval(context), function(t))


@pytest.mark.parametrize("source", [
    DesiredPath(),
    DesiredPath(PathConfig(kind="circle", circle=CirclePathConfig(
        radius=3.0, angular_rate=-0.4, centre=[1.0, -2.0]))),
    DesiredPath(PathConfig(kind="straight_line", straight_line=StraightLinePathConfig(
        direction=0.5, speed=1.2))),
], ids=["figure_eight", "circle", "straight_line"])
def test_autodiff_time_derivative_equals_analytic(source):
    """d/dt of each output, by automatic differentiation, equals the next derivative output."""
    source_ad = source.ToAutoDiffXd()
    context = source_ad.CreateDefaultContext()
    context.SetTime(AutoDiffXd(5.3, [1.0]))
    output = source_ad.get_desired_output_port().Eval(context)
    values = np.array([entry.value() for entry in output])
    rates = np.array([entry.derivatives()[0] for entry in output])
    np.testing.assert_allclose(rates[:6], values[3:9], atol=1e-14)


def test_symbolic_conversion():
    source = DesiredPath().ToSymbolic()
    context = source.CreateDefaultContext()
    t = Variable("t")
    context.SetTime(Expression(t))
    x_d = source.get_desired_output_port().Eval(context)[0]
    assert x_d.EqualTo(2 * symbolic_sin(0.5 * t))


def test_configured_source_uses_its_parameters():
    config = PathConfig(figure_eight=FigureEightPathConfig(x_amplitude=1.0, yaw_rate=0.3))
    source = DesiredPath(config)
    config.figure_eight.yaw_rate = 99.0  # the source keeps its own copy
    config.kind = "circle"
    context = source.CreateDefaultContext()
    context.SetTime(2.0)
    np.testing.assert_array_equal(
        source.get_desired_output_port().Eval(context),
        figure_eight(2.0, x_amplitude=1.0, yaw_rate=0.3))


def test_make_path_and_yaml():
    config = yaml_load_typed(schema=PathConfig, data="""
kind: circle
circle: {radius: 3.0, angular_rate: 0.2, centre: [1.0, 2.0], heading_mode: constant, heading: 0.5}
""")
    source = make_path(config)
    context = source.CreateDefaultContext()
    context.SetTime(1.0)
    np.testing.assert_array_equal(
        source.get_desired_output_port().Eval(context),
        circle(1.0, radius=3.0, angular_rate=0.2, centre=[1.0, 2.0], heading_mode="constant",
               heading=0.5))
    assert isinstance(make_path(PathConfig()), DesiredPath)
    straight = make_path(PathConfig(kind="straight_line"))
    context = straight.CreateDefaultContext()
    context.SetTime(3.0)
    np.testing.assert_array_equal(straight.get_desired_output_port().Eval(context),
                                  straight_line(3.0))


@pytest.mark.parametrize("config, message", [
    (PathConfig(kind="spiral"), "PathConfig.kind"),
    (PathConfig(kind="circle", circle=CirclePathConfig(radius=-1.0)), "PathConfig.circle.radius"),
    (PathConfig(circle=CirclePathConfig(centre=[0.0])), "PathConfig.circle.centre"),
    (PathConfig(circle=CirclePathConfig(heading_mode="north")), "PathConfig.circle.heading_mode"),
    (PathConfig(straight_line=StraightLinePathConfig(speed=-0.1)),
     "PathConfig.straight_line.speed"),
    (PathConfig(straight_line=StraightLinePathConfig(start=[0.0, math.nan])),
     r"PathConfig.straight_line.start\[1\]"),
    (PathConfig(figure_eight=FigureEightPathConfig(x_amplitude=-2.0)),
     "PathConfig.figure_eight.x_amplitude"),
    (PathConfig(figure_eight=FigureEightPathConfig(yaw_rate=math.inf)),
     "PathConfig.figure_eight.yaw_rate"),
])
def test_bad_path_config_names_the_field(config, message):
    with pytest.raises(ValueError, match=message):
        config.validate()
    with pytest.raises(ValueError, match=message):
        make_path(config)


def test_bad_source_config_raises_in_constructor():
    with pytest.raises(ValueError, match="PathConfig.circle.radius must be >= 0, got -1.0"):
        DesiredPath(PathConfig(kind="circle", circle=CirclePathConfig(radius=-1.0)))
    with pytest.raises(ValueError, match="PathConfig.straight_line.heading_mode"):
        DesiredPath(PathConfig(straight_line=StraightLinePathConfig(heading_mode="sideways")))
    with pytest.raises(ValueError, match="CirclePathConfig.radius must be >= 0, got -1.0"):
        CirclePathConfig(radius=-1.0).validate()


def test_n_vehicle_path_equals_one_path_per_vehicle():
    configs = [PathConfig(), PathConfig(kind="circle", circle=CirclePathConfig(radius=3.0)),
               PathConfig(), PathConfig(kind="straight_line")]
    source = DesiredPath(configs)
    assert source.batch_size == 4
    port = source.get_desired_output_port()
    assert port.size() == 36
    context = source.CreateDefaultContext()
    singles = [DesiredPath(config) for config in configs]
    for t in [0.0, 2.5, 17.0]:
        context.SetTime(t)
        rows = port.Eval(context).reshape(4, 9)
        for row, single in zip(rows, singles):
            one = single.CreateDefaultContext()
            one.SetTime(t)
            np.testing.assert_array_equal(row, single.get_desired_output_port().Eval(one))
    source_ad = source.ToAutoDiffXd()
    context = source_ad.CreateDefaultContext()
    context.SetTime(AutoDiffXd(5.3, [1.0]))
    rates = [entry.derivatives()[0] for entry in source_ad.get_desired_output_port().Eval(context)]
    np.testing.assert_allclose(rates[:6], figure_eight(5.3)[3:9], atol=1e-14)
    assert DesiredPath([PathConfig(kind="circle")]).batch_size == 1
    with pytest.raises(ValueError, match="PathConfig.kind"):
        DesiredPath([PathConfig(), PathConfig(kind="spiral")])
