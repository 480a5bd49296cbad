"""Drawing ODIN in Drake's Meshcat: live during a run, and replayed from a saved log.

Three layers, each usable alone:

* :class:`OdinGeometry` registers the vehicle with a ``SceneGraph`` (illustration role) and poses
  it from the plant's state; :func:`add_odin_geometry` wires it. Any SceneGraph consumer
  (``MeshcatVisualizer``, a camera) then draws the vehicle.
* The overlay: the desired path, the reference path, the vehicle's trail, one arrow per
  thruster (length = thrust command, shaft red when saturated, head shaded magenta by the
  effectiveness loss), an arrow for the ocean current and a clock showing simulation time.
  Live, :class:`MeshcatOverlay` (a LeafSystem publishing at 30 Hz) draws it;
  :func:`add_meshcat_visualization` adds geometry, ``MeshcatVisualizer`` and overlay to a
  diagram, :func:`add_closed_loop_visualization` does so for the closed loop of
  ``auv_drake.diagram``.
* Playback from ``DIR/log.npz`` without re-simulating: :func:`write_playback_html` (the function
  every run calls, and ``auv-drake playback DIR`` too, so both HTML files are the same) records a
  Meshcat animation and saves ``Meshcat.StaticHtml()``; :func:`playback_live` replays the log in a
  live Meshcat at a chosen rate; :func:`main` is ``auv-drake playback``.

Frames and conventions. The world frame has x, y in the horizontal plane and z up; the vehicle
sits at z = 0 and turns about +z by psi, so the body x axis points along (cos psi, sin psi) as in
J(psi) of Eq. 2. (The paper's frames are NED: viewed from above with z up, its figures are the
mirror image of ours; the algebra is the same.) The default camera looks straight down with +x to
the right and +y up.

Thruster layout. Drake draws what B (paper-notes §1) implies: column i of B is the body force
direction d_i = (B[0, i], B[1, i]) and the yaw moment N_i = B[2, i] = p_x d_y - p_y d_x per newton
of thrust. Only the line of action is fixed by B, at a distance |N_i| / |d_i| = 0.356 m from the
centre; that is outside the 0.30 m hull, so no thruster on the hull's equator can produce it.
:func:`thruster_layout` places each thruster at the point of its line of action nearest the
centre, p_i = N_i / |d_i|^2 (d_y, -d_x): thrust tangential, housings at radius 0.356 m on the
diagonals (T1 at -45 deg, T2 at -135 deg, T3 at 135 deg, T4 at 45 deg), just outside the hull.

Time display. Drake's Meshcat has no text primitive, and its own clock (``SetSimulationTime``)
feeds only the real-time-rate chart, which the static HTML does not show. The overlay therefore
draws a seven-segment clock ("t 12.3") out of boxes whose ``visible`` property changes with time:
it works live, in the recorded animation and in a screenshot. The playback HTML also shows the
animation time in Meshcat's "Animations" control panel.

Importing this module starts no server: only :func:`start_meshcat`, :func:`write_playback_html`
and :func:`playback_live` create a ``Meshcat``, and no other module of the package imports this
one at import time.
"""

import argparse
import dataclasses
import math
import os
import sys
import time
from typing import Dict, List, Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    Cylinder,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    MakePhongIllustrationProperties,
    Meshcat,
    MeshcatAnimation,
    MeshcatCone,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from auv_drake.plant import OdinParameters

#: Hull colour (RGBA). Nothing else in the scene is yellow, so a screenshot test can find it.
HULL_RGBA = (1.0, 0.8, 0.0, 1.0)
#: Colour of the thruster housings and the heading marker.
HOUSING_RGBA = (0.2, 0.2, 0.22, 1.0)
#: Radius and length of a thruster housing (illustration only), m.
HOUSING_RADIUS = 0.06
HOUSING_LENGTH = 0.18

#: The arrays of a run's ``log.npz`` that playback reads.
PLAYBACK_LOG_KEYS = ("t", "state", "desired", "reference", "thrust_command",
                     "effectiveness_loss", "current", "thrust_limits")

#: Root of every overlay path in the Meshcat scene tree.
OVERLAY_ROOT = "/auv_overlay"

# Seven-segment glyphs: segments a (top), b (upper right), c (lower right), d (bottom),
# e (lower left), f (upper left), g (middle).
_SEGMENTS = "abcdefg"
_DIGIT_SEGMENTS = {
    0: "abcdef", 1: "bc", 2: "abdeg", 3: "abcdg", 4: "bcfg",
    5: "acdfg", 6: "acdefg", 7: "abc", 8: "abcdefg", 9: "abcdfg",
}
_T_GLYPH_SEGMENTS = "defg"


# ----------------------------------------------------------------------------------------------
# Configuration.

@dataclasses.dataclass
class OverlayOptions:
    """How the overlay looks and how often it is drawn (SI units)."""

    # Period of the live overlay and of MeshcatVisualizer, s (30 Hz).
    publish_period: float = 1.0 / 30.0
    # Period at which the live trail samples the vehicle and reference positions, s.
    trail_period: float = 0.1
    # Duration of one trail segment, s. Playback shows a segment once it is complete, so the
    # trail lags the vehicle by at most this much; live, the open segment is drawn as it grows.
    trail_chunk_duration: float = 0.5
    # Length of a thrust arrow at the thrust limit, m (arrow length is proportional to thrust).
    thruster_arrow_length: float = 0.6
    # Length of the current arrow per m/s of current, m.
    current_arrow_scale: float = 1.5
    # A thruster counts as saturated when |command| >= limit - saturation_tolerance, N.
    saturation_tolerance: float = 1e-3
    # Draw the seven-segment simulation clock.
    show_clock: bool = True
    # Height of one clock digit, m.
    clock_digit_height: float = 0.45

    def validate(self) -> None:
        """Raise ValueError naming the field if a value is unusable."""
        for name in ("publish_period", "trail_period", "trail_chunk_duration",
                     "thruster_arrow_length", "current_arrow_scale", "clock_digit_height"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"OverlayOptions.{name} must be a finite number > 0, "
                                 f"got {value!r}")
        if not (math.isfinite(self.saturation_tolerance) and self.saturation_tolerance >= 0):
            raise ValueError("OverlayOptions.saturation_tolerance must be >= 0, got "
                             f"{self.saturation_tolerance!r}")
        if self.trail_chunk_duration < self.trail_period:
            raise ValueError("OverlayOptions.trail_chunk_duration must be >= trail_period, got "
                             f"{self.trail_chunk_duration} < {self.trail_period}")


@dataclasses.dataclass
class MeshcatOptions:
    """Live Meshcat for ``auv-drake run --meshcat``."""

    # Target real-time rate of the simulator while drawing live (1.0 = wall-clock speed,
    # 0 = as fast as possible).
    real_time_rate: float = 1.0
    # Port of the Meshcat server; None takes the first free port from 7000.
    port: Optional[int] = None

    def validate(self) -> None:
        """Raise ValueError naming the field if a value is unusable."""
        if not (math.isfinite(self.real_time_rate) and self.real_time_rate >= 0):
            raise ValueError(f"MeshcatOptions.real_time_rate must be >= 0, got "
                             f"{self.real_time_rate!r}")
        if self.port is not None and not (self.port == 0 or 1024 <= self.port <= 65535):
            raise ValueError(f"MeshcatOptions.port must be None, 0 or in 1024..65535, got "
                             f"{self.port!r}")


