"""Tests of auv_drake.blocks.plant: parameters, vehicle math helpers, OdinPlant."""

import dataclasses

import numpy as np
import pytest

from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff
from pydrake.symbolic import Evaluate, Expression, Variable
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from auv_drake.blocks.plant import OdinPlant, OdinPlant_
from auv_drake.model.vehicle import (
    ODIN_THRUSTER_MATRIX,
    VehicleConfig,
    OdinState,
    body_acceleration,
    coriolis_added_mass,
    coriolis_rigid_body,
    damping_matrix,
    diagonal_hydrodynamic_force,
    hydrodynamic_force,
    hydrodynamic_parameters,
    input_matrix_world,
    kinetic_energy,
    mass_matrix,
    relative_velocity,
    rotation_matrix,
    unknown_dynamics_world,
)
from auv_drake.model.vehicle_files import load_vehicle, shipped_vehicle_names
from conftest import feedthrough, fixed_input_context

B_ODIN = np.array(ODIN_THRUSTER_MATRIX)


# -- an independent, scalar-by-scalar transcription of Eq. 1 ---------------

def hand_derivatives(p: VehicleConfig, state, thrust, current):
    """Eq. 1 written out component by component (no helper reused)."""
    x, y, psi, u, v, r = state
    Vx, Vy, Vz = current
    c, s = np.cos(psi), np.sin(psi)
    # nu_r = nu - J^T V_c
    u_r = u - (c * Vx + s * Vy)
    v_r = v - (-s * Vx + c * Vy)
    r_r = r - Vz
    X, Y, N = p.thruster_matrix_array() @ np.asarray(thrust, float)
    m, Xa, Ya, Na = (p.mass, p.added_mass_surge, p.added_mass_sway,
                     p.added_inertia_yaw)
    u_dot = (X + m * v * r + Ya * v_r * r_r
             - (p.linear_drag_surge + p.quadratic_drag_surge * abs(u_r))
             * u_r) / (m + Xa)
    v_dot = (Y - m * u * r - Xa * u_r * r_r
             - (p.linear_drag_sway + p.quadratic_drag_sway * abs(v_r))
             * v_r) / (m + Ya)
    r_dot = (N + (Xa - Ya) * u_r * v_r
             - (p.linear_drag_yaw + p.quadratic_drag_yaw * abs(r_r))
             * r_r) / (p.yaw_inertia + Na)
    return np.array([c * u - s * v, s * u + c * v, r, u_dot, v_dot, r_dot])


def make_context(plant, state, thrust, current=None):
    """The plant at ``state`` with fixed thrust and, unless ``None``, current."""
    inputs = {"thrust": thrust} if current is None else {"thrust": thrust, "current": current}
    return fixed_input_context(plant, inputs, state=state)


# Drake's NaN-boxed Expression trips numpy's floating-point "invalid" flag
# in object-array arithmetic (drake#17898): a spurious warning, not an error.
SYMBOLIC_NUMPY_WARNING = pytest.mark.filterwarnings(
    "ignore:invalid value encountered:RuntimeWarning")

ASYMMETRIC = VehicleConfig(added_mass_sway=80.0, added_inertia_yaw=1.5)


# -- parameters -------------------------------------------------------------

def test_default_parameters_match_the_paper_page():
    p = VehicleConfig()
    p.validate()
    assert p.mass == 123.8 and p.yaw_inertia == 5.72
    np.testing.assert_array_equal(p.thruster_matrix_array(), B_ODIN)
    np.testing.assert_allclose(
        mass_matrix(p), np.diag([181.8, 181.8, 5.72]), rtol=1e-12)
    # Sphere added mass 0.5 rho (4/3) pi R^3 with rho = 1025 (docs/paper.md §1).
    assert p.added_mass_surge == pytest.approx(
        0.5 * 1025 * 4 / 3 * np.pi * p.hull_radius ** 3, rel=0.01)


