"""The EKF model's compiled kernels against the generic numpy prediction they replace, and the
plant's equations they compile."""

import json
import os
import shutil

import numpy as np

import auv_drake
from auv_drake.model import ekf_kernels, vehicle as vehicle_model
from auv_drake.model.ekf_model import NominalOdinModel, predict
from auv_drake.model.vehicle import VehicleConfig, hydrodynamic_force, relative_velocity
from auv_drake.model.vehicle_files import load_vehicle, shipped_vehicle_names
from conftest import python_output


class _Generic:
    """The model without its own ``predict``: ``ekf_model.predict``'s numpy steps run."""

    def __init__(self, model):
        self.derivatives, self.jacobian = model.derivatives, model.jacobian
        self.state_size = model.state_size


def _model():
    return NominalOdinModel(VehicleConfig(), estimate_current=True, estimate_disturbance=True,
                            current_reversion_rate=3.0, current_mean=(-0.35, -0.35),
                            estimate_thruster_loss=True)


def _case(rng, model, rows=None):
    n = model.state_size
    lead = () if rows is None else (rows,)
    x = rng.normal(size=lead + (n,)) * 0.5
    root = rng.normal(size=lead + (n, n)) * 0.1
    P = root @ np.swapaxes(root, -1, -2) + np.eye(n)
    thrust = rng.normal(size=lead + (model.num_thrusters,)) * 40.0
    Q = np.diag(rng.uniform(0.0, 0.1, n))
    return x, P, thrust, Q


def test_compiled_prediction_matches_the_numpy_steps():
    model, rng = _model(), np.random.default_rng(3)
    for _ in range(20):
        x, P, thrust, Q = _case(rng, model)
        compiled = predict(model, x, P, thrust, 0.01, Q)
        generic = predict(_Generic(model), x, P, thrust, 0.01, Q)
        for a, b in zip(compiled, generic):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_compiled_stack_prediction_is_each_row_s_and_holds_rows_with_no_time():
    model, rng = _model(), np.random.default_rng(4)
    x, P, thrust, Q = _case(rng, model, rows=5)
    dt = np.array([0.01, 0.0, 0.004, -1.0, 0.02])
    x_next, P_next = predict(model, x, P, thrust, dt, Q)
    for row in range(5):
        if dt[row] > 0:
            single = predict(model, x[row], P[row], thrust[row], dt[row], Q)
            np.testing.assert_array_equal(x_next[row], single[0])
            np.testing.assert_array_equal(P_next[row], single[1])
        else:
            np.testing.assert_array_equal(x_next[row], x[row])
            np.testing.assert_array_equal(P_next[row], P[row])


def test_compiled_projection_clips_the_losses_and_caps_their_variance():
    model = _model()
    n, loss = model.state_size, model.loss
    x = np.zeros(n)
    x[loss] = [-0.2, 0.5, 1.4, 0.9]
    P = np.eye(n) * 0.5
    P[loss.start + 1, loss.start + 1] = 4.0
    P[0, loss.start + 1] = P[loss.start + 1, 0] = 0.2
    x_new, P_new = model.project(x, P)
    np.testing.assert_array_equal(x_new[loss], [0.0, 0.5, 1.0, 0.9])
    assert P_new[loss.start + 1, loss.start + 1] == 1.0
    assert P_new[0, loss.start + 1] == 0.2 * 0.5
    assert x[loss.start] == -0.2 and P[loss.start + 1, loss.start + 1] == 4.0  # inputs kept


def test_compiled_correction_matches_the_numpy_update():
    from auv_drake.model.ekf_model import (HEADING_MEASUREMENT_MATRIX,
                                           POSITION_MEASUREMENT_MATRIX, update)
    model, rng = _model(), np.random.default_rng(5)
    n = model.state_size
    for indices, H6 in (([0, 1], POSITION_MEASUREMENT_MATRIX), ([2], HEADING_MEASUREMENT_MATRIX)):
        indices = np.array(indices, dtype=np.int64)
        H = np.hstack([H6, np.zeros((H6.shape[0], n - 6))])
        root = rng.normal(size=(len(H), len(H))) * 0.01
        R = root @ root.T + 1e-4 * np.eye(len(H))
        x, P, _, _ = _case(rng, model, rows=3)
        z = rng.normal(size=(3, len(H)))
        stacked = np.empty(x.shape), np.empty(P.shape)
        ekf_kernels.correct_rows(x, P, indices, z, R, *stacked)
        for row in range(3):
            expected = update(x[row], P[row], z[row], H, R)[:2]
            single = np.empty(n), np.empty((n, n))
            ekf_kernels.correct_into(x[row], P[row], indices, z[row], R, *single)
            for a, b, c in zip(single, expected, (stacked[0][row], stacked[1][row])):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
                np.testing.assert_array_equal(a, c)


def test_the_kernels_compile_the_plant_s_own_closed_forms():
    """The filter's f has no equation of its own: each compiled function is the vehicle's."""
    for compiled, function in ((ekf_kernels._kinematics, vehicle_model.kinematics),
                               (ekf_kernels._relative_velocity_terms,
                                vehicle_model.relative_velocity_terms),
                               (ekf_kernels._hydrodynamic_force,
                                vehicle_model.diagonal_hydrodynamic_force)):
        assert compiled.py_func is function