def start_meshcat(port: Optional[int] = None, stream=sys.stderr) -> Meshcat:
    """Start a Meshcat server (on ``port``, or the first free one from 7000) and print its URL."""
    MeshcatOptions(port=port).validate()
    meshcat = Meshcat(port=port)
    print(f"meshcat: open {meshcat.web_url()} in a browser", file=stream, flush=True)
    return meshcat


def serve_until_interrupted(meshcat: Meshcat, stream=sys.stderr) -> None:
    """Keep the process (and so the Meshcat server) alive until Ctrl-C."""
    print(f"meshcat still serving at {meshcat.web_url()}; press Ctrl-C to exit",
          file=stream, flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass


# ----------------------------------------------------------------------------------------------
# Geometry through SceneGraph.

def thruster_layout(thruster_matrix):
    """Body-frame thruster positions and unit thrust directions implied by B (see module doc).

    ``thruster_matrix``: the 3x4 B (rows X, Y, N). Returns ``(positions, directions)``, each
    (4, 2): p_i = N_i / |d_i|^2 (d_iy, -d_ix), the point of the line of action nearest the centre,
    so that p_x d_y - p_y d_x = N_i exactly; directions d_i / |d_i|.
    """
    B = np.asarray(thruster_matrix, dtype=float)
    if B.ndim != 2 or B.shape[0] != 3:
        raise ValueError(f"thruster_matrix must have 3 rows (X, Y, N), got shape {B.shape}")
    force = B[:2].T
    norm = np.linalg.norm(force, axis=1)
    if np.any(norm < 1e-9):
        raise ValueError("thruster_matrix: every thruster needs a horizontal force direction, "
                         f"got columns with |(X, Y)| = {norm}")
    positions = (B[2] / norm ** 2)[:, None] * np.column_stack([force[:, 1], -force[:, 0]])
    return positions, force / norm[:, None]


def vehicle_pose(x, y, psi) -> RigidTransform:
    """World pose of the body frame: at (x, y, 0), turned by psi about +z."""
    return RigidTransform(RotationMatrix.MakeZRotation(psi), [x, y, 0.0])


def _x_axis_along(direction_xy) -> RotationMatrix:
    """Rotation about z taking +x to the horizontal direction ``direction_xy``."""
    return RotationMatrix.MakeZRotation(math.atan2(direction_xy[1], direction_xy[0]))


class OdinGeometry(LeafSystem):
    """ODIN's illustration geometry, registered with a SceneGraph and posed from the state.

    Input port:
        "state" (6): [x, y, psi, u, v, r] of OdinPlant (m, m, rad, m/s, m/s, rad/s); only the
        pose [x, y, psi] is read.
    Output port:
        "geometry_pose" (FramePoseVector): pose of the body frame "odin_body" in the world,
        at (x, y, 0) turned by psi about +z. Direct feedthrough from "state".

    Geometry (illustration role, source "odin"): the hull, a sphere of ``hull_radius`` in
    :data:`HULL_RGBA`; four horizontal thruster housings (cylinders along their thrust
    direction) at :func:`thruster_layout`; a small box on the +x side marking the heading.
    No state. Parameters: ``OdinParameters`` (hull_radius, thruster_matrix).
    """

    def __init__(self, scene_graph: SceneGraph, vehicle_params: OdinParameters = None):
        super().__init__()
        self.vehicle_params = vehicle_params or OdinParameters()
        self.vehicle_params.validate()
        radius = self.vehicle_params.hull_radius
        self.source_id = scene_graph.RegisterSource("odin")
        self.body_frame_id = scene_graph.RegisterFrame(self.source_id,
                                                       GeometryFrame("odin_body"))

        def register(name, shape, X_BG, rgba):
            instance = GeometryInstance(X_BG, shape, name)
            instance.set_illustration_properties(MakePhongIllustrationProperties(
                np.asarray(rgba, dtype=float)))
            return scene_graph.RegisterGeometry(self.source_id, self.body_frame_id, instance)

        self.hull_geometry_id = register("hull", Sphere(radius), RigidTransform(), HULL_RGBA)
        positions, directions = thruster_layout(self.vehicle_params.thruster_matrix_array())
        self.thruster_positions = positions
        self.thruster_directions = directions
        # Cylinders are along their z axis: turn z onto the thrust direction.
        z_to_x = RotationMatrix.MakeYRotation(math.pi / 2)
        self.housing_geometry_ids = [
            register(f"thruster_{i + 1}", Cylinder(HOUSING_RADIUS, HOUSING_LENGTH),
                     RigidTransform(_x_axis_along(d) @ z_to_x, [p[0], p[1], 0.0]),
                     HOUSING_RGBA)
            for i, (p, d) in enumerate(zip(positions, directions))]
        self.heading_marker_geometry_id = register(
            "heading_marker", Box(0.14, 0.05, 0.05),
            RigidTransform([radius + 0.03, 0.0, 0.0]), HOUSING_RGBA)

        self.state_input_port = self.DeclareVectorInputPort("state", 6)
        self.geometry_pose_output_port = self.DeclareAbstractOutputPort(
            "geometry_pose", lambda: AbstractValue.Make(FramePoseVector()), self._calc_pose,
            prerequisites_of_calc={self.state_input_port.ticket()})

    def get_state_input_port(self):
        return self.state_input_port

    def get_geometry_pose_output_port(self):
        return self.geometry_pose_output_port

    def _calc_pose(self, context, output):
        x, y, psi = self.state_input_port.Eval(context)[:3]
        poses = output.get_mutable_value()
        poses.clear()
        poses.set_value(self.body_frame_id, vehicle_pose(x, y, psi))


def add_odin_geometry(builder: DiagramBuilder, scene_graph: SceneGraph, state_output_port,
                      vehicle_params: OdinParameters = None) -> OdinGeometry:
    """Add an :class:`OdinGeometry` fed by ``state_output_port`` (6) and posing ``scene_graph``."""
    geometry = builder.AddNamedSystem("odin_geometry", OdinGeometry(scene_graph, vehicle_params))
    builder.Connect(state_output_port, geometry.get_state_input_port())
    builder.Connect(geometry.get_geometry_pose_output_port(),
                    scene_graph.get_source_pose_port(geometry.source_id))
    return geometry


# ----------------------------------------------------------------------------------------------
# Overlay values: pure functions of the signals, shared by the live system and the playback.

#: Arrow colours (RGB): healthy thrust, saturated thrust, fully lost effectiveness, current.
THRUST_RGB = np.array([0.1, 0.85, 0.95])
SATURATED_RGB = np.array([0.95, 0.1, 0.1])
FAULT_RGB = np.array([0.85, 0.0, 0.85])
CURRENT_RGB = np.array([0.97, 0.97, 0.97])
#: Line colours: desired path, reference path, vehicle trail.
DESIRED_RGBA = Rgba(0.15, 0.35, 0.95, 1.0)
REFERENCE_RGBA = Rgba(0.1, 0.65, 0.2, 1.0)
TRAIL_RGBA = Rgba(0.05, 0.05, 0.05, 1.0)
#: Clock colours: lit segments and the plate behind them.
CLOCK_SEGMENT_RGBA = Rgba(1.0, 1.0, 1.0, 1.0)
CLOCK_PLATE_RGBA = Rgba(0.12, 0.12, 0.15, 1.0)


def thruster_arrow_signals(thrust_command, effectiveness_loss, thrust_limits,
                           options: OverlayOptions):
    """Arrow length and colours for each thruster (arrays broadcast over leading axes).

    Returns ``(length, shaft_rgb, head_rgb)``: signed length (m) = command / limit *
    ``thruster_arrow_length``; shaft colour :data:`SATURATED_RGB` when |command| >= limit - tol,
    else :data:`THRUST_RGB`; head colour the shaft colour blended toward :data:`FAULT_RGB` by the
    effectiveness loss k in [0, 1] (k = 0: same as the shaft; k = 1: pure magenta).
    """
    command = np.asarray(thrust_command, dtype=float)
    limits = np.asarray(thrust_limits, dtype=float)
    loss = np.clip(np.asarray(effectiveness_loss, dtype=float), 0.0, 1.0)
    length = command / limits * options.thruster_arrow_length
    saturated = np.abs(command) >= limits - options.saturation_tolerance
    shaft = np.where(saturated[..., None], SATURATED_RGB, THRUST_RGB)
    head = (1.0 - loss[..., None]) * shaft + loss[..., None] * FAULT_RGB
    return length, shaft, head


def current_arrow_signals(current, options: OverlayOptions):
    """Heading (rad, world) and length (m) of the current arrow from the world current (..., 3)."""
    current = np.asarray(current, dtype=float)
    heading = np.arctan2(current[..., 1], current[..., 0])
    length = np.hypot(current[..., 0], current[..., 1]) * options.current_arrow_scale
    return heading, length


def _arrow_properties(length, head_length):
    """Meshcat properties of an arrow node of signed ``length`` (see :class:`_OverlayScene`).

    The shaft (unit length along +x) is scaled by the length; the head (a cone of
    ``head_length``) sits at the shaft's tip, mirrored for negative lengths and shrunk for
    arrows shorter than the head, so a zero thrust draws nothing.
    """
    length = np.asarray(length, dtype=float)
    sign = np.where(length < 0, -1.0, 1.0)
    # Meshcat (three.js) needs invertible transforms: keep a tiny scale instead of zero.
    magnitude = np.maximum(np.abs(length), 1e-6)
    head_scale = np.minimum(1.0, magnitude / head_length)
    ones = np.ones_like(magnitude)
    return {
        "shaft_scale": np.stack([sign * magnitude, ones, ones], axis=-1),
        "head_position": np.stack([sign * magnitude, 0 * ones, 0 * ones], axis=-1),
        "head_scale": np.stack([sign * head_scale, head_scale, head_scale], axis=-1),
    }


def clock_digit_count(duration: float) -> int:
    """Digits before the decimal point that a clock up to ``duration`` seconds needs."""
    return max(1, len(str(int(max(0.0, duration)))))


def clock_segments(t, integer_digits: int) -> np.ndarray:
    """Which clock segments are lit at times ``t`` (F,): bool array (F, integer_digits + 1, 7).

    The clock shows t rounded down to 0.1 s, leading zeros blank; times beyond the display's
    range show its maximum.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    tenths = np.floor(np.clip(t, 0.0, None) * 10.0 + 1e-6).astype(np.int64)
    tenths = np.minimum(tenths, 10 ** (integer_digits + 1) - 1)
    lit_table = np.array([[s in _DIGIT_SEGMENTS[d] for s in _SEGMENTS] for d in range(10)])
    lit = np.zeros((len(t), integer_digits + 1, 7), dtype=bool)
    for position in range(integer_digits + 1):
        # position 0 is the tenths digit, written rightmost.
        digit = (tenths // 10 ** position) % 10
        column = integer_digits - position
        shown = lit_table[digit]
        if position >= 2:  # blank leading zeros, but keep the ones digit
            shown = shown & (tenths >= 10 ** position)[:, None]
        lit[:, column] = shown
    return lit


# ----------------------------------------------------------------------------------------------
# The overlay scene: paths in the Meshcat tree, static objects, live and recorded updates.

class _OverlayScene:
    """The overlay's objects in a Meshcat scene tree under :data:`OVERLAY_ROOT`.

    Tree (the vehicle node follows the vehicle's position, its "body" child its heading)::

        paths/desired                    line, static
        paths/reference/NNNNN            reference path, one line per trail segment
        trail/NNNNN                      vehicle trail, one line per trail segment
        vehicle/body/thruster_i          fixed at the thruster, +x along its thrust direction
            .../shaft (scale) /geometry  unit cylinder along +x
            .../head (position, scale) /geometry  cone, apex at +x
        vehicle/current                  heading of the current; arrow nodes as above
        clock/digit_j/<a..g>, clock/point, clock/t, clock/plate
    """

    def __init__(self, meshcat: Meshcat, vehicle_params: OdinParameters, thrust_limits,
                 options: OverlayOptions, clock_integer_digits: int, region):
        self.meshcat = meshcat
        self.vehicle_params = vehicle_params
        self.thrust_limits = np.asarray(thrust_limits, dtype=float)
        self.options = options
        self.clock_integer_digits = clock_integer_digits
        self.region = region  # (xmin, xmax, ymin, ymax) of what the camera frames
        self.positions, self.directions = thruster_layout(
            vehicle_params.thruster_matrix_array())
        radius = vehicle_params.hull_radius
        self.arrow_radius = 0.02
        self.head_length = 0.12
        self.current_height = radius + 0.08
        self.thruster_paths = [f"{OVERLAY_ROOT}/vehicle/body/thruster_{i + 1}"
                               for i in range(len(self.positions))]
        self.current_path = f"{OVERLAY_ROOT}/vehicle/current"
        self.clock_origin = self._clock_origin()

    # Static objects.

    def create(self, desired_xy=None):
        """Delete any old overlay and create every object (call before drawing)."""
        m = self.meshcat
        m.Delete(OVERLAY_ROOT)
        if desired_xy is not None and len(desired_xy) > 1:
            # A logged path has a point every log period: keep those that shape it (0.5 mm).
            desired_xy = np.asarray(desired_xy, dtype=float)
            desired_xy = desired_xy[keyframe_indices(desired_xy, 5e-4)]
            m.SetLine(f"{OVERLAY_ROOT}/paths/desired", _line_vertices(desired_xy), 2.0,
                      DESIRED_RGBA)
        for path, p, d in zip(self.thruster_paths, self.positions, self.directions):
            m.SetTransform(path, RigidTransform(_x_axis_along(d), [p[0], p[1], 0.0]))
            self._create_arrow(path, THRUST_RGB)
        m.SetTransform(f"{self.current_path}/offset",
                       RigidTransform([0.0, 0.0, self.current_height]))
        self._create_arrow(f"{self.current_path}/offset", CURRENT_RGB, radius_factor=1.3)
        if self.options.show_clock:
            self._create_clock()

    def _create_arrow(self, path, rgb, radius_factor=1.0):
        m = self.meshcat
        radius = self.arrow_radius * radius_factor
        rgba = Rgba(*rgb, 1.0)
        # Cylinder along +x from 0 to 1; cone with its base at 0 and apex at +x.
        m.SetTransform(f"{path}/shaft/geometry", RigidTransform(
            RotationMatrix.MakeYRotation(math.pi / 2), [0.5, 0.0, 0.0]))
        m.SetObject(f"{path}/shaft/geometry", Cylinder(radius, 1.0), rgba)
        m.SetTransform(f"{path}/head/geometry", RigidTransform(
            RotationMatrix.MakeYRotation(-math.pi / 2), [self.head_length, 0.0, 0.0]))
        m.SetObject(f"{path}/head/geometry",
                    MeshcatCone(self.head_length, 2.5 * radius, 2.5 * radius), rgba)

    def _clock_origin(self):
        xmin, _, _, ymax = self.region
        height = self.options.clock_digit_height
        return np.array([xmin + 0.3 * height, ymax - 1.2 * height])

    def _clock_cells(self):
        """Lower-left corners of the glyph cells: the "t" glyph, then the digits."""
        height = self.options.clock_digit_height
        pitch = 0.75 * height
        count = self.clock_integer_digits + 1
        cells = [self.clock_origin + [k * pitch, 0.0] for k in range(count + 1)]
        # a gap between the integer digits and the tenths digit for the decimal point
        cells[-1] = cells[-1] + [0.25 * height, 0.0]
        return cells

    def _segment_boxes(self, corner):
        """Segment name -> (centre xy, size xy) of a seven-segment glyph at ``corner``."""
        h = self.options.clock_digit_height
        w, s = 0.5 * h, 0.1 * h
        x0, y0 = corner
        return {
            "a": ((x0 + w / 2, y0 + h - s / 2), (w, s)),
            "b": ((x0 + w - s / 2, y0 + 0.75 * h), (s, h / 2)),
            "c": ((x0 + w - s / 2, y0 + 0.25 * h), (s, h / 2)),
            "d": ((x0 + w / 2, y0 + s / 2), (w, s)),
            "e": ((x0 + s / 2, y0 + 0.25 * h), (s, h / 2)),
            "f": ((x0 + s / 2, y0 + 0.75 * h), (s, h / 2)),
            "g": ((x0 + w / 2, y0 + h / 2), (w, s)),
        }

    def _create_clock(self):
        m = self.meshcat
        h = self.options.clock_digit_height
        cells = self._clock_cells()
        thickness = 0.01

        def box(path, centre, size, rgba, z):
            m.SetObject(path, Box(size[0], size[1], thickness), rgba)
            m.SetTransform(path, RigidTransform([centre[0], centre[1], z]))

        left, bottom = cells[0] - [0.2 * h, 0.2 * h]
        right, top = cells[-1] + [0.7 * h, 1.2 * h]
        box(f"{OVERLAY_ROOT}/clock/plate", ((left + right) / 2, (bottom + top) / 2),
            (right - left, top - bottom), CLOCK_PLATE_RGBA, 0.0)
        for name in _T_GLYPH_SEGMENTS:
            centre, size = self._segment_boxes(cells[0])[name]
            box(f"{OVERLAY_ROOT}/clock/t/{name}", centre, size, CLOCK_SEGMENT_RGBA, 0.02)
        for j, corner in enumerate(cells[1:]):
            for name, (centre, size) in self._segment_boxes(corner).items():
                box(f"{OVERLAY_ROOT}/clock/digit_{j}/{name}", centre, size,
                    CLOCK_SEGMENT_RGBA, 0.02)
        point = cells[-1] - [0.2 * h, 0.0]
        box(f"{OVERLAY_ROOT}/clock/point", (point[0] + 0.05 * h, point[1] + 0.05 * h),
            (0.1 * h, 0.1 * h), CLOCK_SEGMENT_RGBA, 0.02)

    def clock_segment_paths(self):
        """Paths of the changing segments, shape (digits, 7), matching :func:`clock_segments`."""
        return [[f"{OVERLAY_ROOT}/clock/digit_{j}/{name}" for name in _SEGMENTS]
                for j in range(self.clock_integer_digits + 1)]

    def frame_camera(self):
        """Point Meshcat's default (perspective, 75 deg vertical) camera straight down at the
        region, far enough up that it fits a 4:3 window."""
        frame_camera_on_region(self.meshcat, self.region)

    # Live drawing (one instant).

    def draw_now(self, time, pose, thrust_command, effectiveness_loss, current):
        """Set every moving part of the overlay to the values at one instant."""
        m = self.meshcat
        x, y, psi = pose
        m.SetProperty(f"{OVERLAY_ROOT}/vehicle", "position", [float(x), float(y), 0.0])
        m.SetProperty(f"{OVERLAY_ROOT}/vehicle/body", "quaternion", _yaw_quaternion(psi))
        lengths, shafts, heads = thruster_arrow_signals(
            thrust_command, effectiveness_loss, self.thrust_limits, self.options)
        for path, length, shaft, head in zip(self.thruster_paths, lengths, shafts, heads):
            self._draw_arrow_now(path, length)
            m.SetProperty(f"{path}/shaft/geometry/<object>", "color", [*map(float, shaft), 1.0])
            m.SetProperty(f"{path}/head/geometry/<object>", "color", [*map(float, head), 1.0])
        heading, length = current_arrow_signals(current, self.options)
        m.SetProperty(self.current_path, "quaternion", _yaw_quaternion(heading))
        self._draw_arrow_now(f"{self.current_path}/offset", length)
        if self.options.show_clock:
            lit = clock_segments([time], self.clock_integer_digits)[0]
            for paths, row in zip(self.clock_segment_paths(), lit):
                for path, on in zip(paths, row):
                    m.SetProperty(path, "visible", bool(on))

    def _draw_arrow_now(self, path, length):
        properties = _arrow_properties(length, self.head_length)
        self.meshcat.SetProperty(f"{path}/shaft", "scale",
                                 properties["shaft_scale"].tolist())
        self.meshcat.SetProperty(f"{path}/head", "position",
                                 properties["head_position"].tolist())
        self.meshcat.SetProperty(f"{path}/head", "scale", properties["head_scale"].tolist())

    def draw_trail_segment(self, index, vehicle_xy, reference_xy=None):
        """Draw (or redraw) trail segment ``index`` of the vehicle and of the reference."""
        if len(vehicle_xy) > 1:
            self.meshcat.SetLine(f"{OVERLAY_ROOT}/trail/{index:05d}",
                                 _line_vertices(vehicle_xy), 2.0, TRAIL_RGBA)
        if reference_xy is not None and len(reference_xy) > 1:
            self.meshcat.SetLine(f"{OVERLAY_ROOT}/paths/reference/{index:05d}",
                                 _line_vertices(reference_xy), 2.0, REFERENCE_RGBA)

    # Recorded drawing (every frame of a playback).

    def record(self, animation: MeshcatAnimation, frame_times, start_time, pose,
               thrust_command, effectiveness_loss, current, trail_xy, reference_xy):
        """Create the trail and record every moving part into ``animation``.

        ``frame_times`` (F,) are the animation's frame times (frame k at k / fps), which are
        simulation times minus ``start_time`` (the clock shows simulation time); the other
        arrays hold the signals at those times (rows are frames). Keys are kept only where
        linear interpolation between kept keys would be off by more than 0.5 mm (or 0.001 in a
        colour or quaternion component), so the file stays small without visible change.
        """
        tol = 5e-4
        root = OVERLAY_ROOT
        positions = np.column_stack([pose[:, 0], pose[:, 1], np.zeros(len(pose))])
        _record_vector(animation, f"{root}/vehicle", "position", positions, tol)
        _record_vector(animation, f"{root}/vehicle/body", "quaternion",
                       _yaw_quaternions(pose[:, 2]), 1e-3)
        lengths, shafts, heads = thruster_arrow_signals(
            thrust_command, effectiveness_loss, self.thrust_limits, self.options)
        for i, path in enumerate(self.thruster_paths):
            self._record_arrow(animation, path, lengths[:, i], tol)
            _record_vector(animation, f"{path}/shaft/geometry/<object>", "material.color",
                           shafts[:, i], 1e-3)
            _record_vector(animation, f"{path}/head/geometry/<object>", "material.color",
                           heads[:, i], 1e-3)
        heading, length = current_arrow_signals(current, self.options)
        _record_vector(animation, self.current_path, "quaternion", _yaw_quaternions(heading),
                       1e-3)
        self._record_arrow(animation, f"{self.current_path}/offset", length, tol)
        if self.options.show_clock:
            lit = clock_segments(frame_times + start_time, self.clock_integer_digits)
            for j, paths in enumerate(self.clock_segment_paths()):
                for s, path in enumerate(paths):
                    _record_visibility(animation, path, lit[:, j, s])
        self._record_trail(animation, frame_times, trail_xy, reference_xy)

    def _record_arrow(self, animation, path, length, tol):
        properties = _arrow_properties(length, self.head_length)
        _record_vector(animation, f"{path}/shaft", "scale", properties["shaft_scale"], tol)
        _record_vector(animation, f"{path}/head", "position", properties["head_position"], tol)
        _record_vector(animation, f"{path}/head", "scale", properties["head_scale"], 1e-3)

    def _record_trail(self, animation, frame_times, trail_xy, reference_xy):
        """One line per completed trail segment, made visible from the frame it completes."""
        fps = animation.frames_per_second()
        chunk = max(1, int(round(self.options.trail_chunk_duration * fps)))
        last = len(frame_times) - 1
        for index, start in enumerate(range(0, max(last, 1), chunk)):
            end = min(start + chunk, last)
            self.draw_trail_segment(index, trail_xy[start:end + 1],
                                    None if reference_xy is None
                                    else reference_xy[start:end + 1])
            for kind in ("trail", "paths/reference"):
                if kind == "paths/reference" and reference_xy is None:
                    continue
                path = f"{OVERLAY_ROOT}/{kind}/{index:05d}"
                animation.SetProperty(0, path, "visible", False)
                animation.SetProperty(end, path, "visible", True)


def frame_camera_on_region(meshcat: Meshcat, region, aspect: float = 4.0 / 3.0):
    """Look straight down on ``region`` = (xmin, xmax, ymin, ymax) with +x right and +y up.

    Meshcat's default camera is perspective with a 75 degree vertical field of view; the
    camera height makes the region fit a window of width / height = ``aspect``.
    """
    xmin, xmax, ymin, ymax = region
    centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
    half_height = 1.05 * max((ymax - ymin) / 2, (xmax - xmin) / 2 / aspect)
    height = half_height / math.tan(math.radians(75.0 / 2))
    # A camera exactly above its target leaves "up" undefined: lean back by a hair so +y is up.
    meshcat.SetCameraPose([centre[0], centre[1] - 1e-3 * height, height],
                          [centre[0], centre[1], 0.0])
    return height


def overlay_region(xy_points, vehicle_params: OdinParameters, options: OverlayOptions):
    """(xmin, xmax, ymin, ymax) around the points, with room for the vehicle, arrows and clock."""
    xy = np.asarray(xy_points, dtype=float).reshape(-1, 2)
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if len(xy) == 0:
        xy = np.zeros((1, 2))
    positions, _ = thruster_layout(vehicle_params.thruster_matrix_array())
    reach = max(vehicle_params.hull_radius, float(np.max(np.linalg.norm(positions, axis=1))))
    margin = reach + HOUSING_RADIUS + options.thruster_arrow_length
    xmin, ymin = xy.min(axis=0) - margin
    xmax, ymax = xy.max(axis=0) + margin
    if options.show_clock:
        ymax += 1.6 * options.clock_digit_height  # a band at the top for the clock
    return (float(xmin), float(xmax), float(ymin), float(ymax))


def _line_vertices(xy) -> np.ndarray:
    xy = np.asarray(xy, dtype=float)
    return np.vstack([xy[:, 0], xy[:, 1], np.full(len(xy), 0.01)])


def _yaw_quaternion(psi) -> List[float]:
    """three.js quaternion [x, y, z, w] of a turn by psi about +z."""
    return [0.0, 0.0, float(math.sin(psi / 2)), float(math.cos(psi / 2))]


def _yaw_quaternions(psi) -> np.ndarray:
    psi = np.asarray(psi, dtype=float)
    zeros = np.zeros_like(psi)
    return np.stack([zeros, zeros, np.sin(psi / 2), np.cos(psi / 2)], axis=-1)


def keyframe_indices(values, tolerance: float) -> np.ndarray:
    """Frames to keep so that linear interpolation between them stays within ``tolerance``.

    ``values`` (F, d). Greedy: from each kept frame, the segment is extended (by doubling, then
    bisection) to an end frame such that every frame inside is within ``tolerance`` (max norm)
    of the straight line between the segment's ends. The first and last frames are always kept,
    and a step between two frames keeps both.
    """
    values = np.asarray(values, dtype=float).reshape(len(values), -1)
    count = len(values)

    def fits(start, end):
        fraction = (np.arange(start, end + 1) - start) / (end - start)
        line = values[start] + fraction[:, None] * (values[end] - values[start])
        return np.max(np.abs(values[start:end + 1] - line)) <= tolerance

    keys = [0]
    start = 0
    while start < count - 1:
        good, step = start + 1, 1  # a segment of one interval always fits
        while good + step < count and fits(start, good + step):
            good += step
            step *= 2
        bad = min(good + step, count)  # first end known not to fit (or past the last frame)
        while bad - good > 1:
            middle = (good + bad) // 2
            if fits(start, middle):
                good = middle
            else:
                bad = middle
        keys.append(good)
        start = good
    return np.asarray(keys)


def _record_vector(animation: MeshcatAnimation, path, property_name, values, tolerance):
    for frame in keyframe_indices(values, tolerance):
        animation.SetProperty(int(frame), path, property_name,
                              [float(v) for v in values[frame]])


def _record_visibility(animation: MeshcatAnimation, path, visible):
    """Boolean tracks interpolate discretely: a key at frame 0 and at every change suffices."""
    visible = np.asarray(visible, dtype=bool)
    changes = np.flatnonzero(visible[1:] != visible[:-1]) + 1
    for frame in np.concatenate([[0], changes]):
        animation.SetProperty(int(frame), path, "visible", bool(visible[frame]))


# ----------------------------------------------------------------------------------------------
# Live overlay system.

class MeshcatOverlay(LeafSystem):
    """Draws the overlay (paths, trail, thrust and current arrows, clock) in a live Meshcat.

    Input ports (all optional; an unconnected one draws as zeros, or not at all for
    "reference"):
        "state" (6): plant state [x, y, psi, u, v, r] (m, rad, m/s, rad/s; world pose).
        "reference" (9): reference model output; its first two entries (x_R, y_R, m, world)
            draw the reference path.
        "thrust_command" (4): saturated thrust command per thruster, N.
        "effectiveness_loss" (4): k_ii in [0, 1] per thruster.
        "current" (3): ocean current, world frame, m/s.

    State: the open trail segment, a discrete vector [segment index, sample count, then
    ``(x, y, x_R, y_R)`` per sample], sampled every ``options.trail_period``; finished segments
    live only in Meshcat. Events: an initialization publish that (re)creates the overlay objects
    and frames the camera, a periodic publish every ``options.publish_period`` (and a forced
    publish) that draws the current values.

    Parameters: the Meshcat, ``OdinParameters`` (thruster layout, hull size), the thrust limits
    (4, N), the desired path as (N, 2) world points (drawn once), the expected duration (sizes
    the clock), :class:`OverlayOptions`.
    """

    def __init__(self, meshcat: Meshcat, vehicle_params: OdinParameters = None,
                 thrust_limits=(80.0, 80.0, 80.0, 80.0), desired_path_xy=None,
                 duration: float = 60.0, options: OverlayOptions = None):
        super().__init__()
        self.vehicle_params = vehicle_params or OdinParameters()
        self.vehicle_params.validate()
        self.options = options or OverlayOptions()
        self.options.validate()
        limits = np.asarray(thrust_limits, dtype=float)
        if limits.shape != (4,) or not np.all(limits > 0):
            raise ValueError(f"MeshcatOverlay.thrust_limits must be 4 numbers > 0, got "
                             f"{thrust_limits!r}")
        self.desired_path_xy = (None if desired_path_xy is None
                                else np.asarray(desired_path_xy, dtype=float)[:, :2])
        region_points = (self.desired_path_xy if self.desired_path_xy is not None
                         else np.zeros((1, 2)))
        self.scene = _OverlayScene(meshcat, self.vehicle_params, limits, self.options,
                                   clock_digit_count(duration),
                                   overlay_region(region_points, self.vehicle_params,
                                                  self.options))

        self.state_input_port = self.DeclareVectorInputPort("state", 6)
        self.reference_input_port = self.DeclareVectorInputPort("reference", 9)
        self.thrust_command_input_port = self.DeclareVectorInputPort("thrust_command", 4)
        self.effectiveness_loss_input_port = self.DeclareVectorInputPort(
            "effectiveness_loss", 4)
        self.current_input_port = self.DeclareVectorInputPort("current", 3)

        self.trail_capacity = int(round(self.options.trail_chunk_duration
                                        / self.options.trail_period)) + 1
        self.trail_state_index = self.DeclareDiscreteState(2 + 4 * self.trail_capacity)
        self.DeclarePeriodicDiscreteUpdateEvent(self.options.trail_period, 0.0,
                                                self._update_trail)
        self.DeclareInitializationPublishEvent(self._initialize)
        self.DeclarePeriodicPublishEvent(self.options.publish_period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)

    def get_state_input_port(self):
        return self.state_input_port

    def get_reference_input_port(self):
        return self.reference_input_port

    def get_thrust_command_input_port(self):
        return self.thrust_command_input_port

    def get_effectiveness_loss_input_port(self):
        return self.effectiveness_loss_input_port

    def get_current_input_port(self):
        return self.current_input_port

    def _value(self, port, context, size):
        return port.Eval(context) if port.HasValue(context) else np.zeros(size)

    def _trail_sample(self, context):
        state = self._value(self.state_input_port, context, 6)
        if self.reference_input_port.HasValue(context):
            reference = self.reference_input_port.Eval(context)[:2]
        else:
            reference = state[:2]
        return np.array([state[0], state[1], reference[0], reference[1]])

    def _trail(self, context):
        vector = context.get_discrete_state(self.trail_state_index).get_value()
        return (int(vector[0]), int(vector[1]),
                np.asarray(vector[2:]).reshape(self.trail_capacity, 4))

    def _update_trail(self, context, discrete_state):
        index, count, samples = self._trail(context)
        samples = samples.copy()
        if count == self.trail_capacity:  # segment full: start the next at its last sample
            index += 1
            samples[0] = samples[-1]
            count = 1
        samples[count] = self._trail_sample(context)
        count += 1
        discrete_state.get_mutable_vector(self.trail_state_index).SetFromVector(
            np.concatenate([[index, count], samples.ravel()]))

    def _initialize(self, context):
        self.scene.create(self.desired_path_xy)
        self.scene.frame_camera()
        self._publish(context)

    def _publish(self, context):
        state = self._value(self.state_input_port, context, 6)
        self.scene.draw_now(context.get_time(), state[:3],
                            self._value(self.thrust_command_input_port, context, 4),
                            self._value(self.effectiveness_loss_input_port, context, 4),
                            self._value(self.current_input_port, context, 3))
        index, count, samples = self._trail(context)
        points = np.vstack([samples[:count], self._trail_sample(context)])
        reference = points[:, 2:] if self.reference_input_port.HasValue(context) else None
        self.scene.draw_trail_segment(index, points[:, :2], reference)


@dataclasses.dataclass
class MeshcatVisualization:
    """What :func:`add_meshcat_visualization` added to a diagram."""

    scene_graph: SceneGraph
    geometry: OdinGeometry
    visualizer: MeshcatVisualizer
    overlay: MeshcatOverlay


def add_meshcat_visualization(builder: DiagramBuilder, scene_graph: SceneGraph, plant_state_port,
                              meshcat: Meshcat, vehicle_params: OdinParameters = None,
                              thrust_limits=(80.0, 80.0, 80.0, 80.0), thrust_command_port=None,
                              effectiveness_loss_port=None, current_port=None,
                              reference_port=None, desired_path_xy=None, duration: float = 60.0,
                              options: OverlayOptions = None) -> MeshcatVisualization:
    """Draw the vehicle (SceneGraph + MeshcatVisualizer) and the overlay live in ``meshcat``.

    ``plant_state_port``: OdinPlant "state" (6). The other ports are optional (see
    :class:`MeshcatOverlay`); ``desired_path_xy`` (N, 2) world points of the desired path;
    ``duration`` the run's length (sizes the clock). The visualizer and overlay publish every
    ``options.publish_period`` (30 Hz by default); pace the simulator with
    ``Simulator.set_target_realtime_rate`` (see :class:`MeshcatOptions`).
    """
    options = options or OverlayOptions()
    options.validate()
    vehicle_params = vehicle_params or OdinParameters()
    geometry = add_odin_geometry(builder, scene_graph, plant_state_port, vehicle_params)
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(
            publish_period=options.publish_period))
    overlay = builder.AddNamedSystem("meshcat_overlay", MeshcatOverlay(
        meshcat, vehicle_params, thrust_limits, desired_path_xy, duration, options))
    builder.Connect(plant_state_port, overlay.get_state_input_port())
    for port, overlay_port in ((reference_port, overlay.get_reference_input_port()),
                               (thrust_command_port, overlay.get_thrust_command_input_port()),
                               (effectiveness_loss_port,
                                overlay.get_effectiveness_loss_input_port()),
                               (current_port, overlay.get_current_input_port())):
        if port is not None:
            builder.Connect(port, overlay_port)
    return MeshcatVisualization(scene_graph=scene_graph, geometry=geometry,
                                visualizer=visualizer, overlay=overlay)


def sample_path_xy(path_system, duration: float, step: float = 0.05) -> np.ndarray:
    """(N, 2) points of a path source's "desired" output (x_d, y_d) over [0, duration]."""
    context = path_system.CreateDefaultContext()
    port = path_system.GetOutputPort("desired")
    times = np.linspace(0.0, duration, max(2, int(math.ceil(duration / step)) + 1))
    points = []
    for t in times:
        context.SetTime(float(t))
        points.append(port.Eval(context)[:2])
    return np.array(points)


def add_closed_loop_visualization(builder: DiagramBuilder, blocks: Dict[str, object], scenario,
                                  meshcat: Meshcat,
                                  options: OverlayOptions = None) -> MeshcatVisualization:
    """Live drawing of ``auv_drake.diagram``'s closed loop (called by ``build_closed_loop``).

    ``blocks``: the diagram's blocks by name (plant, current, faults, allocation, path,
    reference, ...); ``scenario``: its ``Scenario`` (vehicle, thrust limits, duration).
    """
    from auv_drake.diagram import current_output_port

    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    return add_meshcat_visualization(
        builder, scene_graph, blocks["plant"].GetOutputPort("state"), meshcat,
        vehicle_params=scenario.vehicle, thrust_limits=scenario.allocation.thrust_limits,
        thrust_command_port=blocks["allocation"].GetOutputPort("thrust_command"),
        effectiveness_loss_port=blocks["faults"].GetOutputPort("effectiveness_loss"),
        current_port=current_output_port(blocks["current"]),
        reference_port=blocks["reference"].GetOutputPort("reference"),
        desired_path_xy=sample_path_xy(blocks["path"], scenario.duration),
        duration=scenario.duration, options=options)


# ----------------------------------------------------------------------------------------------
# Playback from a saved log.

def _read_log(log_or_path):
    """The playback arrays of a log (a dict, a ``log.npz`` or its folder), checked; sample
    times made strictly increasing (a repeated time keeps its last sample)."""
    if isinstance(log_or_path, (str, os.PathLike)):
        from auv_drake.simulation import load_log
        log = load_log(os.fspath(log_or_path))
    else:
        log = dict(log_or_path)
    missing = [key for key in PLAYBACK_LOG_KEYS if key not in log]
    if missing:
        raise ValueError(f"playback log is missing {missing} (has {sorted(log)})")
    t = np.asarray(log["t"], dtype=float)
    if t.ndim != 1 or len(t) < 2:
        raise ValueError(f"playback log 't' must hold at least 2 sample times, got shape "
                         f"{t.shape}")
    sizes = {"state": 6, "desired": 9, "reference": 9, "thrust_command": 4,
             "effectiveness_loss": 4, "current": 3}
    out = {}
    for key, size in sizes.items():
        value = np.asarray(log[key], dtype=float)
        if value.shape != (len(t), size):
            raise ValueError(f"playback log '{key}' must have shape ({len(t)}, {size}), got "
                             f"{value.shape}")
        out[key] = value
    # Keep the last of repeated times (reverse, take first occurrences, restore order).
    _, reverse_index = np.unique(t[::-1], return_index=True)
    keep = np.sort(len(t) - 1 - reverse_index)
    out = {key: value[keep] for key, value in out.items()}
    out["t"] = t[keep]
    out["thrust_limits"] = np.asarray(log["thrust_limits"], dtype=float).reshape(4)
    return out


def _run_vehicle_params(log_path) -> Optional[OdinParameters]:
    """The vehicle of the run whose ``scenario.yaml`` sits beside ``log_path``, if any."""
    if not isinstance(log_path, (str, os.PathLike)):
        return None
    folder = log_path if os.path.isdir(log_path) else os.path.dirname(os.fspath(log_path))
    scenario_file = os.path.join(folder, "scenario.yaml")
    if not os.path.isfile(scenario_file):
        return None
    from auv_drake.scenario import load_scenario
    return load_scenario(scenario_file).vehicle


def _frame_times(duration, fps, animation: MeshcatAnimation):
    """Frame k at k / fps for 0 <= k / fps <= duration, each nudged up to the next double where
    ``MeshcatAnimation.frame`` (std::floor(t fps)) would round k / fps down to k - 1."""
    count = int(math.floor(duration * fps + 1e-9)) + 1
    times = np.arange(count) / fps
    for k in range(count):
        while animation.frame(times[k]) < k:
            times[k] = np.nextafter(times[k], np.inf)
    return times


def _playback_diagram(log, vehicle_params, meshcat, publish_period):
    """SceneGraph + OdinGeometry + MeshcatVisualizer, the vehicle state replayed from the log."""
    builder = DiagramBuilder()
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    state = builder.AddNamedSystem("state_replay", TrajectorySource(
        PiecewisePolynomial.FirstOrderHold(log["t"] - log["t"][0], log["state"].T)))
    geometry = add_odin_geometry(builder, scene_graph, state.get_output_port(), vehicle_params)
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=publish_period))
    return builder.Build(), geometry, visualizer


