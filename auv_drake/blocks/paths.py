"""Desired paths as Drake source systems: the paper's figure eight (Eq. 40), a circle, a line.

Each path is a pure function of time, ``figure_eight(t, ...)``, ``circle(t, ...)`` and
``straight_line(t, ...)``, returning the 9-vector ``[eta_d, eta_d_dot, eta_d_ddot]`` with
``eta_d = [x_d, y_d, psi_d]`` in the world frame (m, m, rad; then per second, per second squared).
The derivatives are analytic, not numerical. The functions are scalar-generic: ``t`` may be a
float, an ``AutoDiffXd`` or a symbolic ``Expression``.

The source system ``DesiredPath`` wraps the function that ``PathConfig.kind`` selects in a single
output port "desired" that depends on time only, for one vehicle or N vehicles with a path each
(the vehicles' 9-vectors stacked, ``auv_drake.blocks.stacked``); ``make_path`` builds it.

Headings are continuous (never wrapped to [-pi, pi)): the reference model and the controller
subtract angles directly, so a wrapped heading would make them spin the vehicle round.
"""

import copy
import dataclasses
import math

import numpy as np
from pydrake.math import cos, sin
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from auv_drake.blocks.stacked import check_batch_size
from auv_drake.model.validation import MAX_ANGLE, MAX_FREQUENCY, MAX_SPEED, check_choice, \
    check_config, check_number, check_vector

#: Largest path size (amplitude, radius, |centre|, |start|), m.
MAX_PATH_SIZE = 1e4

#: Size of the "desired" output: eta_d (3), eta_d_dot (3), eta_d_ddot (3).
DESIRED_SIZE = 9

#: The ``kind`` values that ``PathConfig`` accepts.
PATH_KINDS = ("figure_eight", "circle", "straight_line")

#: The ``heading_mode`` values that the circle and the straight line accept.
HEADING_MODES = ("constant", "tangent")


@dataclasses.dataclass
class FigureEightPathConfig:
    """The paper's figure eight (Eq. 40):
    ``x_d = x_amplitude sin(x_frequency t)``, ``y_d = -y_amplitude cos(y_frequency t)``,
    ``psi_d = yaw_rate t``. The defaults are the paper's values."""

    # Amplitude of x_d, m.
    x_amplitude: float = 2.0
    # Angular frequency of x_d, rad/s.
    x_frequency: float = 0.5
    # Amplitude of y_d, m (y_d = -y_amplitude cos(y_frequency t)).
    y_amplitude: float = 2.0
    # Angular frequency of y_d, rad/s.
    y_frequency: float = 0.25
    # Constant rate of the desired heading psi_d, rad/s.
    yaw_rate: float = 0.1

    def validate(self, key: str = "FigureEightPathConfig"):
        prefix = key
        """Raises ValueError naming the first bad field."""
        for field in dataclasses.fields(self):
            is_amplitude = field.name in ("x_amplitude", "y_amplitude")
            bound = MAX_PATH_SIZE if is_amplitude else MAX_FREQUENCY
            check_number(f"{prefix}.{field.name}", getattr(self, field.name),
                         0 if is_amplitude else -bound, maximum=bound)


@dataclasses.dataclass
class CirclePathConfig:
    """A circle at constant angular rate: ``theta = initial_angle + angular_rate t``,
    ``[x_d, y_d] = centre + radius [cos theta, sin theta]``. With ``heading_mode`` "tangent"
    the heading follows the direction of travel, ``psi_d = theta + sign(angular_rate) pi/2``
    (``+pi/2`` when the rate is zero); with "constant" it is ``heading``."""

    # Radius of the circle, m (>= 0).
    radius: float = 2.0
    # Angular rate of the point on the circle, rad/s (positive is counter-clockwise).
    angular_rate: float = 0.25
    # Centre [x, y] of the circle in the world frame, m.
    centre: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    # Angle theta of the point at t = 0, rad, measured from the world x axis.
    initial_angle: float = 0.0
    # "tangent" (heading along the direction of travel) or "constant" (heading = `heading`).
    heading_mode: str = "tangent"
    # Desired heading when heading_mode is "constant", rad.
    heading: float = 0.0

    def validate(self, key: str = "CirclePathConfig"):
        prefix = key
        """Raises ValueError naming the first bad field."""
        check_number(f"{prefix}.radius", self.radius, 0, ceiling=MAX_PATH_SIZE)
        for name, bound in (("angular_rate", MAX_FREQUENCY), ("initial_angle", MAX_ANGLE),
                            ("heading", MAX_ANGLE)):
            check_number(f"{prefix}.{name}", getattr(self, name), -bound, maximum=bound)
        check_vector(f"{prefix}.centre", self.centre, 2, "x, y", minimum=-MAX_PATH_SIZE,
                     maximum=MAX_PATH_SIZE)
        check_choice(f"{prefix}.heading_mode", self.heading_mode, HEADING_MODES)