@pytest.mark.parametrize("field, value, words", [
    ("mass", -1.0, "VehicleConfig.mass must be > 0"),
    ("mass", 0.0, "VehicleConfig.mass must be > 0"),
    ("yaw_inertia", 0.0, "VehicleConfig.yaw_inertia must be > 0"),
    ("linear_drag_sway", -0.1, "VehicleConfig.linear_drag_sway must be >= 0"),
    ("quadratic_drag_yaw", -2.0,
     "VehicleConfig.quadratic_drag_yaw must be >= 0"),
    ("added_mass_surge", -200.0,
     "VehicleConfig.added_mass_surge = -200.0 makes the mass matrix M not "
     "positive definite"),
    ("added_inertia_yaw", -5.72, "VehicleConfig.added_inertia_yaw"),
    ("mass", float("nan"), "VehicleConfig.mass must be a finite number"),
    ("thruster_matrix", [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]],
     "VehicleConfig.thruster_matrix must be 3 x n with n >= 3"),
    ("thruster_matrix", [[1.0, 1.0, 0.0, 0.0], [2.0, 2.0, 0.0, 0.0],
                         [0.0, 0.0, 1.0, 1.0]],
     "VehicleConfig.thruster_matrix: B has rank 2, not 3"),
])
def test_validate_names_the_field(field, value, words):
    p = dataclasses.replace(VehicleConfig(), **{field: value})
    with pytest.raises(ValueError) as info:
        p.validate()
    assert words in str(info.value)
    # The plant refuses the same parameters.
    with pytest.raises(ValueError, match=field):
        OdinPlant(p)


def test_negative_added_mass_allowed_while_mass_matrix_stays_positive():
    VehicleConfig(added_mass_surge=-50.0).validate()


def test_from_yaml_text_and_file(tmp_path):
    text = (
        "mass: 100.0\n"
        "quadratic_drag_yaw: 3.0\n"
        "thruster_matrix: [[1, -1, -1, 1], [1, 1, -1, -1], "
        "[0.3, -0.3, 0.3, -0.3]]\n"
    )
    p = VehicleConfig.from_yaml(text)
    assert p.mass == 100.0 and p.quadratic_drag_yaw == 3.0
    assert p.yaw_inertia == 5.72  # absent keys keep their defaults
    assert p.thruster_matrix_array()[2, 1] == -0.3
    path = tmp_path / "odin.yaml"
    path.write_text(text)
    assert VehicleConfig.from_yaml(str(path)) == p
    assert VehicleConfig.from_yaml(path) == p


def test_from_yaml_unknown_key_names_key_and_file(tmp_path):
    with pytest.raises(ValueError) as info:
        VehicleConfig.from_yaml("mass: 100.0\nmas: 3.0\n")
    assert "'mas'" in str(info.value) and "<text>" in str(info.value)
    path = tmp_path / "bad.yaml"
    path.write_text("yaw_inerta: 1.0\n")
    with pytest.raises(ValueError) as info:
        VehicleConfig.from_yaml(str(path))
    assert "'yaw_inerta'" in str(info.value) and "bad.yaml" in str(info.value)


def test_from_yaml_validates():
    with pytest.raises(ValueError, match="VehicleConfig.mass must be > 0"):
        VehicleConfig.from_yaml("mass: -1.0\n")
    with pytest.raises(ValueError, match="not found"):
        VehicleConfig.from_yaml("no_such_file.yaml")


# -- helpers ----------------------------------------------------------------