def record_playback(log_or_path, meshcat: Meshcat, vehicle_params: OdinParameters = None,
                    frames_per_second: float = 30.0,
                    options: OverlayOptions = None) -> MeshcatAnimation:
    """Draw a saved run into ``meshcat`` as a recorded animation (no re-simulation).

    The vehicle goes through SceneGraph: a diagram of the logged state (first-order hold) ->
    :class:`OdinGeometry` -> SceneGraph -> MeshcatVisualizer is published once per frame while
    Meshcat records. The overlay is recorded from the log interpolated at the frame times.
    Frames are at ``frames_per_second`` (30 by default: smooth, and with keyframe reduction a
    60 s run adds about 0.9 MB to the 2.2 MB of Meshcat's viewer in the HTML); animation time =
    log time - the log's first time.
    """
    options = options or OverlayOptions()
    options.validate()
    if not (math.isfinite(frames_per_second) and frames_per_second > 0):
        raise ValueError(f"frames_per_second must be > 0, got {frames_per_second!r}")
    log = _read_log(log_or_path)
    vehicle_params = (vehicle_params or _run_vehicle_params(log_or_path) or OdinParameters())
    vehicle_params.validate()
    t_relative = log["t"] - log["t"][0]

    diagram, _, visualizer = _playback_diagram(log, vehicle_params, meshcat,
                                               1.0 / frames_per_second)
    visualizer.DeleteRecording()
    animation = visualizer.StartRecording(set_transforms_while_recording=False)
    frame_times = _frame_times(t_relative[-1], frames_per_second, animation)

    context = diagram.CreateDefaultContext()
    visualizer_context = visualizer.GetMyContextFromRoot(context)
    for t in frame_times:
        context.SetTime(float(t))
        visualizer.ForcedPublish(visualizer_context)
    visualizer.StopRecording()

    def at_frames(key):
        values = log[key]
        return np.column_stack([np.interp(frame_times, t_relative, values[:, j])
                                for j in range(values.shape[1])])

    pose = at_frames("state")[:, :3]
    trail_points = np.vstack([log["state"][:, :2], log["desired"][:, :2]])
    scene = _OverlayScene(meshcat, vehicle_params, log["thrust_limits"], options,
                          clock_digit_count(log["t"][-1]),
                          overlay_region(trail_points, vehicle_params, options))
    scene.create(log["desired"][:, :2])
    scene.record(animation, frame_times, log["t"][0], pose, at_frames("thrust_command"),
                 at_frames("effectiveness_loss"), at_frames("current"), pose[:, :2],
                 at_frames("reference")[:, :2])
    # The still scene (before the animation starts) shows the first frame.
    scene.draw_now(log["t"][0], pose[0], at_frames("thrust_command")[0],
                   at_frames("effectiveness_loss")[0], at_frames("current")[0])
    scene.frame_camera()
    visualizer.PublishRecording()
    return animation