@dataclasses.dataclass
class StraightLinePathConfig:
    """A straight line at constant speed:
    ``[x_d, y_d] = start + speed t [cos direction, sin direction]``. With ``heading_mode``
    "tangent" the heading is ``direction``; with "constant" it is ``heading``."""

    # Position [x, y] at t = 0 in the world frame, m.
    start: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    # Direction of travel, rad, measured from the world x axis.
    direction: float = 0.0
    # Speed along the line, m/s (>= 0; reverse the direction to go the other way).
    speed: float = 0.5
    # "tangent" (heading = direction) or "constant" (heading = `heading`).
    heading_mode: str = "tangent"
    # Desired heading when heading_mode is "constant", rad.
    heading: float = 0.0

    def validate(self, key: str = "StraightLinePathConfig"):
        prefix = key
        """Raises ValueError naming the first bad field."""
        check_vector(f"{prefix}.start", self.start, 2, "x, y", minimum=-MAX_PATH_SIZE,
                     maximum=MAX_PATH_SIZE)
        check_number(f"{prefix}.direction", self.direction, -MAX_ANGLE, maximum=MAX_ANGLE)
        check_number(f"{prefix}.speed", self.speed, 0, ceiling=MAX_SPEED)
        check_number(f"{prefix}.heading", self.heading, -MAX_ANGLE, maximum=MAX_ANGLE)
        check_choice(f"{prefix}.heading_mode", self.heading_mode, HEADING_MODES)


@dataclasses.dataclass
class PathConfig:
    """Which desired path to follow, and the parameters of each kind. Only the section named by
    ``kind`` is used; all sections are validated so that a typo never hides.

    YAML example::

        kind: circle
        circle: {radius: 3.0, angular_rate: 0.2, heading_mode: constant}
    """

    # "figure_eight" (the paper's Eq. 40), "circle" or "straight_line".
    kind: str = "figure_eight"
    # Parameters used when kind is "figure_eight".
    figure_eight: FigureEightPathConfig = dataclasses.field(default_factory=FigureEightPathConfig)
    # Parameters used when kind is "circle".
    circle: CirclePathConfig = dataclasses.field(default_factory=CirclePathConfig)
    # Parameters used when kind is "straight_line".
    straight_line: StraightLinePathConfig = dataclasses.field(
        default_factory=StraightLinePathConfig)

    def validate(self, key: str = "PathConfig"):
        """Raises ValueError naming the first bad field."""
        check_choice(f"{key}.kind", self.kind, PATH_KINDS)
        self.figure_eight.validate(f"{key}.figure_eight")
        self.circle.validate(f"{key}.circle")
        self.straight_line.validate(f"{key}.straight_line")


def _stack(*entries):
    """[x, y, psi, x_dot, ...] as a (9,) array; float dtype for floats, object otherwise."""
    return np.array(entries)


def figure_eight(t, x_amplitude=2.0, x_frequency=0.5, y_amplitude=2.0, y_frequency=0.25,
                 yaw_rate=0.1):
    """The paper's figure eight (Eq. 40) at time t: returns (9,) [eta_d, eta_d_dot, eta_d_ddot]."""
    ax, wx, ay, wy = x_amplitude, x_frequency, y_amplitude, y_frequency
    sx, cx = sin(wx * t), cos(wx * t)
    sy, cy = sin(wy * t), cos(wy * t)
    return _stack(
        ax * sx, -ay * cy, yaw_rate * t,  # Eq. 40
        ax * wx * cx, ay * wy * sy, yaw_rate + 0 * t,
        -ax * wx**2 * sx, ay * wy**2 * cy, 0 * t)


