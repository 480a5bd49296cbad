"""The ``auv-drake`` command: each sub-command's contract and its exit status."""

import json
import os

import numpy as np
import pytest

from auv_drake.cli import EXIT_BAD_INPUT, EXIT_DIVERGED, main


def test_scenarios_lists_the_builtins(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "paper " in out and "paper-no-fault" in out


def test_linearize_json_has_a_b_and_rank_for_each_point(capsys):
    assert main(["linearize", "--json"]) == 0
    results = json.loads(capsys.readouterr().out)
    assert set(results) == {"at_rest", "surge_0.5", "station_keeping_mean_current"}
    for result in results.values():
        assert np.array(result["A"]).shape == (6, 6)
        assert np.array(result["B"]).shape == (6, 4)
        assert result["controllability_rank"] == 6


def test_open_loop_writes_its_log(tmp_path, capsys):
    out = tmp_path / "open_loop"
    assert main(["open-loop", "--out", str(out), "--duration", "3", "--fault"]) == 0
    with np.load(out / "open_loop_log.npz") as log:
        assert log["state"].shape[1] == 6 and len(log["t"]) > 100
    summary = json.loads((out / "open_loop_summary.json").read_text())
    assert summary["integrator"]["steps_taken"] > 0


def _short_scenario(tmp_path, extra=""):
    path = tmp_path / "short.yaml"
    path.write_text("name: short\nduration: 2.0\n" + extra)
    return str(path)


@pytest.mark.slow
def test_run_a_yaml_scenario_writes_results_and_plot_redraws_them(tmp_path):
    out = tmp_path / "run"
    assert main(["run", _short_scenario(tmp_path), "--out", str(out), "--quiet",
                 "--no-playback"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["scenario"] == "short"
    for name in ("fig2_path.png", "fig3_thrust.png", "fig4_errors.png", "fig5_velocity.png"):
        os.remove(out / name)
    assert main(["plot", str(out)]) == 0
    assert (out / "fig4_errors.png").stat().st_size > 0


def test_run_with_a_bad_file_exits_2_naming_the_problem(tmp_path, capsys):
    assert main(["run", _short_scenario(tmp_path, "controller: {k: -1.0}\n")]) == EXIT_BAD_INPUT
    assert "k must be > 0" in capsys.readouterr().err


@pytest.mark.slow
def test_run_that_diverges_exits_3_and_keeps_results(tmp_path, capsys):
    out = tmp_path / "diverged"
    path = tmp_path / "diverge.yaml"
    # Hedging gain 1 makes the sampled hedge loop oscillate (docs/tuning.md): diverges within 1 s.
    path.write_text("name: diverge\nduration: 3.0\nreference: {hedging_gain: [1.0, 1.0, 1.0]}\n")
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-playback"]) \
        == EXIT_DIVERGED
    error = capsys.readouterr().err
    assert "diverged at t = " in error
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "diverged" and metrics["message"] in error
    # The message names what blew up; the run stopped early and kept its log up to there.
    assert any(name in metrics["message"] for name in ("plant.state",
                                                       "controller.generalized_force",
                                                       "integrator"))
    assert metrics["simulated_time_s"] < 3.0
    with np.load(out / "log.npz") as log:
        assert len(log["t"]) == metrics["samples"] > 10
        assert log["t"][-1] <= metrics["simulated_time_s"]


def test_plot_of_a_missing_run_folder_exits_2(tmp_path, capsys):
    assert main(["plot", str(tmp_path / "nowhere")]) == EXIT_BAD_INPUT
    assert "no run log" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["run"], ["no-such-command"]])
def test_usage_errors_exit_nonzero(argv):
    with pytest.raises(SystemExit) as error:
        main(argv)
    assert error.value.code != 0


@pytest.mark.parametrize("command, default", [
    ("linearize", "default: odin"), ("observer-design", "default: odin"),
    ("open-loop", "default: odin"), ("run", "default: the scenario's (its vehicle: key, else"),
    ("sweep", "default: the scenario's (its vehicle: key, else")])
def test_vehicle_help_names_the_default_each_command_has(command, default, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    vehicle = text[text.index("--vehicle NAME|FILE the vehicle"):]
    assert vehicle[:200].find(default) > 0
    if command == "linearize":
        assert "ODIN plant" not in text and "Linearise the vehicle's plant" in text


def test_a_slow_build_is_explained_while_it_runs(tmp_path, capsys, monkeypatch):
    """A first run after an install compiles the kernels during the build: past
    BUILD_NOTICE_AFTER_S the command says so (before the build ends); a quick build says
    nothing."""
    import time

    import auv_drake.cli as cli
    from auv_drake.simulation import run as run_module
    original = run_module.build_run
    said_before_built = []

    def slow_build(*args, **kwargs):
        time.sleep(1.0)
        said_before_built.append("still building" in capsys.readouterr().err)
        return original(*args, **kwargs)
    scenario = _short_scenario(tmp_path)
    arguments = ["run", scenario, "--quiet", "--no-playback", "--duration", "0.1"]
    assert main(arguments + ["--out", str(tmp_path / "quick")]) == 0
    assert "still building" not in capsys.readouterr().err
    monkeypatch.setattr(cli, "BUILD_NOTICE_AFTER_S", 0.05)
    monkeypatch.setattr(run_module, "build_run", slow_build)
    assert main(arguments + ["--out", str(tmp_path / "slow")]) == 0
    assert said_before_built == [True]