def playback_html(log_or_path, vehicle_params: OdinParameters = None,
                  frames_per_second: float = 30.0, options: OverlayOptions = None) -> str:
    """Self-contained HTML (Meshcat's ``StaticHtml``) replaying a run; see :func:`record_playback`.

    A private Meshcat on an ephemeral localhost port does the recording and is dropped after.
    """
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0, show_stats_plot=False))
    record_playback(log_or_path, meshcat, vehicle_params, frames_per_second, options)
    return meshcat.StaticHtml()


def write_playback_html(log_npz_path, out_html_path, vehicle_params: OdinParameters = None,
                        frames_per_second: float = 30.0, options: OverlayOptions = None) -> str:
    """Write the playback HTML of the run in ``log_npz_path`` (a ``log.npz`` or its folder).

    Every run calls this after writing its log, and so does ``auv-drake playback DIR``: the two
    files are byte for byte the same for the same log. The vehicle parameters default to the
    run's ``scenario.yaml`` beside the log, else ``OdinParameters()``. Returns the path written.
    """
    html = playback_html(log_npz_path, vehicle_params, frames_per_second, options)
    folder = os.path.dirname(os.path.abspath(out_html_path))
    os.makedirs(folder, exist_ok=True)
    with open(out_html_path, "w", encoding="utf-8") as handle:
        handle.write(html)
    return out_html_path


