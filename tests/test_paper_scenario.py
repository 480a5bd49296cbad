"""The paper's scenario end to end: the acceptance bar, determinism, another seed.

A diverging run (its message, exit status and kept results) is tested in test_cli.py on a
scenario that diverges within a second.

The bar (issue 4): with the Eq. 41 fault, mean |etaR - eta| at or below the paper's
[0.0042 m, 0.0031 m, 0.0012 rad]; velocity-estimate relative RMS after 3 s at most 0.10 on x, y.
"""

import json
import os

import numpy as np
import pytest

from auv_drake.simulation.metrics import (
    PAPER_MEAN_ABS_ERROR,
    TIMING_METRICS,
    VELOCITY_RELATIVE_RMS_BAR,
    meets_acceptance_bar,
)
from auv_drake.simulation.scenario import load_scenario
from auv_drake.reporting.run_folder import write_run
from auv_drake.simulation.run import run_scenario

pytestmark = pytest.mark.slow


def _assert_meets_bar(metrics):
    assert metrics["status"] == "ok", metrics["message"]
    mean_abs_error = np.array(metrics["mean_abs_error"])
    assert np.all(mean_abs_error <= PAPER_MEAN_ABS_ERROR), mean_abs_error
    velocity = np.array(metrics["velocity_rms_error_relative_after_3s"])
    assert np.all(velocity[:2] <= VELOCITY_RELATIVE_RMS_BAR), velocity
    assert np.isfinite(velocity[2])
    assert meets_acceptance_bar(metrics)


@pytest.fixture(scope="module")
def paper_run():
    return run_scenario(load_scenario("paper"))


def test_paper_scenario_meets_the_acceptance_bar(paper_run):
    _assert_meets_bar(paper_run.metrics)
    # The run covers the whole horizon at the logging period, and the fault really acted.
    assert paper_run.log["t"][-1] == pytest.approx(60.0, abs=0.011)
    loss = paper_run.log["effectiveness_loss"]
    assert loss[-1, 0] == pytest.approx(0.5 * (1 - np.exp(-(paper_run.log["t"][-1] - 20) / 4)),
                                        rel=1e-6)
    assert np.all(loss[:, 1:] == 0)
    # The start-up saturates the thrusters (the reason for hedging), and later it mostly does not.
    assert 0.02 < paper_run.metrics["saturation_fraction"] < 0.5
    # The paper's case is a healthy run by the default bounds (simulation.health).
    assert (paper_run.metrics["health"], paper_run.metrics["health_reasons"]) == ("ok", [])


def test_paper_run_writes_every_artifact(paper_run, tmp_path):
    paths = write_run(paper_run, str(tmp_path), playback=False)
    for name in ("fig2_path.png", "fig3_thrust.png", "fig4_errors.png", "fig5_velocity.png",
                 "metrics.json", "log.npz", "scenario.yaml"):
        assert os.path.getsize(tmp_path / name) > 0, name
    assert os.path.basename(paths["diagram"]) in ("diagram.svg", "diagram.dot")
    assert "name=controller" in paper_run.graphviz
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for key in ("mean_abs_error", "std_error", "max_abs_error", "mean_abs_error_desired",
                "velocity_rms_error_relative_after_3s", "saturation_fraction", "seed",
                "sim_wall_time_s", "real_time_factor", "integrator", "health",
                "health_reasons"):
        assert key in metrics, key
    assert set(metrics["integrator"]) >= {"scheme", "accuracy", "steps_taken",
                                          "derivative_evaluations"}
    with np.load(paths["log"]) as log:
        np.testing.assert_array_equal(log["state"], paper_run.log["state"])
    # The written scenario reproduces itself.
    assert load_scenario(paths["scenario"]).to_yaml() == paper_run.scenario.to_yaml()


def test_same_seed_gives_identical_results_bit_for_bit():
    def short_paper():
        scenario = load_scenario("paper")
        scenario.duration = 8.0
        return scenario

    first = run_scenario(short_paper())
    second = run_scenario(short_paper())
    for name in first.log:
        np.testing.assert_array_equal(first.log[name], second.log[name], err_msg=name)
    strip = lambda m: {k: v for k, v in m.items() if k not in TIMING_METRICS}  # noqa: E731
    assert strip(first.metrics) == strip(second.metrics)


def test_another_seed_changes_the_current_and_still_meets_the_bar(paper_run):
    scenario = load_scenario("paper")
    scenario.seed = 1
    other = run_scenario(scenario)
    assert not np.array_equal(other.log["current"], paper_run.log["current"])
    _assert_meets_bar(other.metrics)


def test_playback_from_the_saved_run_equals_the_one_written_during_it(paper_run, tmp_path):
    from auv_drake.cli import main

    paths = write_run(paper_run, str(tmp_path), figures=False, playback=True)
    during = (tmp_path / "playback.html").read_text()
    assert paths["playback"].endswith("playback.html") and len(during) > 100_000
    replayed = tmp_path / "replayed.html"
    assert main(["playback", str(tmp_path), "--out", str(replayed)]) == 0
    # The HTML holds no timestamps (tests/test_visualization.py masks ids for the same check).
    assert replayed.read_text() == during


def test_max_step_slack_removes_sub_ulp_steps_without_changing_the_run(monkeypatch):
    # With max_step_size equal to the controller period, a full step from one sample ends one
    # ulp short of the next and the integrator used to add a ~1e-16 s step (simulation.py).
    from auv_drake.simulation import run as simulation

    scenario = load_scenario("paper")
    scenario.duration = 4.0
    with_slack = simulation.run_scenario(scenario).metrics
    monkeypatch.setattr(simulation, "MAX_STEP_SLACK", 0.0)
    without_slack = simulation.run_scenario(scenario).metrics
    steps = with_slack["integrator"]["steps_taken"]
    assert steps < 0.9 * without_slack["integrator"]["steps_taken"]
    # At most one step per controller sample plus the current's samples (0.1 s) and the
    # error-controlled start-up.
    assert steps <= 1.3 * scenario.duration / scenario.controller.period
    for name in ("mean_abs_error", "velocity_rms_error_relative_after_3s"):
        np.testing.assert_allclose(with_slack[name], without_slack[name], rtol=1e-6)


def test_paper_command_is_smooth_effort_and_fig3_draws_raw_lines(paper_run):
    from matplotlib.pyplot import close as matplotlib_close

    from auv_drake.viewer.plots import figure_thrust, is_chattering

    metrics, log = paper_run.metrics, paper_run.log
    # Effort: each thruster's command varies by at most its 200 N range a second (measured
    # 30-100 N/s against a 200 N range), and the at-limit fractions are the saturation ones.
    variation = np.array(metrics["thrust_total_variation_per_s"])
    assert np.all(variation > 0) and np.all(variation < 200.0), variation
    assert metrics["thrust_at_limit_fraction"] == metrics["saturation_fraction_per_thruster"]
    assert np.all(np.array(metrics["thrust_rms"]) < np.asarray(log["thrust_limits"]))
    assert metrics["thrust_energy_proxy"] > 0
    # Fig. 3 of the paper's run: raw lines, no envelope band.
    limits = np.asarray(log["thrust_limits"])
    assert not any(is_chattering(log["t"], log["thrust_command"][:, i], limits[i])
                   for i in range(4))
    figure = figure_thrust(log)
    assert all(len(ax.collections) == 0 for ax in figure.axes)
    matplotlib_close(figure)