def test_the_filter_s_hydrodynamic_force_is_the_plant_s():
    """On random states with a current, for every diagonal shipped vehicle: the model's force
    (numpy, one vehicle and a stack) and the compiled f against the plant's hydrodynamic force
    at the plant's relative velocity."""
    rng = np.random.default_rng(11)
    vehicles = [load_vehicle(name) for name in shipped_vehicle_names()]
    vehicles = [vehicle for vehicle in vehicles if vehicle.is_diagonal()]
    assert {"odin", "bluerov2_heavy"} <= {vehicle.name for vehicle in vehicles}
    for vehicle in vehicles:
        model = NominalOdinModel(vehicle, estimate_current=True)
        states = rng.uniform(-1.0, 1.0, (30, 8)) * [5.0, 5.0, 3.0, 1.5, 1.5, 1.0, 0.8, 0.8]
        stacked = model.model_force(states)
        M = vehicle.mass_matrix()
        for i, state in enumerate(states):
            nu = state[3:6]
            current = np.array([state[6], state[7], 0.0])
            expected = hydrodynamic_force(vehicle, nu, relative_velocity(state[2], nu, current))
            np.testing.assert_allclose(model.model_force(state), expected, rtol=1e-12,
                                       atol=1e-12)
            np.testing.assert_allclose(stacked[i], expected, rtol=1e-12, atol=1e-12)
            no_thrust = np.zeros(model.num_thrusters)
            np.testing.assert_allclose(M @ model.derivatives(state, no_thrust)[3:6], expected,
                                       rtol=1e-12, atol=1e-11)


def test_a_run_without_the_filter_never_loads_the_compiler():
    """The paper's run (no EKF) builds and simulates without importing numba."""
    code = ("import sys\n"
            "from auv_drake.simulation.scenario import load_scenario\n"
            "from auv_drake.simulation.run import run_scenario\n"
            "scenario = load_scenario('paper')\n"
            "scenario.duration = 0.2\n"
            "assert run_scenario(scenario).status == 'ok'\n"
            "loaded = sorted(name for name in sys.modules if name.split('.')[0] == 'numba')\n"
            "assert not loaded, loaded[:5]\n"
            "print('ok')\n")
    assert python_output(code).strip().splitlines()[-1] == "ok"


def test_the_build_loads_every_kernel_an_update_and_the_outputs_call():
    """After the build (one vehicle and a stack, the augmented model), an update and every
    output compile no kernel for new argument types: the build loaded them (a fresh process)."""
    code = ("import numpy as np\n"
            "from auv_drake.blocks.ekf import ExtendedKalmanFilter, ExtendedKalmanFilterConfig\n"
            "from auv_drake.model import ekf_history, ekf_kernels\n"
            "kernels = ekf_kernels.KERNELS + ekf_history.KERNELS\n"
            "config = ExtendedKalmanFilterConfig(estimate_current=True,\n"
            "                                    estimate_disturbance=True,\n"
            "                                    estimate_thruster_loss=True)\n"
            "grown = []\n"
            "for N in (1, 3):\n"
            "    ekf = ExtendedKalmanFilter(params=config, batch_size=N)\n"
            "    loaded = [len(kernel.signatures) for kernel in kernels]\n"
            "    context = ekf.CreateDefaultContext()\n"
            "    for port in map(ekf.get_input_port, range(ekf.num_input_ports())):\n"
            "        port.FixValue(context, np.ones(port.size()))\n"
            "    context.SetDiscreteState(ekf.EvalUniquePeriodicDiscreteUpdate(context))\n"
            "    context.SetTime(0.003)\n"
            "    for port in map(ekf.get_output_port, range(ekf.num_output_ports())):\n"
            "        port.Eval(context)\n"
            "    grown += [f'{N}: {kernel.py_func.__name__}' for kernel, count in\n"
            "              zip(kernels, loaded) if len(kernel.signatures) > count]\n"
            "print(grown)\n")
    assert python_output(code).strip().splitlines()[-1] == "[]"


