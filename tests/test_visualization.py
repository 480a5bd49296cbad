"""Visualisation: SceneGraph geometry posed from the state, the overlay's signals, the live overlay,
and the playback HTML (its embedded animation read back independently, and drawn by a real
headless chromium)."""

import base64
import math
import os
import re
import shutil
import struct

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams, Role, SceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from auv_drake.model.vehicle import VehicleConfig
from auv_drake.cli import main
from auv_drake.simulation.diagram import build_closed_loop
from auv_drake.simulation.scenario import load_scenario, paper_scenario
from auv_drake.model.thruster_layout import thruster_layout
from auv_drake.viewer.geometry import HULL_RGBA, OdinGeometry, add_odin_geometry
from auv_drake.viewer.keyframes import keyframe_indices
from auv_drake.viewer.overlays import (
    OVERLAY_ROOT,
    MeshcatOverlay,
    OverlayOptions,
    clock_segments,
    thruster_arrow_signals,
)
from auv_drake.viewer.playback import _run_vehicle_params, write_playback_html
from auv_drake.viewer.server import MeshcatOptions
from conftest import python_output

FPS = 30.0
DURATION = 60.0
LIMIT = 80.0


# ----------------------------------------------------------------------------------------------
# A minimal msgpack reader: Meshcat's StaticHtml embeds its scene as msgpack commands in
# `fetch("data:application/octet-binary;base64,...")` calls. Reading them here, independently of
# Drake, is how the tests see what the browser will be given.

def _unpack(data, i=0):
    c = data[i]
    if c <= 0x7f:
        return c, i + 1
    if c >= 0xe0:
        return c - 256, i + 1
    if 0x80 <= c <= 0x8f:
        return _unpack_map(data, i + 1, c & 0x0f)
    if 0x90 <= c <= 0x9f:
        return _unpack_array(data, i + 1, c & 0x0f)
    if 0xa0 <= c <= 0xbf:
        n = c & 0x1f
        return data[i + 1:i + 1 + n].decode(), i + 1 + n
    simple = {0xc0: None, 0xc2: False, 0xc3: True}
    if c in simple:
        return simple[c], i + 1
    fixed = {0xca: ">f", 0xcb: ">d", 0xcc: ">B", 0xcd: ">H", 0xce: ">I", 0xcf: ">Q",
             0xd0: ">b", 0xd1: ">h", 0xd2: ">i", 0xd3: ">q"}
    if c in fixed:
        size = struct.calcsize(fixed[c])
        return struct.unpack(fixed[c], data[i + 1:i + 1 + size])[0], i + 1 + size
    sized = {0xc4: (1, "bin"), 0xc5: (2, "bin"), 0xc6: (4, "bin"),
             0xd9: (1, "str"), 0xda: (2, "str"), 0xdb: (4, "str"),
             0xdc: (2, "array"), 0xdd: (4, "array"), 0xde: (2, "map"), 0xdf: (4, "map"),
             0xc7: (1, "ext"), 0xc8: (2, "ext"), 0xc9: (4, "ext")}
    if c in sized:
        width, kind = sized[c]
        n = int.from_bytes(data[i + 1:i + 1 + width], "big")
        start = i + 1 + width
        if kind == "array":
            return _unpack_array(data, start, n)
        if kind == "map":
            return _unpack_map(data, start, n)
        if kind == "str":
            return data[start:start + n].decode(), start + n
        if kind == "bin":
            return bytes(data[start:start + n]), start + n
        return _ext(data[start], data[start + 1:start + 1 + n]), start + 1 + n
    if c in (0xd4, 0xd5, 0xd6, 0xd7, 0xd8):
        n = {0xd4: 1, 0xd5: 2, 0xd6: 4, 0xd7: 8, 0xd8: 16}[c]
        return _ext(data[i + 1], data[i + 2:i + 2 + n]), i + 2 + n
    raise ValueError(f"unknown msgpack byte {c:#x}")


def _ext(code, payload):
    # Meshcat's typed-array extension 0x17 is a little-endian Float32Array.
    if code == 0x17:
        return np.frombuffer(bytes(payload), dtype="<f4")
    return ("ext", code, bytes(payload))


def _unpack_array(data, i, n):
    out = []
    for _ in range(n):
        value, i = _unpack(data, i)
        out.append(value)
    return out, i


def _unpack_map(data, i, n):
    out = {}
    for _ in range(n):
        key, i = _unpack(data, i)
        out[key], i = _unpack(data, i)
    return out, i