@SYMBOLIC_NUMPY_WARNING
def test_rotation_matrix_is_a_rotation_for_all_scalar_types():
    psi = 0.7
    J = rotation_matrix(psi)
    np.testing.assert_allclose(J @ J.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(J[:2, 0], [np.cos(psi), np.sin(psi)])
    # AutoDiffXd: the derivative of J wrt psi is r-free dJ/dpsi.
    J_ad = rotation_matrix(AutoDiffXd(psi, np.array([1.0])))
    dJ = np.array([[e.derivatives()[0] if isinstance(e, AutoDiffXd) else 0.0
                    for e in row] for row in J_ad])
    np.testing.assert_allclose(
        dJ, [[-np.sin(psi), -np.cos(psi), 0], [np.cos(psi), -np.sin(psi), 0],
             [0, 0, 0]], atol=1e-15)
    # Expression.
    theta = Variable("psi")
    J_sym = rotation_matrix(Expression(theta))
    np.testing.assert_allclose(
        Evaluate(J_sym, {theta: psi}), J, atol=1e-15)


@SYMBOLIC_NUMPY_WARNING
def test_input_matrix_world_is_J_Minv_B():
    p = VehicleConfig()
    psi = -1.1
    G = input_matrix_world(p, psi)
    assert G.shape == (3, 4)
    expected = rotation_matrix(psi) @ np.diag(
        [1 / 181.8, 1 / 181.8, 1 / 5.72]) @ B_ODIN
    np.testing.assert_allclose(G, expected, rtol=1e-12)
    theta = Variable("psi")
    np.testing.assert_allclose(
        Evaluate(input_matrix_world(p, Expression(theta)), {theta: psi}),
        G, atol=1e-15)


def test_body_acceleration_hand_value():
    # Surge at 1 m/s, no current, no thrust: u_dot = -(7 + 72.5) / 181.8.
    p = VehicleConfig()
    nu = np.array([1.0, 0.0, 0.0])
    nu_dot = body_acceleration(p, nu, nu, np.zeros(3))
    np.testing.assert_allclose(nu_dot, [-79.5 / 181.8, 0.0, 0.0], atol=1e-15)
    # Pure yaw at 1 rad/s: r_dot = -(0.7 + 2.0) / 5.72.
    nu = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(
        body_acceleration(p, nu, nu, np.zeros(3)), [0, 0, -2.7 / 5.72],
        atol=1e-15)


def _matrix_products(vehicle, nu, nu_r):
    """-C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r as the matrices' products."""
    return (-coriolis_rigid_body(vehicle, nu) @ nu - coriolis_added_mass(vehicle, nu_r) @ nu_r
            - damping_matrix(vehicle, nu_r) @ nu_r)


def _diagonal_vehicles():
    vehicles = [load_vehicle(name) for name in shipped_vehicle_names()] + [ASYMMETRIC]
    diagonal = [vehicle for vehicle in vehicles if vehicle.is_diagonal()]
    assert len(diagonal) >= 3  # ODIN, BlueROV2 Heavy, the synthetic triangle
    return diagonal


@SYMBOLIC_NUMPY_WARNING
def test_the_closed_form_force_traces_to_the_matrix_products_expressions():
    """The traced plant (the single run) evaluates the closed form: its Expressions must be the
    matrix products' own (EqualTo), not just equal in value, for every diagonal vehicle."""
    nu = np.array([Expression(Variable(name)) for name in ("u", "v", "r")])
    nu_r = np.array([Expression(Variable(name)) for name in ("u_r", "v_r", "r_r")])
    for vehicle in _diagonal_vehicles():
        closed = diagonal_hydrodynamic_force(hydrodynamic_parameters(vehicle), *nu, *nu_r)
        for got, expected in zip(closed, _matrix_products(vehicle, nu, nu_r)):
            assert got.EqualTo(expected), (vehicle.name, got, expected)
        for got, expected in zip(hydrodynamic_force(vehicle, nu, nu_r), closed):
            assert got.EqualTo(expected)


def test_the_closed_form_force_is_the_matrix_products_in_floats_and_in_a_batch():
    rng = np.random.default_rng(7)
    for vehicle in _diagonal_vehicles():
        nu = rng.uniform(-1.5, 1.5, (20, 3))
        nu_r = nu - rng.uniform(-0.8, 0.8, (20, 3)) * [1.0, 1.0, 0.0]
        batch = hydrodynamic_force(vehicle, nu, nu_r)
        for i in range(20):
            one = hydrodynamic_force(vehicle, nu[i], nu_r[i])
            np.testing.assert_array_equal(one, diagonal_hydrodynamic_force(
                hydrodynamic_parameters(vehicle), *nu[i], *nu_r[i]))
            expected = _matrix_products(vehicle, nu[i], nu_r[i])
            np.testing.assert_allclose(one, expected, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(batch[i], expected, rtol=1e-12, atol=1e-12)


def test_relative_velocity_hand_value():
    # Heading north (psi = pi/2) into a current flowing north at 1 m/s:
    # the water passes backwards, nu_r = nu - [1, 0, 0].
    nu_r = relative_velocity(np.pi / 2, [2.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    np.testing.assert_allclose(nu_r, [1.0, 0.0, 0.0], atol=1e-15)


# -- the plant ----------------------------------------------------------------

def test_ports_and_state_names():
    plant = OdinPlant()
    assert plant.get_thrust_input_port().get_name() == "thrust"
    assert plant.get_thrust_input_port().size() == 4
    assert plant.get_current_input_port().get_name() == "current"
    assert plant.get_current_input_port().size() == 3
    for name, size in [("state", 6), ("pose", 3), ("world_velocity", 3),
                       ("unknown_dynamics", 3)]:
        port = plant.GetOutputPort(name)
        assert port.size() == size
    assert plant.get_state_output_port().get_name() == "state"
    assert plant.get_pose_output_port().get_name() == "pose"
    assert plant.get_world_velocity_output_port().get_name() == \
        "world_velocity"
    assert plant.get_unknown_dynamics_output_port().get_name() == \
        "unknown_dynamics"
    assert plant.num_continuous_states() == 6
    view = OdinState(np.arange(6.0))
    assert view.psi == 2.0 and view.r == 5.0


def test_set_initial_state_and_outputs():
    plant = OdinPlant()
    context = plant.CreateDefaultContext()
    plant.get_thrust_input_port().FixValue(context, np.zeros(4))
    plant.set_initial_state(context, [1.0, 2.0, np.pi / 2], [0.5, 0.1, 0.2])
    np.testing.assert_allclose(
        plant.get_state_output_port().Eval(context),
        [1.0, 2.0, np.pi / 2, 0.5, 0.1, 0.2])
    np.testing.assert_allclose(
        plant.get_pose_output_port().Eval(context), [1.0, 2.0, np.pi / 2])
    # Heading north: surge goes to +y, sway to -x.
    np.testing.assert_allclose(
        plant.get_world_velocity_output_port().Eval(context),
        [-0.1, 0.5, 0.2], atol=1e-15)
    with pytest.raises(ValueError, match="set_initial_state"):
        plant.set_initial_state(context, [1.0, 2.0], [0.0, 0.0, 0.0])


@pytest.mark.parametrize("params", [VehicleConfig(), ASYMMETRIC])
def test_time_derivatives_match_hand_calculation(params):
    plant = OdinPlant(params)
    generator = np.random.default_rng(1)
    for _ in range(20):
        state = generator.uniform(-1, 1, 6) * [5, 5, 3, 1, 1, 1]
        thrust = generator.uniform(-80, 80, 4)
        current = np.append(generator.uniform(-0.7, 0.7, 2), 0.0)
        context = make_context(plant, state, thrust, current)
        np.testing.assert_allclose(
            plant.EvalTimeDerivatives(context).CopyToVector(),
            hand_derivatives(params, state, thrust, current),
            rtol=1e-12, atol=1e-14)


def test_time_derivative_hand_numbers():
    # At rest, psi = 0, thrust 10 N on thruster 1 only, no current:
    # X = Y = 7.071 N, N = 3.56 N m; accelerations X / 181.8, N / 5.72.
    plant = OdinPlant()
    context = make_context(plant, np.zeros(6), [10.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(
        plant.EvalTimeDerivatives(context).CopyToVector(),
        [0, 0, 0, 7.071 / 181.8, 7.071 / 181.8, 3.56 / 5.72], rtol=1e-12)
    # At rest in a current of 1 m/s along +x: nu_r = [-1, 0, 0], the water
    # drags the vehicle along +x with (7 + 72.5) N.
    context = make_context(plant, np.zeros(6), np.zeros(4), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(
        plant.EvalTimeDerivatives(context).CopyToVector(),
        [0, 0, 0, 79.5 / 181.8, 0, 0], atol=1e-15)


def test_unconnected_current_equals_zero_current():
    plant = OdinPlant()
    state = np.array([0.3, -0.2, 0.4, 0.6, -0.3, 0.2])
    thrust = np.array([5.0, -3.0, 2.0, 7.0])
    open_context = make_context(plant, state, thrust)
    zero_context = make_context(plant, state, thrust, np.zeros(3))
    assert not plant.get_current_input_port().HasValue(open_context)
    np.testing.assert_array_equal(
        plant.EvalTimeDerivatives(open_context).CopyToVector(),
        plant.EvalTimeDerivatives(zero_context).CopyToVector())
    np.testing.assert_array_equal(
        plant.get_unknown_dynamics_output_port().Eval(open_context),
        plant.get_unknown_dynamics_output_port().Eval(zero_context))


@pytest.mark.parametrize("params", [VehicleConfig(), ASYMMETRIC])
def test_unknown_dynamics_is_eta_ddot_minus_G_thrust(params):
    """F from the oracle port vs eta_ddot by central differences along xdot."""
    plant = OdinPlant(params)
    generator = np.random.default_rng(2)
    h = 1e-6
    for _ in range(10):
        state = generator.uniform(-1, 1, 6) * [5, 5, 3, 1, 1, 1]
        thrust = generator.uniform(-80, 80, 4)
        current = np.append(generator.uniform(-0.7, 0.7, 2), 0.0)
        context = make_context(plant, state, thrust, current)
        xdot = plant.EvalTimeDerivatives(context).CopyToVector()

        def world_velocity(x):
            c = make_context(plant, x, thrust, current)
            return plant.get_world_velocity_output_port().Eval(c)

        eta_ddot = (world_velocity(state + h * xdot)
                    - world_velocity(state - h * xdot)) / (2 * h)
        G = input_matrix_world(params, state[2])
        F = plant.get_unknown_dynamics_output_port().Eval(context)
        np.testing.assert_allclose(F, eta_ddot - G @ thrust, atol=1e-7)
        np.testing.assert_allclose(
            F, unknown_dynamics_world(params, state[:3], state[3:], current),
            atol=1e-14)


def test_direct_feedthrough():
    plant = OdinPlant()
    for output_name in ("state", "pose", "world_velocity", "unknown_dynamics"):
        assert not feedthrough(plant, "thrust", output_name), output_name
    for output_name in ("state", "pose", "world_velocity"):
        assert not feedthrough(plant, "current", output_name), output_name
    assert feedthrough(plant, "current", "unknown_dynamics")


def test_scalar_conversion_autodiff_matches_hand_derivatives():
    params = ASYMMETRIC
    plant = OdinPlant(params)
    plant_ad = plant.ToAutoDiffXd()
    assert isinstance(plant_ad, OdinPlant_[AutoDiffXd])
    assert plant_ad.vehicle == params
    state = np.array([0.2, -0.4, 0.9, 0.6, -0.3, 0.25])
    thrust = np.array([10.0, -20.0, 5.0, 7.0])
    current = np.array([0.2, -0.3, 0.0])
    context = plant_ad.CreateDefaultContext()
    context.SetContinuousState(InitializeAutoDiff(state).reshape(-1))
    plant_ad.get_thrust_input_port().FixValue(
        context, [AutoDiffXd(t) for t in thrust])
    plant_ad.get_current_input_port().FixValue(
        context, [AutoDiffXd(c) for c in current])
    xdot = plant_ad.EvalTimeDerivatives(context).CopyToVector()
    values = np.array([e.value() for e in xdot])
    np.testing.assert_allclose(
        values, hand_derivatives(params, state, thrust, current), rtol=1e-12)
    # Jacobian vs central differences of the hand transcription.
    jacobian = np.array([e.derivatives() for e in xdot])
    h = 1e-6
    numeric = np.column_stack([
        (hand_derivatives(params, state + h * e, thrust, current)
         - hand_derivatives(params, state - h * e, thrust, current)) / (2 * h)
        for e in np.eye(6)])
    np.testing.assert_allclose(jacobian, numeric, atol=1e-7)


def test_scalar_conversion_symbolic_evaluates_like_double():
    params = ASYMMETRIC
    plant = OdinPlant(params)
    plant_sym = plant.ToSymbolic()
    assert plant_sym.vehicle == params
    names = ["x", "y", "psi", "u", "v", "r"]
    x = [Variable(n) for n in names]
    T = [Variable(f"T{i}") for i in range(1, 5)]
    context = plant_sym.CreateDefaultContext()
    context.SetContinuousState([Expression(v) for v in x])
    plant_sym.get_thrust_input_port().FixValue(
        context, [Expression(t) for t in T])
    xdot = plant_sym.EvalTimeDerivatives(context).CopyToVector()
    F = plant_sym.get_unknown_dynamics_output_port().Eval(context)
    state = np.array([0.2, -0.4, 0.9, 0.6, -0.3, 0.25])
    thrust = np.array([10.0, -20.0, 5.0, 7.0])
    env = dict(zip(x, state)) | dict(zip(T, thrust))
    np.testing.assert_allclose(
        Evaluate(xdot, env).reshape(-1),
        hand_derivatives(params, state, thrust, np.zeros(3)), rtol=1e-12)
    np.testing.assert_allclose(
        Evaluate(F, env).reshape(-1),
        unknown_dynamics_world(params, state[:3], state[3:], np.zeros(3)),
        rtol=1e-12)
    # The x, y positions never appear in the dynamics.
    for e in xdot:
        assert x[0] not in e.GetVariables() and x[1] not in e.GetVariables()


def test_kinetic_energy_derivative_is_minus_drag_power():
    """No thrust, no current: dKE/dt = nu^T M nu_dot = -nu^T D(nu) nu <= 0,
    because C_RB and C_A are skew-symmetric (Fossen 2011)."""
    for params in (VehicleConfig(), ASYMMETRIC):
        plant = OdinPlant(params)
        M = mass_matrix(params)
        generator = np.random.default_rng(3)
        for _ in range(50):
            state = generator.uniform(-2, 2, 6)
            nu = state[3:]
            context = make_context(plant, state, np.zeros(4))
            nu_dot = plant.EvalTimeDerivatives(context).CopyToVector()[3:]
            power = nu @ M @ nu_dot
            drag = (
                (params.linear_drag_surge
                 + params.quadratic_drag_surge * abs(nu[0])) * nu[0] ** 2
                + (params.linear_drag_sway
                   + params.quadratic_drag_sway * abs(nu[1])) * nu[1] ** 2
                + (params.linear_drag_yaw
                   + params.quadratic_drag_yaw * abs(nu[2])) * nu[2] ** 2)
            assert power <= 0.0
            assert power == pytest.approx(-drag, rel=1e-10)


@pytest.mark.slow
def test_kinetic_energy_never_increases_along_simulation():
    params = ASYMMETRIC
    builder = DiagramBuilder()
    plant = builder.AddSystem(OdinPlant(params))
    zero_thrust = builder.AddSystem(ConstantVectorSource(np.zeros(4)))
    builder.Connect(zero_thrust.get_output_port(),
                    plant.get_thrust_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ResetIntegratorFromFlags(simulator, "runge_kutta3", 0.01)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.set_initial_state(plant_context, [0.0, 0.0, 0.3], [1.2, -0.8, 1.5])
    energies = [kinetic_energy(params, [1.2, -0.8, 1.5])]
    for t in np.linspace(0.1, 20.0, 200):
        simulator.AdvanceTo(t)
        nu = plant_context.get_continuous_state_vector().CopyToVector()[3:]
        energies.append(kinetic_energy(params, nu))
    energies = np.array(energies)
    assert np.all(np.diff(energies) <= 1e-12 * energies[0])
    assert energies[-1] < 0.5 * energies[0]  # and it really decays


def test_from_yaml_checks_each_value_type_naming_the_key():
    with pytest.raises(ValueError, match=r"key 'mass': expected a number, got '1_0'"):
        VehicleConfig.from_yaml('mass: "1_0"\n')
    with pytest.raises(ValueError, match=r"key 'thruster_matrix\[1\]\[2\]': expected a number"):
        VehicleConfig.from_yaml("thruster_matrix: [[1, -1, -1, 1], [1, 1, x, -1], "
                                "[0.3, -0.3, 0.3, -0.3]]\n")
    assert VehicleConfig.from_yaml("mass: '100.5'\n").mass == 100.5
    with pytest.raises(ValueError, match=r"key 'mass'\): the number .* has 401 characters"):
        VehicleConfig.from_yaml("mass: 1" + "0" * 400 + "\n")


# -- N vehicles in one plant ------------------------------------------------

def test_n_vehicle_plant_ports_and_single_plant_ports():
    single = OdinPlant()
    assert [single.get_input_port(i).get_name() for i in range(single.num_input_ports())] == \
        ["thrust", "current"]
    plant = OdinPlant(batch_size=3)
    sizes = {plant.get_input_port(i).get_name(): plant.get_input_port(i).size()
             for i in range(plant.num_input_ports())}
    assert sizes == {"thrust": 12, "current": 9, "active": 3}
    for name, size in [("state", 18), ("pose", 9), ("world_velocity", 9),
                       ("unknown_dynamics", 9)]:
        assert plant.GetOutputPort(name).size() == size
    assert plant.num_continuous_states() == 18
    assert OdinPlant(batch_size=1, active_input=True).GetInputPort("active").size() == 1
    with pytest.raises(ValueError, match="batch_size"):
        OdinPlant(batch_size=0)


def test_n_vehicle_plant_equals_n_single_plants_and_freezes_inactive_ones():
    generator = np.random.default_rng(4)
    N = 4
    states = generator.uniform(-1, 1, (N, 6)) * [5, 5, 3, 1, 1, 1]
    thrusts = generator.uniform(-80, 80, (N, 4))
    currents = np.hstack([generator.uniform(-0.7, 0.7, (N, 2)), np.zeros((N, 1))])
    plant = OdinPlant(ASYMMETRIC, batch_size=N)
    active = np.array([1.0, 0.0, 1.0, 1.0])
    context = fixed_input_context(plant, {"thrust": thrusts.ravel(), "current": currents.ravel(),
                                          "active": active}, state=states.ravel())
    derivatives = plant.EvalTimeDerivatives(context).CopyToVector().reshape(N, 6)
    outputs = {name: plant.GetOutputPort(name).Eval(context).reshape(N, -1)
               for name in ("pose", "world_velocity", "unknown_dynamics")}
    single = OdinPlant(ASYMMETRIC)
    for i in range(N):
        one = make_context(single, states[i], thrusts[i], currents[i])
        expected = single.EvalTimeDerivatives(one).CopyToVector()
        if active[i]:
            np.testing.assert_allclose(derivatives[i], expected, rtol=1e-12, atol=1e-14)
        else:
            np.testing.assert_array_equal(derivatives[i], np.zeros(6))
        for name, value in outputs.items():
            np.testing.assert_allclose(value[i], single.GetOutputPort(name).Eval(one),
                                       rtol=1e-12, atol=1e-14)


def test_n_vehicle_set_initial_state():
    plant = OdinPlant(batch_size=2)
    context = plant.CreateDefaultContext()
    plant.set_initial_state(context, [[1.0, 2.0, 0.5], [3.0, 4.0, -0.5]])
    np.testing.assert_array_equal(plant.get_state_output_port().Eval(context),
                                  [1, 2, 0.5, 0, 0, 0, 3, 4, -0.5, 0, 0, 0])
    with pytest.raises(ValueError, match="set_initial_state"):
        plant.set_initial_state(context, [1.0, 2.0])