def playback_live(log_npz_path, meshcat: Meshcat, rate: float = 1.0,
                  vehicle_params: OdinParameters = None, options: OverlayOptions = None):
    """Replay a saved run in a live ``meshcat`` at ``rate`` x real time (0: as fast as possible).

    The same systems as a live run (:func:`add_meshcat_visualization`) are fed from the log
    (first-order hold) and advanced by a Simulator; nothing is re-simulated. Returns the
    Simulator, so the caller can keep the scene or replay it.
    """
    if not (math.isfinite(rate) and rate >= 0):
        raise ValueError(f"playback rate must be >= 0, got {rate!r}")
    log = _read_log(log_npz_path)
    vehicle_params = (vehicle_params or _run_vehicle_params(log_npz_path) or OdinParameters())
    t_relative = log["t"] - log["t"][0]
    builder = DiagramBuilder()
    sources = {}
    for key in ("state", "reference", "thrust_command", "effectiveness_loss", "current"):
        sources[key] = builder.AddNamedSystem(f"{key}_replay", TrajectorySource(
            PiecewisePolynomial.FirstOrderHold(t_relative, log[key].T))).get_output_port()
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    add_meshcat_visualization(
        builder, scene_graph, sources["state"], meshcat, vehicle_params, log["thrust_limits"],
        thrust_command_port=sources["thrust_command"],
        effectiveness_loss_port=sources["effectiveness_loss"], current_port=sources["current"],
        reference_port=sources["reference"], desired_path_xy=log["desired"][:, :2],
        duration=float(t_relative[-1]), options=options)
    simulator = Simulator(builder.Build())
    simulator.set_target_realtime_rate(rate)
    simulator.Initialize()
    simulator.AdvanceTo(float(t_relative[-1]))
    return simulator