_COMMAND_RE = re.compile(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"\)')


def html_commands(html):
    """The Meshcat commands embedded in a StaticHtml page, decoded."""
    commands = []
    for payload in _COMMAND_RE.findall(html):
        value, end = _unpack(base64.b64decode(payload))
        commands.append(value)
    return commands


def html_animation(html):
    """{path: {track name: (frames, values, fps)}} of the page's set_animation command."""
    animations = [c for c in html_commands(html) if c["type"] == "set_animation"]
    assert len(animations) == 1
    tracks = {}
    for animation in animations[0]["animations"]:
        clip = animation["clip"]
        for track in clip["tracks"]:
            frames = np.array([key["time"] for key in track["keys"]])
            values = [key["value"] for key in track["keys"]]
            tracks.setdefault(animation["path"], {})[track["name"]] = (frames, values,
                                                                       clip["fps"])
    return tracks


def html_properties(html):
    """{(path, property): value} of the page's still scene (the last value set wins)."""
    return {(c["path"], c["property"]): c["value"]
            for c in html_commands(html) if c["type"] == "set_property"}


def html_objects(html):
    return {c["path"]: c["object"] for c in html_commands(html) if c["type"] == "set_object"}


# ----------------------------------------------------------------------------------------------
# Fixtures.

def synthetic_log(duration=DURATION, period=0.01):
    """The figure-8 of Eq. 40 flown exactly, thrust sinusoids clipped at the limit, the Eq. 41
    ramp on thruster 1 from 20 s, and a current at beta = pi/4."""
    t = np.arange(0.0, duration + period / 2, period)
    x, y, psi = 2 * np.sin(0.5 * t), -2 * np.cos(0.25 * t), 0.1 * t
    x_dot, y_dot = np.cos(0.5 * t), 0.5 * np.sin(0.25 * t)
    u = np.cos(psi) * x_dot + np.sin(psi) * y_dot
    v = -np.sin(psi) * x_dot + np.cos(psi) * y_dot
    r = np.full_like(t, 0.1)
    state = np.column_stack([x, y, psi, u, v, r])
    desired = np.column_stack([x, y, psi, x_dot, y_dot, r, -0.5 * x, -0.0625 * y, 0 * t])
    reference = desired.copy()
    reference[:, 1] += 0.1
    limits = np.full(4, LIMIT)
    thrust = np.clip(np.column_stack([100 * np.sin(0.3 * t + k) for k in range(4)]),
                     -limits, limits)
    loss = np.zeros((len(t), 4))
    loss[:, 0] = np.where(t >= 20, 0.5 * (1 - np.exp(-(t - 20) / 4)), 0.0)
    current = np.column_stack([(-0.5 + 0.1 * np.sin(t)) * np.cos(np.pi / 4),
                               (-0.5 + 0.1 * np.sin(t)) * np.sin(np.pi / 4), 0 * t])
    zeros = np.zeros((len(t), 3))
    return dict(t=t, state=state, desired=desired, reference=reference, thrust_command=thrust,
                delivered_thrust=thrust * (1 - loss), effectiveness_loss=loss, current=current,
                world_velocity=np.column_stack([x_dot, y_dot, r]),
                world_velocity_estimate=zeros, unknown_dynamics_estimate=zeros,
                sliding_variable=zeros, generalized_force=zeros, unallocated_force=zeros,
                thrust_limits=limits)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("run")
    log = synthetic_log()
    np.savez_compressed(folder / "log.npz", **log)
    write_playback_html(folder / "log.npz", folder / "playback.html")
    return folder


@pytest.fixture(scope="module")
def log(run_dir):
    with np.load(run_dir / "log.npz") as data:
        return {name: data[name] for name in data.files}


@pytest.fixture(scope="module")
def html(run_dir):
    return (run_dir / "playback.html").read_text(encoding="utf-8")


def yaw_matrix(psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# ----------------------------------------------------------------------------------------------
# Geometry.

def test_thruster_layout_reproduces_thruster_matrix():
    B = VehicleConfig().thruster_matrix_array()
    positions, directions = thruster_layout(B)
    # Hand layout: tangential thrusters at radius 0.356 m on the diagonals.
    a = 0.356 / math.sqrt(2)
    np.testing.assert_allclose(positions, [[a, -a], [-a, -a], [-a, a], [a, a]], atol=1e-4)
    for i in range(4):
        d = B[:2, i]
        np.testing.assert_allclose(directions[i], d / np.linalg.norm(d))
        # yaw moment per newton: N = p_x d_y - p_y d_x must give back row 3 of B exactly
        moment = positions[i, 0] * d[1] - positions[i, 1] * d[0]
        assert moment == pytest.approx(B[2, i], abs=1e-12)


@pytest.fixture(scope="module")
def geometry_diagram():
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    state_source = builder.AddSystem(ConstantVectorSource(np.zeros(6)))
    geometry = add_odin_geometry(builder, scene_graph, state_source.get_output_port(),
                                 VehicleConfig())
    diagram = builder.Build()
    return diagram, scene_graph, state_source, geometry


STATES = [
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1.5, -2.0, 0.7, 0.3, 0.0, 0.1],
    [-3.25, 0.5, -2.9, 0.0, 0.2, -0.4],
    [0.05, 0.05, 12.0, 1.0, 1.0, 1.0],  # unwrapped heading
]


@pytest.mark.parametrize("state", STATES)
def test_geometry_pose_matches_state(geometry_diagram, state):
    diagram, scene_graph, state_source, geometry = geometry_diagram
    context = diagram.CreateDefaultContext()
    state_source.get_mutable_source_value(
        state_source.GetMyMutableContextFromRoot(context)).set_value(np.array(state))
    x, y, psi = state[:3]
    poses = geometry.get_geometry_pose_output_port().Eval(
        geometry.GetMyContextFromRoot(context))
    X_WB = poses.value(geometry.body_frame_id)
    np.testing.assert_allclose(X_WB.translation(), [x, y, 0.0], atol=1e-12)
    np.testing.assert_allclose(X_WB.rotation().matrix(), yaw_matrix(psi), atol=1e-12)

    # The same through SceneGraph's own query: hull at the vehicle, housings where J(psi) puts
    # the thruster positions.
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    np.testing.assert_allclose(query.GetPoseInWorld(geometry.hull_geometry_id).translation(),
                               [x, y, 0.0], atol=1e-12)
    for geometry_id, p in zip(geometry.housing_geometry_ids, geometry.thruster_positions):
        expected = np.array([x, y, 0.0]) + yaw_matrix(psi) @ np.array([p[0], p[1], 0.0])
        np.testing.assert_allclose(query.GetPoseInWorld(geometry_id).translation(), expected,
                                   atol=1e-12)


def test_geometry_ports_feedthrough_and_illustration(geometry_diagram):
    diagram, scene_graph, _, geometry = geometry_diagram
    assert geometry.HasDirectFeedthrough(geometry.get_state_input_port().get_index(),
                                         geometry.get_geometry_pose_output_port().get_index())
    inspector = scene_graph.model_inspector()
    # hull, four housings, heading marker: all illustration
    assert inspector.NumGeometriesWithRole(Role.kIllustration) == 6
    hull = inspector.GetIllustrationProperties(geometry.hull_geometry_id)
    np.testing.assert_allclose(hull.GetProperty("phong", "diffuse").rgba, HULL_RGBA)
    assert inspector.GetShape(geometry.hull_geometry_id).radius() == VehicleConfig().hull_radius


def test_a_vehicle_with_a_hull_size_is_drawn_as_a_box_under_its_thrusters():
    from pydrake.geometry import Box, Sphere
    from auv_drake.model.vehicle_files import load_vehicle
    from auv_drake.viewer.geometry import HOUSING_RADIUS
    scene_graph = SceneGraph()
    geometry = OdinGeometry(scene_graph, load_vehicle("bluerov2_heavy"))
    inspector = scene_graph.model_inspector()
    hull = inspector.GetShape(geometry.hull_geometry_id)
    assert isinstance(hull, Box)
    assert (hull.width(), hull.depth(), hull.height()) == (0.457, 0.575, 0.5 * 0.457)
    X_BH = inspector.GetPoseInFrame(geometry.hull_geometry_id)
    assert X_BH.translation()[2] + hull.height() / 2 == pytest.approx(-HOUSING_RADIUS)
    np.testing.assert_allclose(geometry.thruster_positions,
                               [[0.156, 0.111], [0.156, -0.111], [-0.156, 0.111],
                                [-0.156, -0.111]])
    marker = inspector.GetPoseInFrame(geometry.heading_marker_geometry_id).translation()
    assert marker[0] == pytest.approx(0.457 / 2 + 0.03)
    # ODIN (no hull_size) keeps its sphere, its heading marker where it was.
    scene_graph = SceneGraph()
    odin = OdinGeometry(scene_graph, VehicleConfig())
    assert isinstance(scene_graph.model_inspector().GetShape(odin.hull_geometry_id), Sphere)
    assert scene_graph.model_inspector().GetPoseInFrame(
        odin.heading_marker_geometry_id).translation()[0] == VehicleConfig().hull_radius + 0.03


def test_geometry_validates_vehicle_parameters():
    with pytest.raises(ValueError, match="hull_radius"):
        OdinGeometry(SceneGraph(), VehicleConfig(hull_radius=-1.0))


# ----------------------------------------------------------------------------------------------
# Overlay signals.

def test_thruster_arrow_signals_hand_values():
    options = OverlayOptions(thruster_arrow_length=0.6, saturation_tolerance=1e-3)
    command = np.array([80.0, 40.0, -80.0 + 5e-4, 0.0])
    loss = np.array([0.5, 0.0, 0.0, 1.0])
    length, shaft, head = thruster_arrow_signals(command, loss, [LIMIT] * 4, options)
    np.testing.assert_allclose(length, [0.6, 0.3, -0.6 + 0.6 * 5e-4 / 80, 0.0])
    red, cyan, magenta = np.array([0.95, 0.1, 0.1]), np.array([0.1, 0.85, 0.95]), \
        np.array([0.85, 0.0, 0.85])
    np.testing.assert_allclose(shaft, [red, cyan, red, cyan])  # within tolerance = saturated
    np.testing.assert_allclose(head, [(red + magenta) / 2, cyan, red, magenta])


def test_clock_segments_spell_the_time():
    # "12.3": digits 1, 2, 3 in seven-segment form.
    lit = clock_segments([12.3, 5.0, 0.0], integer_digits=2)
    as_text = lambda row: "".join(s for s, on in zip("abcdefg", row) if on)  # noqa: E731
    assert [as_text(r) for r in lit[0]] == ["bc", "abdeg", "abcdg"]
    assert [as_text(r) for r in lit[1]] == ["", "acdfg", "abcdef"]  # leading zero blank
    assert [as_text(r) for r in lit[2]] == ["", "abcdef", "abcdef"]  # "0.0" keeps its zero


def test_keyframe_indices_keep_interpolation_within_tolerance():
    frames = np.arange(1800)
    ramp = np.column_stack([0.01 * frames, -0.02 * frames])
    assert list(keyframe_indices(ramp, 1e-6)) == [0, 1799]
    step = (frames >= 700).astype(float)[:, None]
    keys = keyframe_indices(step, 1e-6)
    assert 699 in keys and 700 in keys
    rng = np.random.default_rng(3)
    signal = np.cumsum(rng.normal(size=(1800, 2)), axis=0) * 1e-2 + np.sin(frames / 50)[:, None]
    keys = keyframe_indices(signal, 5e-3)
    assert len(keys) < 1800
    for column in range(2):
        rebuilt = np.interp(frames, keys, signal[keys, column])
        assert np.max(np.abs(rebuilt - signal[:, column])) <= 5e-3 + 1e-12


def test_options_validate_name_the_field():
    with pytest.raises(ValueError, match="OverlayOptions.publish_period"):
        OverlayOptions(publish_period=0.0).validate()
    with pytest.raises(ValueError, match="OverlayOptions.trail_chunk_duration"):
        OverlayOptions(trail_period=1.0, trail_chunk_duration=0.5).validate()
    with pytest.raises(ValueError, match="MeshcatOptions.port"):
        MeshcatOptions(port=80).validate()


# ----------------------------------------------------------------------------------------------
# Live overlay.

def test_live_overlay_draws_the_current_values():
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    builder = DiagramBuilder()
    state = [1.0, 2.0, 0.3, 0.0, 0.0, 0.0]
    thrust = [LIMIT, 40.0, -20.0, 0.0]
    loss = [0.5, 0.0, 0.0, 0.0]
    options = OverlayOptions()
    overlay = builder.AddSystem(MeshcatOverlay(meshcat, VehicleConfig(), [LIMIT] * 4,
                                               desired_path_xy=[[0, 0], [1, 1], [2, 0]],
                                               duration=10.0, options=options))
    for port, value in ((overlay.get_state_input_port(), state),
                        (overlay.get_thrust_command_input_port(), thrust),
                        (overlay.get_effectiveness_loss_input_port(), loss),
                        (overlay.get_current_input_port(), [0.3, -0.4, 0.0])):
        builder.Connect(builder.AddSystem(ConstantVectorSource(value)).get_output_port(), port)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(1.0)
    html = meshcat.StaticHtml()
    properties = html_properties(html)
    body = f"{OVERLAY_ROOT}/vehicle"
    assert properties[(body, "position")] == pytest.approx([1.0, 2.0, 0.0])
    assert properties[(f"{body}/body", "quaternion")] == pytest.approx(
        [0.0, 0.0, math.sin(0.15), math.cos(0.15)])
    for i, command in enumerate(thrust):
        shaft = properties[(f"{body}/body/thruster_{i + 1}/shaft", "scale")]
        expected = command / LIMIT * options.thruster_arrow_length
        assert shaft[0] == pytest.approx(expected if command else 1e-6)
    assert properties[(f"{body}/body/thruster_1/shaft/geometry/<object>", "color")][:3] == \
        pytest.approx([0.95, 0.1, 0.1])  # thruster 1 at its limit
    # current arrow: heading atan2(-0.4, 0.3), length 0.5 m/s * scale
    heading = math.atan2(-0.4, 0.3)
    assert properties[(f"{body}/current", "quaternion")] == pytest.approx(
        [0.0, 0.0, math.sin(heading / 2), math.cos(heading / 2)])
    assert properties[(f"{body}/current/offset/shaft", "scale")][0] == pytest.approx(
        0.5 * options.current_arrow_scale)
    # the clock shows 1.0 s: ones digit "1", tenths "0"
    lit = {name: properties[(f"{OVERLAY_ROOT}/clock/digit_1/{name}", "visible")]
           for name in "abcdefg"}
    assert [name for name, on in lit.items() if on] == ["b", "c"]
    # the trail: a stationary vehicle draws its segment at (1, 2)
    trail = html_objects(html)[f"{OVERLAY_ROOT}/trail/00000"]
    vertices = trail["geometries"][0]["data"]["attributes"]["position"]["array"]
    np.testing.assert_allclose(vertices.reshape(-1, 3)[:, :2], [[1.0, 2.0]] * (len(vertices) // 3))


def test_closed_loop_visualization_is_fed_by_the_closed_loops_blocks():
    # The closed loop with a turning current: "current" is then the turn, not the source.
    scenario = paper_scenario()
    scenario.current.turning.rate = 0.5
    from auv_drake.viewer.live import closed_loop_visualization

    loop = build_closed_loop(scenario, visualization=closed_loop_visualization(
        Meshcat(MeshcatParams(host="localhost", port=0))))
    context = loop.diagram.CreateDefaultContext()
    context.SetTime(2.0)  # the turn has turned the current by 1 rad
    loop.diagram.ForcedPublish(context)  # draws the overlay once, reading every input
    overlay = loop.diagram.GetSubsystemByName("meshcat_overlay")
    overlay_context = overlay.GetMyContextFromRoot(context)
    turn = loop.diagram.GetSubsystemByName("current")
    assert turn is loop.current and type(turn).__name__.startswith("CurrentDirectionTurn")
    for overlay_port, block, name in ((overlay.get_state_input_port(), loop.plant, "state"),
                                      (overlay.get_current_input_port(), loop.current, "current"),
                                      (overlay.get_thrust_command_input_port(), loop.allocation,
                                       "thrust_command"),
                                      (overlay.get_reference_input_port(), loop.reference,
                                       "reference")):
        expected = block.GetOutputPort(name).Eval(block.GetMyContextFromRoot(context))
        np.testing.assert_array_equal(overlay_port.Eval(overlay_context), expected)
    source = loop.diagram.GetSubsystemByName("current_source")
    unturned = source.GetOutputPort("current").Eval(source.GetMyContextFromRoot(context))
    assert np.linalg.norm(overlay.get_current_input_port().Eval(overlay_context)[:2]
                          - unturned[:2]) > 0.1
    geometry = loop.diagram.GetSubsystemByName("odin_geometry")
    assert geometry.vehicle == scenario.vehicle
    # The overlay's desired path is the path block's "desired" (x_d, y_d), sampled from t = 0.
    path_context = loop.path.CreateDefaultContext()
    np.testing.assert_allclose(overlay.desired_path_xy[0],
                               loop.path.GetOutputPort("desired").Eval(path_context)[:2])


# ----------------------------------------------------------------------------------------------
# Playback.

def test_playback_animation_covers_the_log(html, log):
    tracks = html_animation(html)
    body = [path for path in tracks if path.endswith("/odin_body")]
    assert len(body) == 1, sorted(tracks)  # the SceneGraph frame, drawn by MeshcatVisualizer
    frames, positions, fps = tracks[body[0]][".position"]
    assert fps == FPS
    times = frames / fps
    assert times[0] == 0.0
    assert times[-1] == pytest.approx(log["t"][-1], abs=1.0 / fps)
    assert np.all(np.diff(frames) == 1)  # every frame of the vehicle
    # The recorded vehicle follows the log (linear interpolation at the frame times).
    for k in (0, 299, 600, 1234, len(frames) - 1):
        t = times[k]
        x, y, psi = (np.interp(t, log["t"], log["state"][:, j]) for j in range(3))
        assert positions[k] == pytest.approx([x, y, 0.0], abs=1e-9)
        quaternion = tracks[body[0]][".quaternion"][1][k]  # three.js order x, y, z, w
        assert abs(np.dot(quaternion, [0, 0, math.sin(psi / 2), math.cos(psi / 2)])) == \
            pytest.approx(1.0, abs=1e-9)


def test_playback_overlay_tracks_follow_the_log(html, log):
    tracks = html_animation(html)
    options = OverlayOptions()
    for i in range(4):
        frames, scales, fps = tracks[f"{OVERLAY_ROOT}/vehicle/body/thruster_{i + 1}/shaft"][
            ".scale"]
        assert frames[-1] / fps == pytest.approx(log["t"][-1], abs=1.0 / fps)
        # keyframes are exact samples of command / limit * arrow length
        for frame, scale in list(zip(frames, scales))[::7]:
            command = np.interp(frame / fps, log["t"], log["thrust_command"][:, i])
            expected = command / LIMIT * options.thruster_arrow_length
            assert abs(scale[0]) == pytest.approx(max(abs(expected), 1e-6), abs=1e-6)
    # Arrow colours at every key: shaft red when saturated, else cyan; head blended toward
    # magenta by the effectiveness loss (thruster 1 ramps to 0.5 after 20 s).
    red, cyan, magenta = np.array([0.95, 0.1, 0.1]), np.array([0.1, 0.85, 0.95]), \
        np.array([0.85, 0.0, 0.85])
    for i in range(4):
        path = f"{OVERLAY_ROOT}/vehicle/body/thruster_{i + 1}"
        for frame, colour in zip(*tracks[f"{path}/head/geometry/<object>"][
                ".material.color"][:2]):
            t = frame / FPS
            command = np.interp(t, log["t"], log["thrust_command"][:, i])
            loss = np.interp(t, log["t"], log["effectiveness_loss"][:, i])
            shaft = red if abs(command) >= LIMIT - 1e-3 else cyan
            np.testing.assert_allclose(colour, (1 - loss) * shaft + loss * magenta, atol=1e-9)
    frames, colours, _ = tracks[f"{OVERLAY_ROOT}/vehicle/body/thruster_1/head/geometry/"
                                "<object>"][".material.color"]
    assert len(frames) > 10 and np.ptp(np.array(colours)[:, 1]) > 0.3  # it does change
    # trail segments appear over the run, none before its time
    trail = {path: track[".visible"] for path, track in tracks.items()
             if path.startswith(f"{OVERLAY_ROOT}/trail/")}
    assert len(trail) == math.ceil(DURATION / options.trail_chunk_duration)
    shown_at = sorted(frames[list(values).index(True)] / fps
                      for frames, values, fps in trail.values())
    assert shown_at[0] == pytest.approx(options.trail_chunk_duration, abs=1.0 / FPS)
    assert shown_at[-1] == pytest.approx(DURATION, abs=1.0 / FPS)


def _normalised(html):
    """The page with its data commands decoded and ids (uuids) replaced, for comparison."""
    uuid = re.compile(r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")

    def scrub(value):
        if isinstance(value, dict):
            return {k: scrub(v) for k, v in value.items()}
        if isinstance(value, list):
            return [scrub(v) for v in value]
        if isinstance(value, str) and uuid.match(value):
            return "<uuid>"
        if isinstance(value, np.ndarray):
            return value.tolist()
        return value

    return _COMMAND_RE.sub("<data>", html), scrub(html_commands(html))


def test_playback_is_reproducible_and_the_cli_writes_the_same_file(run_dir, html, tmp_path):
    again = tmp_path / "again.html"
    write_playback_html(run_dir / "log.npz", again)
    assert _normalised(again.read_text(encoding="utf-8")) == _normalised(html)
    cli_out = tmp_path / "cli.html"
    assert main(["playback", str(run_dir), "--out", str(cli_out)]) == 0
    assert _normalised(cli_out.read_text(encoding="utf-8")) == _normalised(html)


def test_playback_rejects_an_incomplete_log(tmp_path):
    log = synthetic_log(duration=1.0)
    del log["effectiveness_loss"]
    np.savez(tmp_path / "log.npz", **log)
    with pytest.raises(ValueError, match="effectiveness_loss"):
        write_playback_html(tmp_path / "log.npz", tmp_path / "playback.html")


def test_playback_reads_the_vehicle_of_the_run_as_the_scenario_loader_does(tmp_path):
    scenario = paper_scenario()
    scenario.vehicle.hull_radius = 0.4
    scenario.vehicle.mass = 150.0
    (tmp_path / "scenario.yaml").write_text(scenario.to_yaml())
    vehicle = _run_vehicle_params(tmp_path / "log.npz")
    assert vehicle == load_scenario(str(tmp_path / "scenario.yaml")).vehicle
    assert (vehicle.hull_radius, vehicle.mass) == (0.4, 150.0)
    # A scenario file without a vehicle gets the scenario's default vehicle.
    (tmp_path / "scenario.yaml").write_text("name: short\nduration: 2.0\n")
    assert _run_vehicle_params(tmp_path) == load_scenario(str(tmp_path / "scenario.yaml")).vehicle
    (tmp_path / "scenario.yaml").write_text("vehicle:\n  hull_radius: -1.0\n")
    with pytest.raises(ValueError, match="scenario.yaml.*hull_radius"):
        _run_vehicle_params(tmp_path)
    (tmp_path / "scenario.yaml").write_text("vehicle:\n  hull_colour: 1.0\n")
    with pytest.raises(ValueError, match="scenario.yaml.*hull_colour"):
        _run_vehicle_params(tmp_path)
    assert _run_vehicle_params({"t": np.zeros(2)}) is None  # a log given as arrays


def test_import_starts_no_server_and_no_other_module_imports_the_viewer():
    # Count socket file descriptors of a fresh interpreter before and after the import (a Meshcat
    # server would open a listening socket), after importing every other module of the package.
    code = (
        "import os, sys, pkgutil, importlib\n"
        "import pydrake.geometry, pydrake.systems.framework\n"
        "def sockets():\n"
        "    fds = os.listdir('/proc/self/fd')\n"
        "    return sum(os.readlink('/proc/self/fd/' + f).startswith('socket:')\n"
        "               for f in fds if os.path.exists('/proc/self/fd/' + f))\n"
        "import auv_drake\n"
        "names = [m.name for m in pkgutil.walk_packages(auv_drake.__path__, 'auv_drake.')]\n"
        "# walk_packages imports auv_drake.viewer (its __init__ imports nothing) to list it.\n"
        "viewer = [n for n in names if n.startswith('auv_drake.viewer.')]\n"
        "assert 'auv_drake.viewer.playback' in viewer, names\n"
        "for name in names:\n"
        "    if name not in viewer:\n"
        "        importlib.import_module(name)\n"
        "loaded = [n for n in viewer if n in sys.modules]\n"
        "assert not loaded, f'imported at import time: {loaded}'\n"
        "before = sockets()\n"
        "for name in viewer:\n"
        "    importlib.import_module(name)\n"
        "assert sockets() == before, (before, sockets())\n"
        "print('ok')\n")
    assert python_output(code, timeout=300).strip() == "ok"


# ----------------------------------------------------------------------------------------------
# A real browser.

def _chromium():
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("CI", "").lower() not in ("", "0", "false", "no"):
        pytest.fail("CI is set but no chromium binary is on PATH (.ci/run installs Debian's "
                    "chromium)")
    pytest.skip("no chromium binary on PATH (apt-get install -y chromium)")


def _camera(html):
    """Camera position and target in Drake's z-up world, read from the page."""
    properties = html_properties(html)
    position = properties[("/Cameras/default/rotated/<object>", "position")]
    target = [c["value"] for c in html_commands(html) if c["type"] == "set_target"][-1]
    # three.js is y-up: (x, y, z)_three = (x, z, -y)_drake
    to_drake = lambda p: np.array([p[0], -p[2], p[1]])  # noqa: E731
    return to_drake(position), to_drake(target)


# The browser renders in software (SwiftShader) and the page plays in real time, so it plays a
# short flight (the whole 60 s playback would cost a minute of wall time per run of the test).
BROWSER_DURATION = 4.0

#: The page's own state: the recorded animation has played to its end and stopped there.
ANIMATION_FINISHED = ("typeof viewer !== 'undefined' && viewer.animator.duration > 0 && "
                      "!viewer.animator.playing && "
                      "viewer.animator.time >= viewer.animator.duration - 0.05")


def _playback_screenshot(run_dir):
    """(the page's HTML, the log, the screenshot as an (768, 1024, 3) float RGB array, the
    animation's duration) of ``run_dir``'s playback, shot once its animation has ended."""
    from devtools import headless_chromium
    from PIL import Image

    html = (run_dir / "playback.html").read_text(encoding="utf-8")
    with np.load(run_dir / "log.npz") as data:
        log = {name: data[name] for name in data.files}
    binary = _chromium()
    screenshot = run_dir / "playback.png"
    # Chromium's DevTools protocol, not --screenshot with --virtual-time-budget: that mode hung
    # on a loaded machine (tests/devtools.py). The page says when its animation has ended.
    with headless_chromium(binary, 1024, 768) as page:
        page.call("Page.navigate", url=(run_dir / "playback.html").resolve().as_uri())
        page.wait_for(ANIMATION_FINISHED, timeout_s=300.0)
        duration = page.evaluate("viewer.animator.duration")
        page.call("Runtime.evaluate", awaitPromise=True, expression=(
            "new Promise(done => requestAnimationFrame(() => requestAnimationFrame("
            "() => done(true))))"))
        screenshot.write_bytes(page.screenshot_png())
    image = np.asarray(Image.open(screenshot).convert("RGB"), dtype=float) / 255.0
    return html, log, image, duration


def _yellow(image):
    """The hull's pixels: yellow (1.0, 0.8, 0.0) under Phong lighting."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    value, low = image.max(axis=2), image.min(axis=2)
    chroma = np.maximum(value - low, 1e-9)
    hue = 60.0 * (g - b) / chroma  # valid where red is the largest channel
    saturation = chroma / np.maximum(value, 1e-9)
    return (r >= g) & (r == value) & (hue > 38) & (hue < 60) & (saturation > 0.5) \
        & (value > 0.45)


@pytest.fixture(scope="module")
def short_run_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("short_run")
    np.savez_compressed(folder / "log.npz", **synthetic_log(duration=BROWSER_DURATION))
    write_playback_html(folder / "log.npz", folder / "playback.html")
    return folder


@pytest.mark.browser
def test_chromium_draws_the_vehicle(short_run_dir):

    html, log, image, duration = _playback_screenshot(short_run_dir)
    assert duration == pytest.approx(BROWSER_DURATION, abs=0.05)
    height, width, _ = image.shape
    assert (width, height) == (1024, 768)
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    yellow = _yellow(image)
    count = int(yellow.sum())

    # Where and how big the hull must appear: Meshcat's default perspective camera has a
    # 75 degree vertical field of view; the page says where the camera is.
    camera, target = _camera(html)
    focal = (height / 2) / math.tan(math.radians(75.0 / 2))
    distance = camera[2]
    radius = VehicleConfig().hull_radius
    radius_px = focal * radius / math.sqrt(distance ** 2 - radius ** 2)
    expected_area = math.pi * radius_px ** 2
    assert 0.5 * expected_area <= count <= 1.6 * expected_area, (count, expected_area)

    x, y = log["state"][-1, :2]  # the animation holds its last frame
    u = width / 2 + focal * (x - target[0]) / distance
    v = height / 2 - focal * (y - target[1]) / distance
    rows, columns = np.nonzero(yellow)
    assert np.median(columns) == pytest.approx(u, abs=0.3 * radius_px)
    assert np.median(rows) == pytest.approx(v, abs=0.3 * radius_px)

    # Not a blank page otherwise: the reference path (green, offset 0.1 m from the flown path
    # in this log) is drawn as a line about as long on screen as the arc it covers; the desired
    # path (blue) lies under the flown trail here and shows only between its dashes.
    green = (g > 0.5) & (g - r > 0.2) & (g - b > 0.2)
    arc = np.sum(np.hypot(np.diff(log["reference"][:, 0]), np.diff(log["reference"][:, 1])))
    assert green.sum() > 0.5 * focal * arc / distance, (int(green.sum()), focal * arc / distance)
    blue = (b > 0.6) & (b - r > 0.3) & (b - g > 0.2)
    assert blue.sum() > 20


#: The BlueROV2's thrust in the browser test: half the log's limit on every thruster (0.3 m
#: arrows, none saturated).
BLUEROV2_THRUST = 0.5 * LIMIT


@pytest.fixture(scope="module")
def bluerov2_run_dir(tmp_path_factory):
    from auv_drake.model.vehicle_files import load_vehicle
    folder = tmp_path_factory.mktemp("bluerov2_run")
    log = synthetic_log(duration=BROWSER_DURATION)
    log["thrust_command"] = log["delivered_thrust"] = np.full_like(log["thrust_command"],
                                                                   BLUEROV2_THRUST)
    log["effectiveness_loss"] = np.zeros_like(log["effectiveness_loss"])
    np.savez_compressed(folder / "log.npz", **log)
    write_playback_html(folder / "log.npz", folder / "playback.html",
                        vehicle=load_vehicle("bluerov2_heavy"))
    return folder


@pytest.mark.browser
def test_chromium_draws_the_bluerov2_hull_and_its_four_thruster_arrows(bluerov2_run_dir):
    from auv_drake.model.vehicle_files import load_vehicle
    from auv_drake.viewer.geometry import HOUSING_RADIUS

    html, log, image, _ = _playback_screenshot(bluerov2_run_dir)
    height, width, _ = image.shape
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    yellow = _yellow(image)
    cyan = (b > 0.6) & (g > 0.55) & (r < 0.4)

    camera, target = _camera(html)
    focal = (height / 2) / math.tan(math.radians(75.0 / 2))
    x, y, psi = log["state"][-1, :3]  # the animation holds its last frame
    c, s = math.cos(psi), math.sin(psi)

    def pixel(point_body, z=0.0):
        """Pixel (column, row) of a body-frame point at height z."""
        X = x + c * point_body[0] - s * point_body[1]
        Y = y + s * point_body[0] + c * point_body[1]
        distance = camera[2] - z
        return (width / 2 + focal * (X - target[0]) / distance,
                height / 2 - focal * (Y - target[1]) / distance)

    # The hull: a 0.457 m x 0.575 m box seen from above, turned by psi. Its yellow pixels, in
    # body axes, span what its eight corners span on screen (the top face, and a sliver of the
    # sides in perspective); a circle of hull_radius 0.23 m would span about 0.46 m both ways.
    # The thrusters and their arrows, drawn over it, hide part of its top.
    # (Only near the vehicle: the world frame's axes at the origin are drawn in orange.)
    scale = focal / (camera[2] + HOUSING_RADIUS)  # px per m at the box's top face
    centre_u, centre_v = pixel([0.0, 0.0], -HOUSING_RADIUS)

    def body_axes(columns, rows):
        du, dv = (np.asarray(columns) - centre_u) / scale, -(np.asarray(rows) - centre_v) / scale
        return c * du + s * dv, -s * du + c * dv

    rows, columns = np.nonzero(yellow)
    near_vehicle = np.hypot(columns - centre_u, rows - centre_v) < 0.6 * scale
    rows, columns = rows[near_vehicle], columns[near_vehicle]
    along, across = body_axes(columns, rows)
    box_height = 0.5 * 0.457
    corners = [pixel([sx * 0.457 / 2, sy * 0.575 / 2], z) for sx in (-1, 1) for sy in (-1, 1)
               for z in (-HOUSING_RADIUS, -HOUSING_RADIUS - box_height)]
    corner_along, corner_across = body_axes(*zip(*corners))
    assert np.ptp(along) == pytest.approx(np.ptp(corner_along), rel=0.06), np.ptp(along)
    assert np.ptp(across) == pytest.approx(np.ptp(corner_across), rel=0.06), np.ptp(across)
    assert 0.4 * 0.457 * 0.575 * scale ** 2 <= len(rows) <= 1.2 * 0.457 * 0.575 * scale ** 2

    # Four thrust arrows, one at each thruster, along its direction: cyan pixels beyond the
    # housing (0.09 m) along each arrow, and no cyan anywhere else near the vehicle (the world
    # frame's axes at the origin have a light blue one).
    vehicle = load_vehicle("bluerov2_heavy")
    arrow = BLUEROV2_THRUST / LIMIT * 0.6
    rows, columns = np.nonzero(cyan)
    near_vehicle = np.hypot(columns - centre_u, rows - centre_v) < 1.0 * scale
    rows, columns = rows[near_vehicle], columns[near_vehicle]
    claimed = np.zeros(len(rows), dtype=bool)
    for thruster in vehicle.thrusters:
        angle = math.radians(thruster.direction)
        direction = np.array([math.cos(angle), math.sin(angle)])
        start = np.asarray(thruster.position)
        near = np.zeros(len(rows), dtype=bool)
        for fraction in np.linspace(0.0, 1.0, 21):
            u, v = pixel(start + fraction * (arrow + 0.12) * direction)
            near |= np.hypot(columns - u, rows - v) < max(4.0, 0.05 * scale)
        u, v = pixel(start + 0.6 * arrow * direction)
        assert np.sum(np.hypot(columns - u, rows - v) < max(4.0, 0.05 * scale)) >= 5, \
            thruster.name
        claimed |= near
    assert claimed.mean() > 0.97, claimed.mean()


def test_writing_a_playback_logs_no_meshcat_server_to_open(tmp_path, caplog):
    # The recording's private Meshcat is not meant to be opened: its "listening" line is not
    # logged (a live `--meshcat` server's still is, by viewer.server).
    import logging

    from auv_drake.viewer.playback import playback_html
    t = np.linspace(0.0, 0.2, 21)
    log = {"t": t, "state": np.zeros((21, 6)), "reference": np.zeros((21, 9)),
           "desired": np.zeros((21, 9)), "thrust_command": np.zeros((21, 4)),
           "thrust_limits": np.full(4, 100.0), "effectiveness_loss": np.zeros((21, 4)),
           "current": np.zeros((21, 3))}
    with caplog.at_level(logging.INFO, logger="drake"):
        html = playback_html(log)
    assert "<html" in html.lower()
    assert not [record for record in caplog.records if "listening" in record.getMessage()]
    assert logging.getLogger("drake").level == logging.INFO  # the level is given back