def circle(t, radius=2.0, angular_rate=0.25, centre=(0.0, 0.0), initial_angle=0.0,
           heading_mode="tangent", heading=0.0):
    """A circle at time t: returns (9,) [eta_d, eta_d_dot, eta_d_ddot]; see CirclePathConfig."""
    check_choice("circle heading_mode", heading_mode, HEADING_MODES)
    r, w = radius, angular_rate
    theta = initial_angle + w * t
    s, c = sin(theta), cos(theta)
    if heading_mode == "tangent":
        # The velocity r w [-s, c] points at theta + pi/2 for w >= 0 and theta - pi/2 for w < 0.
        psi, psi_dot = theta + math.copysign(math.pi / 2, w if w != 0 else 1.0), w + 0 * t
    else:
        psi, psi_dot = heading + 0 * t, 0 * t
    return _stack(
        centre[0] + r * c, centre[1] + r * s, psi,
        -r * w * s, r * w * c, psi_dot,
        -r * w**2 * c, -r * w**2 * s, 0 * t)


def straight_line(t, start=(0.0, 0.0), direction=0.0, speed=0.5, heading_mode="tangent",
                  heading=0.0):
    """A straight line at time t: returns (9,) [eta_d, eta_d_dot, eta_d_ddot]; see
    StraightLinePathConfig."""
    check_choice("straight_line heading_mode", heading_mode, HEADING_MODES)
    vx, vy = speed * math.cos(direction), speed * math.sin(direction)
    psi = direction if heading_mode == "tangent" else heading
    return _stack(
        start[0] + vx * t, start[1] + vy * t, psi + 0 * t,
        vx + 0 * t, vy + 0 * t, 0 * t,
        0 * t, 0 * t, 0 * t)


#: The path function of each ``PathConfig.kind``.
PATH_FUNCTIONS = {"figure_eight": figure_eight, "circle": circle, "straight_line": straight_line}


def _path_key(config: PathConfig):
    """A hashable form of the used section of ``config`` (equal paths share one evaluation)."""
    section = dataclasses.asdict(getattr(config, config.kind))
    return config.kind, tuple((name, tuple(value) if isinstance(value, list) else value)
                              for name, value in sorted(section.items()))


@TemplateSystem.define("DesiredPath_")
def DesiredPath_(T):

    class Impl(LeafSystem_[T]):
        """The desired path that ``PathConfig.kind`` names, as a source system: the paper's
        figure eight (Eq. 40), a circle or a straight line.

        Output port:
            "desired" (9, times N for N vehicles): [x_d, y_d, psi_d] (m, m, rad, world frame),
            their first and second time derivatives (analytic). Depends on time only.

        No state. Parameters: a ``PathConfig`` (validated; only the section named by ``kind`` is
        used; the default is the paper's figure eight), or a list of them, one per vehicle
        (vehicles with equal paths share one evaluation per call). Scalar-convertible (double,
        AutoDiffXd, Expression).
        """

        def _construct(self, config: PathConfig | list | None = None, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            configs = config if isinstance(config, (list, tuple)) else [config]
            self.batch_size = N = check_batch_size(len(configs))
            self.configs = [copy.deepcopy(item or PathConfig()) for item in configs]
            groups = {}
            for item in self.configs:
                check_config(item)
                groups.setdefault(_path_key(item), (item, []))
            for index, item in enumerate(self.configs):
                groups[_path_key(item)][1].append(index)
            self._groups = [(PATH_FUNCTIONS[item.kind],
                             dataclasses.asdict(getattr(item, item.kind)), np.array(indices))
                            for item, indices in groups.values()]
            self.config = self.configs[0]
            self._path_function, self._parameters, _ = self._groups[0]
            self.desired_output_port = self.DeclareVectorOutputPort(
                "desired", DESIRED_SIZE * N, self._calc_desired,
                prerequisites_of_calc={self.time_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.configs if other.batch_size > 1 else other.config,
                            converter=converter)

        def get_desired_output_port(self):
            return self.desired_output_port

        def _calc_desired(self, context, output):
            t = context.get_time()
            if self.batch_size == 1:
                output.SetFromVector(self._path_function(t, **self._parameters))
                return
            desired = np.empty((self.batch_size, DESIRED_SIZE),
                               dtype=float if T == float else object)
            for path_function, parameters, indices in self._groups:
                desired[indices] = path_function(t, **parameters)
            output.SetFromVector(desired.ravel())

    return Impl


#: The path source for T = float.
DesiredPath = DesiredPath_[None]


def make_path(config: PathConfig):
    """Builds the (double) source system that ``config.kind`` names, after ``validate()`` (a
    list of configs: one path per vehicle)."""
    return DesiredPath(config)