def main(argv=None) -> int:
    """``auv-drake playback DIR [--live] [--out FILE] [--rate R] [--port P] [--fps F]``."""
    parser = argparse.ArgumentParser(
        prog="auv-drake playback",
        description="Replay a saved run (DIR/log.npz) without re-simulating: write a "
                    "self-contained playback HTML (default), or draw it live in Meshcat.")
    parser.add_argument("run_dir", help="run folder holding log.npz (or the log.npz itself)")
    parser.add_argument("--live", action="store_true",
                        help="replay in a live Meshcat server instead of writing HTML")
    parser.add_argument("--out", help="HTML file to write (default DIR/playback.html)")
    parser.add_argument("--rate", type=float, default=1.0,
                        help="real-time rate of --live (default 1.0; 0 = as fast as possible)")
    parser.add_argument("--port", type=int, default=None, help="Meshcat port for --live")
    parser.add_argument("--fps", type=float, default=30.0,
                        help="animation frames per second of the HTML (default 30)")
    parser.add_argument("--no-wait", action="store_true",
                        help="with --live: exit when the replay ends instead of serving on")
    args = parser.parse_args(argv)
    log_path = args.run_dir
    if os.path.isdir(log_path):
        log_path = os.path.join(log_path, "log.npz")
    if not os.path.isfile(log_path):
        raise ValueError(f"no log found at {log_path}")
    if not args.live:
        out = args.out or os.path.join(os.path.dirname(os.path.abspath(log_path)),
                                       "playback.html")
        print(write_playback_html(log_path, out, frames_per_second=args.fps))
        return 0
    meshcat = start_meshcat(args.port)
    playback_live(log_path, meshcat, rate=args.rate)
    if not args.no_wait:
        serve_until_interrupted(meshcat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