def test_an_edit_of_the_vehicle_s_closed_form_reaches_the_cached_kernels(tmp_path):
    """Numba's disk cache keys a kernel on its own file: the kernels inlining vehicle.py's force
    (the model's, and the filter update's, which inlines the model's prediction) must still
    follow an edit of vehicle.py, and the update's an edit of the model's kernels (a copy of
    the package, run three times). The compiled update is checked against the same update run
    as Python over the model's own prediction."""
    package = tmp_path / "auv_drake"
    shutil.copytree(os.path.dirname(auv_drake.__file__), package,
                    ignore=shutil.ignore_patterns("__pycache__"))
    probe = ("import json\n"
             "import numpy as np\n"
             "from auv_drake.blocks.ekf import ExtendedKalmanFilter, ExtendedKalmanFilterConfig\n"
             "from auv_drake.model.ekf_model import NominalOdinModel\n"
             "from auv_drake.model.vehicle import VehicleConfig\n"
             "model = NominalOdinModel(VehicleConfig())\n"
             "x = np.array([0.0, 0.0, 0.3, 0.5, -0.2, 0.1])\n"
             "f = model.derivatives(x, np.zeros(4))\n"
             "residual = (VehicleConfig().mass_matrix() @ f[3:6] - model.model_force(x))\n"
             "class Python:\n"
             "    state_size = 6\n"
             "    derivatives, jacobian, predict = (model.derivatives, model.jacobian,\n"
             "                                      model.predict)\n"
             "config = ExtendedKalmanFilterConfig(initial_estimate=x.tolist(),\n"
             "                                    initialize_from_first_measurement=False)\n"
             "estimates = []\n"
             "for ekf in (ExtendedKalmanFilter(params=config),\n"
             "            ExtendedKalmanFilter(params=config, model=Python())):\n"
             "    context = ekf.CreateDefaultContext()\n"
             "    for port in range(ekf.num_input_ports()):\n"
             "        size = ekf.get_input_port(port).size()\n"
             "        ekf.get_input_port(port).FixValue(context, np.full(size, 0.01))\n"
             "    for t in (0.0, 0.01):\n"
             "        context.SetTime(t)\n"
             "        context.SetDiscreteState(ekf.EvalUniquePeriodicDiscreteUpdate(context))\n"
             "    estimates.append(ekf.estimate(context)[0].tolist())\n"
             "print(json.dumps([residual.tolist()] + estimates))\n")

    def outputs():
        environment = dict(os.environ, PYTHONPATH=str(tmp_path))
        output = python_output(probe, cwd=tmp_path, env=environment)
        residual, compiled, python = json.loads(output.strip().splitlines()[-1])
        assert compiled == python  # the update's kernel is the model's, bit for bit
        return np.array(residual), np.array(compiled)

    residual, before = outputs()  # compiled and cached
    np.testing.assert_allclose(residual, 0.0, atol=1e-12)
    source = package / "model" / "vehicle.py"
    text = source.read_text(encoding="utf-8")
    old = "return (m * v * r + Ya * v_r * r_r"
    assert text.count(old) == 1
    source.write_text(text.replace(old, "return (2.0 * m * v * r + Ya * v_r * r_r"),
                      encoding="utf-8")
    residual, after = outputs()
    np.testing.assert_allclose(residual, 0.0, atol=1e-12)  # the kernels follow the edit
    assert not np.array_equal(after, before)  # and the update's with them
    # The update's kernel inlines the model's prediction: it follows an edit of that too.
    source = package / "model" / "ekf_kernels.py"
    text = source.read_text(encoding="utf-8")
    old = "sixth = dt / 6.0"
    assert text.count(old) == 1
    source.write_text(text.replace(old, "sixth = dt / 5.0"), encoding="utf-8")
    _, edited = outputs()
    assert not np.array_equal(edited, after)


def test_the_compiled_output_estimates_are_the_extrapolated_state_s():
    # One vehicle's pose and world velocity estimates are one compiled call each; they are,
    # bit for bit, the numpy extrapolation x_N + dt f(x_N, thrust) and its kinematics.
    from auv_drake.blocks.ekf import ExtendedKalmanFilter, ExtendedKalmanFilterConfig
    from auv_drake.model.ekf_model import world_velocity
    config = ExtendedKalmanFilterConfig(estimate_current=True, estimate_disturbance=True,
                                        estimate_thruster_loss=True)
    ekf = ExtendedKalmanFilter(params=config)
    assert ekf._world_velocity_estimate_of is not None and ekf._pose_estimate_of is not None
    rng = np.random.default_rng(4)
    context = ekf.CreateDefaultContext()
    for name in ("position_measurement", "position_time", "position_count",
                 "heading_measurement", "heading_time", "heading_count"):
        ekf.GetInputPort(name).FixValue(context, np.zeros(ekf.GetInputPort(name).size()))
    for updated in (False, True):
        context.SetTime(0.0)
        values = ekf.EvalUniquePeriodicDiscreteUpdate(context) if updated else None
        if values is not None:
            context.SetDiscreteState(values)
        for _ in range(5):
            x, P = ekf.estimate(context)
            x = x + rng.normal(size=x.shape) * 0.3
            context.SetDiscreteState(ekf._ESTIMATE, np.concatenate([x, P.reshape(-1)]))
            thrust = rng.normal(size=4) * 40.0
            ekf.GetInputPort("thrust_command").FixValue(context, thrust)
            context.SetTime(0.004 if updated else 0.0)
            extrapolated = ekf.extrapolated_state(context)
            if updated:
                assert not np.array_equal(extrapolated, x)  # dt > 0: moved by the model
            np.testing.assert_array_equal(
                ekf.GetOutputPort("world_velocity_estimate").Eval(context),
                world_velocity(extrapolated))
            np.testing.assert_array_equal(ekf.GetOutputPort("pose_estimate").Eval(context),
                                          extrapolated[:3])
