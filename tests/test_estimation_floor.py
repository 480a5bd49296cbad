"""The position-estimation floor (auv_drake/model/estimation_floor.py): its filtered covariance
against scipy's discrete Riccati solution, its symmetry and monotonicity, and its refusals."""

import math
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg

from auv_drake.model.estimation_floor import (
    _model, position_estimation_floor, scenario_estimation_floor)
from auv_drake.simulation.scenario import load_scenario

ACOUSTIC = dict(sample_period=0.1, latency=0.1, noise_std=0.02, mu=3.0, noise_period=0.1,
                noise_variance=1.0, direction=math.pi / 4, mass=181.8, linear_drag=7.0,
                quadratic_drag=72.5, relative_speed=0.5)


def test_filtered_covariance_matches_the_discrete_riccati_solution():
    # Fix period = noise period: the model is an ordinary discrete system z+ = F z + e_w w with
    # F = E expm(A h) (E: w's row zeroed by the redraw), whose steady prior covariance solves the
    # filter DARE; the posterior at a fix follows from it.
    floor = position_estimation_floor(**ACOUSTIC)
    h = ACOUSTIC["sample_period"]
    F = scipy.linalg.expm(_model(79.5, 181.8, 3.0, math.pi / 4) * h)
    F[5, :] = 0.0
    Q = np.zeros((6, 6))
    Q[5, 5] = 1.0
    H = np.zeros((2, 6))
    H[0, 0] = H[1, 1] = 1.0
    R = 0.02 ** 2 * np.eye(2)
    prior = scipy.linalg.solve_discrete_are(F.T, H.T, Q + 1e-14 * np.eye(6), R)
    posterior = prior - prior @ H.T @ np.linalg.solve(H @ prior @ H.T + R, H @ prior)
    np.testing.assert_allclose(floor.filtered_rms_error, np.sqrt(np.diag(posterior)[:2]),
                               rtol=2e-3)  # the slow mode across the current, see horizon
    assert floor.drag == pytest.approx(7.0 + 2 * 72.5 * 0.5)


def test_floor_is_symmetric_at_45_degrees_and_grows_with_latency_noise_and_slower_fixes():
    base = position_estimation_floor(**ACOUSTIC)
    assert base.mean_abs_error[0] == pytest.approx(base.mean_abs_error[1], rel=1e-9)
    # Mean abs of a Gaussian is sqrt(2/pi) of its RMS; averaged over time it is at most that.
    assert np.all(base.mean_abs_error <= math.sqrt(2 / math.pi) * base.rms_error * (1 + 1e-12))
    for change in ({"latency": 0.3}, {"noise_std": 0.05}, {"sample_period": 0.2},
                   {"noise_variance": 4.0}):
        worse = position_estimation_floor(**{**ACOUSTIC, **change})
        assert np.all(worse.mean_abs_error > base.mean_abs_error), change
    # No coupling to the current (no drag): no process noise reaches the position, the fixes'
    # noise averages away as the filter runs, so the floor falls with the horizon.
    uncoupled = dict(ACOUSTIC, linear_drag=0.0, quadratic_drag=0.0)
    short = position_estimation_floor(**uncoupled, horizon=60.0)
    long = position_estimation_floor(**uncoupled, horizon=240.0)
    assert np.all(long.mean_abs_error < 0.6 * short.mean_abs_error)
    assert np.all(short.mean_abs_error < 0.25 * base.mean_abs_error)


def test_scenario_floor_reads_the_preset_and_refuses_what_it_cannot_model():
    acoustic = load_scenario("diagrams/scenarios/acoustic_10hz.yaml")
    floor = scenario_estimation_floor(acoustic, 0.5)
    direct = position_estimation_floor(**ACOUSTIC)
    np.testing.assert_allclose(floor.mean_abs_error, direct.mean_abs_error, rtol=1e-12)
    with pytest.raises(ValueError, match="pose_sensors.position is not enabled"):
        scenario_estimation_floor(load_scenario("paper"), 0.5)
    with pytest.raises(ValueError, match="unknown floor argument"):
        scenario_estimation_floor(acoustic, 0.5, rate=3)
    acoustic.pose_sensors.position.noise_std = [0.02, 0.5]
    with pytest.raises(ValueError, match="differs between x and y"):
        scenario_estimation_floor(acoustic, 0.5)
    for bad, match in (({"sample_period": 0.0}, "sample_period must be > 0"),
                       ({"noise_std": 0.0}, "noise_std must be > 0"),
                       ({"latency": -0.1}, "latency must be >= 0"),
                       ({"relative_speed": float("nan")}, "relative_speed must be a finite"),
                       ({"horizon": 1.0}, "horizon must be >= "),
                       ({"noise_std": 1e-15}, "noise_std must be >= 1e-06"),
                       ({"sample_period": 1e-4}, "filter steps, more than 200,000"),
                       ({"noise_period": 1e-5}, "filter steps, more than 200,000"),
                       ({"samples_per_period": True}, "samples_per_period must be an integer")):
        with pytest.raises(ValueError, match=match):
            position_estimation_floor(**{**ACOUSTIC, **bad})


def test_script_prints_the_floor_and_names_a_bad_scenario():
    done = subprocess.run([sys.executable, "diagrams/estimation_floor.py",
                           "--relative-speeds", "0.5"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "acoustic_10hz" in done.stdout and "7.41" in done.stdout
    done = subprocess.run([sys.executable, "diagrams/estimation_floor.py", "paper"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    assert "not enabled" in done.stderr and done.stdout == ""
    for arguments, message in ((["--rates", "0"], "argument --rates: every value must be finite"),
                               (["--rates", "1,,2"], "a comma-separated list of numbers"),
                               (["--relative-speeds", "-1"], "argument --relative-speeds")):
        done = subprocess.run([sys.executable, "diagrams/estimation_floor.py", *arguments],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 2 and message in done.stderr, (arguments, done.stderr)
        assert done.stdout == ""
    # A grid error is found before the first table is printed.
    done = subprocess.run([sys.executable, "diagrams/estimation_floor.py", "--rates", "10000"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1 and "more than 200,000" in done.stderr and done.stdout == ""
