"""Bad input to the scenario loader and the non-campaign sub-commands fails cleanly (issue 15):
exit 2 with a message naming the file, key or option and the reason, a bounded excerpt of any
value, no traceback, no hang. Every case here fails before any simulation."""

import os
import re
import threading
import time

import numpy as np
import pytest

from auv_drake.cli import EXIT_BAD_INPUT, main
from auv_drake.model.validation import EXCERPT_CHARACTERS, check_number, excerpt
from auv_drake.model.yaml_check import MAX_YAML_NODES, check_yaml_text
from auv_drake.simulation.logs import FIGURE_LOG_KEYS, load_log
from auv_drake.simulation.scenario import load_scenario, paper_no_fault_scenario


def _alias_bomb(levels=9):
    """Nine levels of nine-fold aliases under private (dropped) keys: 9**9 values expanded."""
    lines = ["_a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for level in range(1, levels):
        lines.append(f"_a{level}: &a{level} [" + ", ".join([f"*a{level - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


def _inline_bomb():
    parts = ["&b0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for level in range(1, 9):
        parts.append(f"&b{level} [" + ", ".join([f"*b{level - 1}"] * 9) + "]")
    return "[" + ", ".join(parts) + "]"


#: Both pose-sensor channels on (what a sampled estimator needs).
_SAMPLED = ("pose_sensors: {position: {enabled: true, sample_period: 0.05}, "
            "heading: {enabled: true, sample_period: 0.02}}\n")

#: (case, file text, fragments the message must hold). The loader must refuse each one.
BAD_SCENARIO_TEXTS = [
    ("alias bomb under description", _alias_bomb() + "description: *a8\n",
     ["line", f"more than {MAX_YAML_NODES} values", "alias"]),
    ("alias bomb under initial_pose", f"initial_pose: {_inline_bomb()}\n",
     ["initial_pose", f"more than {MAX_YAML_NODES} values"]),
    ("recursive alias", "description: &r [*r]\n", ["description", "recursive alias"]),
    ("syntax error", "name: x\nduration: [1, 2\n", ["line 3", "not valid YAML", "expected ','"]),
    ("bad indentation", "controller:\n  k: 1\n k: 2\n", ["line 3", "not valid YAML"]),
    ("a 400-digit integer", "duration: 1" + "0" * 400 + "\n",
     ["line 1", "'duration'", "401 characters", "exponent"]),
    ("a 4400-digit integer", "controller:\n  k: " + "1" * 4400 + "\n",
     ["line 2", "'controller.k'", "4400 characters"]),
    ("python tag", "name: !!python/object/apply:os.system ['echo pwned']\n",
     ["line 1", "'name'", "!!python/object/apply:os.system", "not allowed"]),
    ("variant tag", "controller: !Foo {k: 1}\n", ["'controller'", "'!Foo'", "not allowed"]),
    ("integer top-level key", "1: 2\n", ["line 1", "key '1'", "not a name"]),
    ("YAML 1.1 grouped digits", "duration: 1_0\n",
     ["line 1", "'duration'", "'1_0'", "digits grouped with '_'", "write 10"]),
    ("YAML 1.1 base 60", "duration: 1:30\n", ["'duration'", "base-60", "write 90"]),
    ("YAML 1.1 binary", "seed: 0b11\n", ["'seed'", "'0b11'", "write 3"]),
    ("YAML 1.1 octal", "seed: 017\n", ["'seed'", "leading zero", "write 15"]),
    ("YAML 1.1 number in a list", "initial_pose: [0, 1_000.5, 0]\n",
     ["'initial_pose[1]'", "write 1000.5"]),
    ("list as a key", "? [a, b]\n: 1\n", ["line 1", "not a name"]),
    ("repeated key", "name: a\nduration: 5\nname: b\n",
     ["line 3", "'name' is repeated", "first at line 1"]),
    ("repeated nested key", "controller:\n  k: 10\n  period: 0.01\n  k: 20\n",
     ["line 4", "'controller.k' is repeated", "first at line 2"]),
    ("absolute name", "name: /tmp/elsewhere\n", ["scenario.name", "plain label", "'/tmp/elsewhere'"]),
    ("name going up", "name: ../../x\n", ["scenario.name", "'../../x'"]),
    ("name with a separator", "name: a/b\n", ["scenario.name", "'a/b'"]),
    ("name with a space", "name: my run\n", ["scenario.name"]),
    ("name .. alone", "name: ..\n", ["scenario.name"]),
    ("natural frequency 1e308", "reference: {natural_frequency: 1e308}\n",
     ["reference.natural_frequency", "<= 1000", "1e+308"]),
    ("num_hidden 1e8", "controller: {num_hidden: 100000000}\n",
     ["controller.num_hidden", "1..1000"]),
    ("controller period 1e-300", "controller: {period: 1.0e-300}\n",
     ["controller.period", ">= 0.0001"]),
    ("log_period 1e-300", "log_period: 1.0e-300\n", ["scenario.log_period", ">= 0.0001"]),
    ("too many log samples", "duration: 100000\nlog_period: 0.0001\n",
     ["log_period", "samples", "more than"]),
    ("observer rho 1e9", "observer: {rho: [1.0e9, 1.0e9, 1.0e9]}\n",
     ["observer.rho[0]", "<= 10000"]),
    ("controller k 1e308", "controller: {k: 1e308}\n", ["controller.k", "<= 1e+06"]),
    ("duration 1e9", "duration: 1.0e9\n", ["scenario.duration"]),
    ("seed 2**64", "seed: 18446744073709551616\n", ["scenario.seed", "0..4294967295"]),
    ("simulator accuracy 0", "simulator: {accuracy: 0.0}\n", ["simulator.accuracy"]),
    ("simulator max_step 1e-300", "simulator: {max_step_size: 1.0e-300}\n",
     ["simulator.max_step_size"]),
    ("pid gain 1e308", "baselines: {pid: {kp: [1e308, 1, 1]}}\n",
     ["scenario.baselines.pid.kp[0]", "<= 1e+06"]),
    ("sensor period 1e-300", "pose_sensors: {position: {sample_period: 1.0e-300}}\n",
     ["pose_sensors.position.sample_period", ">= 0.0001"]),
    ("path frequency 1e308", "path: {figure_eight: {x_frequency: 1e308}}\n",
     ["x_frequency", "1000"]),
    ("current speed 1e308", "current: {kind: constant, constant_velocity: [1e308, 0, 0]}\n",
     ["current"]),
    ("vehicle mass 1e308", "vehicle: {mass: 1e308}\n", ["vehicle.mass"]),
    ("sensor noise 1e308", "pose_sensors: {heading: {enabled: true, noise_std: [1.0e308]}}\n",
     ["pose_sensors.heading.noise_std[0]", "<= 10000", "1e+308"]),
    ("sensor bias -1e308", "pose_sensors: {position: {enabled: true, bias: [0, -1.0e308]}}\n",
     ["pose_sensors.position.bias[1]", ">= -10000"]),
    ("sensor outlier 1e9", "pose_sensors: {position: {enabled: true, outlier_std: [1.0e9, 0]}}\n",
     ["pose_sensors.position.outlier_std[0]", "<= 10000"]),
    ("sensor latency beyond the run",
     "duration: 1.0\npose_sensors: {position: {enabled: true, latency: 4.9}}\n",
     ["pose_sensors.position.latency (4.9 s)", "below scenario.duration (1 s)",
      "none would arrive"]),
    ("sensor latency equal to the run",
     "duration: 0.5\npose_sensors: {heading: {enabled: true, latency: 0.5}}\n",
     ["pose_sensors.heading.latency (0.5 s)", "scenario.duration (0.5 s)"]),
    ("multirate negative gain", _SAMPLED + "observer_kind: multirate_sliding_mode\n"
     "multirate_observer: {position_gain: [-0.5, -0.5]}\n",
     ["multirate_observer.position_gain [-0.5, -0.5]", "unstable",
      "pose_sensors.position.sample_period (0.05 s)", "spectral radius is 1.569"]),
    ("multirate gain too large", _SAMPLED + "observer_kind: multirate_sliding_mode\n"
     "multirate_observer: {position_gain: [5, 500]}\n",
     ["multirate_observer.position_gain", "spectral radius is 28.14",
      "observer-design --sample-period 0.05"]),
    ("multirate zero velocity gain", _SAMPLED + "observer_kind: multirate_sliding_mode\n"
     "multirate_observer: {heading_gain: [0.5, 0.0]}\n",
     ["multirate_observer.heading_gain [0.5, 0.0]", "spectral radius is 1"]),
    ("multirate default heading gain at 1 s",
     "pose_sensors: {position: {enabled: true, sample_period: 0.1}, "
     "heading: {enabled: true, sample_period: 1.0}}\nobserver_kind: multirate_sliding_mode\n",
     ["multirate_observer.heading_gain", "heading.sample_period (1 s)", "spectral radius is 1.674"]),
    ("thruster time constant 5e-324",
     "thruster_dynamics: {enabled: true, time_constant: [5.0e-324, 0.1, 0.1, 0.1]}\n",
     ["thruster_dynamics.time_constant[0]", ">= 0.0001"]),
    ("negative command filter time constant",
     "controller: {command_filter_time_constant: [0.05, -0.01, 0.0]}\n",
     ["controller.command_filter_time_constant[1]", "must be >= 0"]),
    ("hedge feed-forward not a bool", "reference: {hedge_feedforward: 2}\n",
     ["hedge_feedforward"]),
    ("controller period beyond the run", "duration: 1.0\ncontroller: {period: 100.0}\n",
     ["scenario.controller.period (100 s)", "below scenario.duration (1 s)", "only at t = 0"]),
    ("baseline period beyond the run",
     "duration: 1.0\ncontroller_kind: lqr\nbaselines: {lqr: {period: 5.0}}\n",
     ["scenario.baselines.lqr.period (5 s)", "scenario.duration (1 s)"]),
    ("ekf period beyond the run", "duration: 1.0\n" + _SAMPLED + "observer_kind: ekf\n"
     "ekf: {prediction_period: 1000, history_length: 1000}\n",
     ["scenario.ekf.prediction_period (1000 s)", "scenario.duration (1 s)"]),
    ("multirate period beyond the run", "duration: 1.0\n" + _SAMPLED +
     "observer_kind: multirate_sliding_mode\n"
     "multirate_observer: {prediction_period: 2.0, history_length: 3.0}\n",
     ["scenario.multirate_observer.prediction_period (2 s)"]),
    ("estimator period beyond the run", "duration: 1.0\neffectiveness_estimator: "
     "{enabled: true, period: 2.0}\n",
     ["scenario.effectiveness_estimator.period (2 s)"]),
    ("estimator start beyond the run", "duration: 2.0\neffectiveness_estimator: "
     "{enabled: true, start_time: 100, detection_start_time: 100}\n",
     ["scenario.effectiveness_estimator.start_time (100 s)", "below scenario.duration (2 s)",
      "never start"]),
    ("sensor period beyond the run",
     "duration: 1.0\npose_sensors: {position: {enabled: true, sample_period: 100.0}}\n",
     ["scenario.pose_sensors.position.sample_period (100 s)"]),
    ("velocity sensor field named by its key",
     "controller_kind: pid\nvelocity_sensor: {noise_std: [-1, 0, 0]}\n",
     ["scenario.velocity_sensor.noise_std[0] must be >= 0"]),
    ("baseline gain named by its key", "baselines: {pid: {kp: [-1, 1, 1]}}\n",
     ["scenario.baselines.pid.kp[0] must be >= 0"]),
    ("nested config named by its key", "ekf: {prediction_period: 0}\n",
     ["scenario.ekf.prediction_period must be > 0"]),
    ("name a number", "name: 123\n", ["key 'name': expected a string, got 123"]),
    ("integration scheme a number", "simulator: {integration_scheme: 3}\n",
     ["key 'simulator.integration_scheme': expected a string, got 3"]),
    ("number text with '_'", 'duration: "1_0"\n', ["key 'duration': expected a number, got '1_0'"]),
    ("number text with spaces", "duration: ' 10 '\n", ["key 'duration': expected a number"]),
    ("number text in a list", 'controller: {Lambda: ["5_0", 5, 5]}\n',
     ["key 'controller.Lambda[0]': expected a number, got '5_0'"]),
    ("initial position beyond the divergence bound", "initial_pose: [2000, 0, 0]\n",
     ["scenario.initial_pose [2000.0, 0.0, 0.0] is 2000 m from the origin", "within 1000 m",
      "declared diverged (DivergenceLimits.max_position)"]),
    ("initial position beyond the bound diagonally", "initial_pose: [800, -800, 0]\n",
     ["is 1131.37 m from the origin"]),
    ("stuck value 1e308", "faults: [{thruster: 2, kind: stuck, stuck_value: 1.0e308}]\n",
     ["scenario.faults[0].stuck_value must be in [-1000000.0, 1000000.0]",
      "declared diverged", "1e+308"]),
    ("stuck value -inf", "faults: [{thruster: 2, kind: stuck, stuck_value: -.inf}]\n",
     ["scenario.faults[0].stuck_value must be a finite number"]),
    ("huge value excerpted", "description: [" + ", ".join(["x" * 50] * 2000) + "]\n",
     ["'description'", "expected a string", "..."]),
]


@pytest.mark.parametrize("case,text,fragments", BAD_SCENARIO_TEXTS,
                         ids=[case for case, _, _ in BAD_SCENARIO_TEXTS])
def test_a_bad_scenario_file_is_refused_naming_the_file_and_the_reason(
        tmp_path, case, text, fragments):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    start = time.perf_counter()
    with pytest.raises(ValueError) as error:
        load_scenario(str(path))
    elapsed = time.perf_counter() - start
    message = str(error.value)
    assert message.startswith(f"{path}"), message
    for fragment in fragments:
        assert fragment in message, message
    # Bounded: refused before expanding anything, and the message holds an excerpt at most.
    assert elapsed < 5.0, elapsed
    assert len(message) < len(str(path)) + 600, len(message)


def test_the_cli_exits_2_with_one_line_and_no_traceback_for_an_alias_bomb(tmp_path, capsys):
    path = tmp_path / "bomb.yaml"
    path.write_text(_alias_bomb() + "description: *a8\n")
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == EXIT_BAD_INPUT
    error = capsys.readouterr().err
    assert str(path) in error and "Traceback" not in error and len(error) < 1000
    assert not (tmp_path / "out").exists()


def test_a_folder_a_binary_file_and_an_unreadable_name_are_refused(tmp_path):
    folder = tmp_path / "scenario.yaml"
    folder.mkdir()
    with pytest.raises(ValueError, match="is a folder, not a scenario YAML file"):
        load_scenario(str(folder))
    log = tmp_path / "log.npz"
    np.savez_compressed(log, t=np.arange(3.0), state=np.zeros((3, 6)))
    with pytest.raises(ValueError) as error:
        load_scenario(str(log))
    assert str(log) in str(error.value) and "not a YAML text file" in str(error.value)
    with pytest.raises(ValueError, match="neither a built-in scenario"):
        load_scenario(str(tmp_path / "missing.yaml"))


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n  # and another\n"])
def test_an_empty_or_comment_only_file_is_the_defaults_with_a_note(tmp_path, text):
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    notes = []
    scenario = load_scenario(str(path), notes=notes)
    assert scenario.to_yaml() == paper_no_fault_scenario().to_yaml()
    assert len(notes) == 1 and str(path) in notes[0] and "paper-no-fault" in notes[0]


def test_multirate_gains_designed_for_the_channel_rate_load(tmp_path):
    """The stability check passes the defaults at their design rates and a design for another."""
    from auv_drake.model.sampled_observer_lmi import design_sampled_observer_gains
    gain = design_sampled_observer_gains(1.0, 0.0, 0.0, 0.5).K
    path = tmp_path / "ok.yaml"
    path.write_text("pose_sensors: {position: {enabled: true, sample_period: 0.1}, "
                    "heading: {enabled: true, sample_period: 1.0}}\n"
                    "observer_kind: multirate_sliding_mode\n"
                    f"multirate_observer: {{heading_gain: [{gain[0]!r}, {gain[1]!r}]}}\n")
    assert load_scenario(str(path)).multirate_observer.heading_gain == list(gain)


def test_plain_yaml_features_still_load(tmp_path):
    """What the pre-check must not refuse: anchors within bounds, private keys, merge keys,
    quoted strings, explicit core tags."""
    path = tmp_path / "ok.yaml"
    path.write_text("_gains: &gains [6.0, 6.0, 6.0]\n"
                    "name: fine-name_1.0\n"
                    "description: !!str 'a: quoted, string'\n"
                    "controller: {Lambda: *gains, k: !!float 30}\n"
                    "_base: &base {enabled: true, sample_period: 0.1}\n"
                    "pose_sensors: {position: {<<: *base, latency: 0.0}}\n"
                    "log_period: '0.02'\nduration: 1e1\n")
    scenario = load_scenario(str(path))
    assert scenario.name == "fine-name_1.0"
    assert scenario.controller.Lambda == [6.0, 6.0, 6.0] and scenario.controller.k == 30.0
    assert scenario.pose_sensors.position.enabled
    assert scenario.pose_sensors.position.sample_period == 0.1
    assert scenario.description == "a: quoted, string"
    assert scenario.log_period == 0.02 and scenario.duration == 10.0


def test_the_pre_check_counts_expanded_nodes_without_expanding():
    # 9**8 values would take minutes and gigabytes to expand; counting the graph takes ms.
    start = time.perf_counter()
    with pytest.raises(ValueError, match="more than 100000 values"):
        check_yaml_text(_alias_bomb(9) + "description: *a8\n", "bomb")
    assert time.perf_counter() - start < 1.0
    # Under the bound passes: 9**5 = 59049 scalars under _a4, about 82,000 values in all.
    check_yaml_text(_alias_bomb(5) + "description: *a3\n", "small")


def test_error_excerpts_are_bounded():
    assert len(excerpt(list(range(10**6)))) <= EXCERPT_CHARACTERS
    assert len(excerpt("x" * 10**6)) <= EXCERPT_CHARACTERS
    assert excerpt([1.5, 2.0]) == "[1.5, 2.0]"
    with pytest.raises(ValueError) as error:
        check_number("field", "y" * 10**5)
    assert len(str(error.value)) < 300


def test_floor_and_ceiling_keep_the_defining_message():
    with pytest.raises(ValueError, match=r"period must be > 0, got 0.0"):
        check_number("period", 0.0, 0, strict=True, floor=1e-4, ceiling=1e3)
    with pytest.raises(ValueError, match=r"period must be >= 0.0001, got 1e-300"):
        check_number("period", 1e-300, 0, strict=True, floor=1e-4, ceiling=1e3)
    with pytest.raises(ValueError, match=r"period must be <= 1000, got 1e\+308"):
        check_number("period", 1e308, 0, strict=True, floor=1e-4, ceiling=1e3)
    assert check_number("period", 0.01, 0, strict=True, floor=1e-4, ceiling=1e3) == 0.01


#: (case, argv, fragments of the argparse error). Each exits 2 before simulating.
BAD_OPTIONS = [
    ("open-loop integrator", ["open-loop", "--integrator", "warp"],
     ["--integrator", "invalid choice: 'warp'", "runge_kutta3"]),
    ("open-loop accuracy -1", ["open-loop", "--accuracy", "-1"], ["--accuracy", "(0, 1]"]),
    ("open-loop force nan", ["open-loop", "--force", "nan", "0", "0"],
     ["--force", "finite number"]),
    ("open-loop duration -1", ["open-loop", "--duration", "-1"], ["--duration", "-1.0"]),
    ("open-loop seed -1", ["open-loop", "--seed", "-1"], ["--seed"]),
    ("playback rate -1", ["playback", "DIR", "--rate", "-1"], ["--rate", "-1.0"]),
    ("playback fps 0", ["playback", "DIR", "--fps", "0"], ["--fps"]),
    ("playback port 0", ["playback", "DIR", "--port", "0"], ["--port"]),
    ("run seed 2**64", ["run", "paper", "--seed", str(2**64)], ["--seed", "4294967295"]),
    ("run duration inf", ["run", "paper", "--duration", "inf"], ["--duration"]),
    ("run duration 1_0", ["run", "paper", "--duration", "1_0"],
     ["--duration", "not a number: '1_0'"]),
    ("run seed 1_0", ["run", "paper", "--seed", "1_0"], ["--seed", "not an integer: '1_0'"]),
    ("open-loop force with spaces", ["open-loop", "--force", " 40 ", "0", "0"],
     ["--force", "not a number: ' 40 '"]),
    ("run rate nan", ["run", "paper", "--rate", "nan"], ["--rate"]),
    ("observer-design sigma nan", ["observer-design", "--sigma", "nan"], ["--sigma"]),
    ("observer-design eps0 0", ["observer-design", "--eps0", "0"], ["--eps0"]),
    ("observer-design sample period 1e-300", ["observer-design", "--sample-period", "1e-300"],
     ["--sample-period"]),
]


@pytest.mark.parametrize("case,argv,fragments", BAD_OPTIONS, ids=[c for c, _, _ in BAD_OPTIONS])
def test_a_bad_option_exits_2_naming_it(tmp_path, capsys, case, argv, fragments):
    argv = [str(tmp_path) if arg == "DIR" else arg for arg in argv]
    with pytest.raises(SystemExit) as exit_info:
        main(argv + (["--out", str(tmp_path / "out")] if argv[0] == "open-loop" else []))
    assert exit_info.value.code == EXIT_BAD_INPUT
    error = capsys.readouterr().err
    assert "Traceback" not in error
    for fragment in fragments:
        assert fragment in error, error
    assert not (tmp_path / "out").exists()


def test_open_loop_refuses_an_out_that_is_a_file(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert main(["open-loop", "--out", str(target), "--duration", "0.1"]) == EXIT_BAD_INPUT
    assert "not a folder" in capsys.readouterr().err


def _write_log(folder, **changes):
    """A small, well-formed run log (every figure and playback key), with ``changes``."""
    count = 20
    t = np.linspace(0.0, 0.19, count)
    log = {"t": t, "thrust_limits": np.full(4, 50.0)}
    for key, size in (("state", 6), ("desired", 9), ("reference", 9), ("thrust_command", 4),
                      ("delivered_thrust", 4), ("effectiveness_loss", 4), ("current", 3),
                      ("world_velocity", 3), ("world_velocity_estimate", 3)):
        log[key] = np.zeros((count, size))
    for key, value in changes.items():
        if value is None:
            del log[key]
        else:
            log[key] = value
    os.makedirs(folder, exist_ok=True)
    np.savez(os.path.join(folder, "log.npz"), **log)
    return os.path.join(folder, "log.npz")


def _nan_heading():
    state = np.zeros((20, 6))
    state[7, 2] = np.nan
    return state


def _truncate(path):
    data = open(path, "rb").read()
    open(path, "wb").write(data[:len(data) // 2])


def _garbage(path):
    open(path, "wb").write(np.random.default_rng(0).bytes(4000))


#: (case, how to spoil the log, fragments the message must hold).
BAD_LOGS = [
    ("truncated", lambda folder: _truncate(_write_log(folder)),
     ["not a readable run log", "truncated or corrupt"]),
    ("garbage", lambda folder: (_write_log(folder), _garbage(os.path.join(folder, "log.npz"))),
     ["not a run log", "never is"]),
    ("key-less", lambda folder: _write_log(folder, state=None), ["has no 'state'"]),
    ("nan heading", lambda folder: _write_log(folder, state=_nan_heading()),
     ["'state' is not finite at sample 7", "t = 0.07"]),
    ("short series", lambda folder: _write_log(folder, desired=np.zeros((5, 9))),
     ["'desired'", "one row per sample time"]),
]


@pytest.mark.parametrize("command", ["plot", "playback"])
@pytest.mark.parametrize("case,spoil,fragments", BAD_LOGS, ids=[c for c, _, _ in BAD_LOGS])
def test_plot_and_playback_refuse_a_bad_log_naming_the_file(tmp_path, capsys, command, case,
                                                            spoil, fragments):
    folder = str(tmp_path / "run")
    spoil(folder)
    out = tmp_path / ("figures" if command == "plot" else "playback.html")
    assert main([command, folder, "--out", str(out)]) == EXIT_BAD_INPUT
    error = capsys.readouterr().err
    assert os.path.join(folder, "log.npz") in error and "Traceback" not in error
    assert "allow_pickle" not in error
    for fragment in fragments:
        assert fragment in error, error
    # Checked before anything is written.
    assert not out.exists()


def test_plot_with_a_nan_writes_no_figure_over_existing_ones(tmp_path, capsys):
    folder = tmp_path / "run"
    _write_log(str(folder), world_velocity=np.full((20, 3), np.nan))
    old = folder / "fig2_path.png"
    old.write_bytes(b"old figure")
    assert main(["plot", str(folder)]) == EXIT_BAD_INPUT
    assert "'world_velocity' is not finite" in capsys.readouterr().err
    assert old.read_bytes() == b"old figure"
    assert sorted(os.listdir(folder)) == ["fig2_path.png", "log.npz"]


def test_a_good_log_loads_with_every_figure_key(tmp_path):
    path = _write_log(str(tmp_path / "run"))
    log = load_log(path, required=FIGURE_LOG_KEYS, finite=True)
    assert set(FIGURE_LOG_KEYS) <= set(log) and log["state"].shape == (20, 6)


#: (case, argv, fragments of the error). Each returns 2 before any work: FILE is an existing
#: file, UNDER_FILE a path below it (a folder that cannot be made), RUN a good run folder.
BAD_OPTION_VALUES = [
    ("observer-design latency without sample period", ["observer-design", "--latency", "0.1"],
     ["--latency applies only with --sample-period"]),
    ("observer-design noise without sample period",
     ["observer-design", "--noise", "0.02", "--position-weight", "1"],
     ["--noise, --position-weight apply only with --sample-period"]),
    ("observer-design T2 with sample period",
     ["observer-design", "--sample-period", "0.1", "--T2", "1.0"],
     ["--T2 applies to the continuous observer's design"]),
    ("observer-design sigma with sample period",
     ["observer-design", "--sample-period", "0.1", "--sigma", "1", "--eps0", "2"],
     ["--eps0, --sigma apply to the continuous"]),
    ("observer-design sampled decay rate 0",
     ["observer-design", "--sample-period", "0.1", "--decay-rate", "0"],
     ["--decay-rate must be > 0 with --sample-period", "got 0"]),
    ("plot out is a file", ["plot", "RUN", "--out", "FILE"], ["--out", "not a folder"]),
    ("plot out unwritable", ["plot", "RUN", "--out", "UNDER_FILE"], ["--out", "cannot be written"]),
    ("playback out is a folder", ["playback", "RUN", "--out", "RUN"],
     ["--out", "is a folder, not a file"]),
    ("playback out unwritable", ["playback", "RUN", "--out", "UNDER_FILE/x.html"],
     ["--out", "cannot be written"]),
    ("open-loop out unwritable", ["open-loop", "--duration", "0.1", "--out", "UNDER_FILE"],
     ["--out", "cannot be written"]),
    ("linearize parameters folder", ["linearize", "--parameters", "RUN"],
     ["--parameters", "is a folder, not a VehicleConfig YAML file"]),
    ("linearize parameters missing without .yaml", ["linearize", "--parameters", "mass"],
     ["--parameters mass: no such file"]),
    ("open-loop parameters folder", ["open-loop", "--parameters", "RUN", "--out", "RUN/ol"],
     ["--parameters", "is a folder"]),
]


@pytest.mark.parametrize("case,argv,fragments", BAD_OPTION_VALUES,
                         ids=[c for c, _, _ in BAD_OPTION_VALUES])
def test_a_bad_option_value_returns_2_before_any_work(tmp_path, capsys, case, argv, fragments):
    run = tmp_path / "run"
    _write_log(str(run))
    (tmp_path / "file").write_text("x")
    names = {"RUN": str(run), "FILE": str(tmp_path / "file"),
             "UNDER_FILE": str(tmp_path / "file" / "sub")}
    argv = [names.get(arg, arg) for arg in argv]
    argv = [names["UNDER_FILE"] + "/x.html" if arg == "UNDER_FILE/x.html" else arg
            for arg in argv]
    argv = [str(run / "ol") if arg == "RUN/ol" else arg for arg in argv]
    assert main(argv) == EXIT_BAD_INPUT
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and captured.out == ""
    for fragment in fragments:
        assert fragment in captured.err, captured.err
    # Nothing written into the run folder, no open-loop output.
    assert sorted(os.listdir(run)) == ["log.npz"]


@pytest.fixture
def special_file(tmp_path, request):
    """A FIFO or /dev/zero. For the FIFO a thread opens it for writing, so that a reader that
    opened it anyway would read an empty file (and the test fail) rather than wait forever."""
    if request.param == "/dev/zero":
        yield "/dev/zero", "a character device"
        return
    path = str(tmp_path / "pipe.yaml")
    os.mkfifo(path)

    def writer():
        with open(path, "wb"):
            pass
    thread = threading.Thread(target=writer, daemon=True)
    thread.start()
    yield path, "a FIFO (named pipe)"
    os.close(os.open(path, os.O_RDONLY | os.O_NONBLOCK))   # releases a writer nobody read
    thread.join(5.0)


#: Each command reading a user's file, SPECIAL standing for it.
SPECIAL_FILE_COMMANDS = [
    ("run", ["run", "SPECIAL", "--out", "OUT"], "SPECIAL:"),
    ("sweep", ["sweep", "SPECIAL", "--workers", "0", "--out", "OUT"], "SPECIAL:"),
    ("open-loop parameters", ["open-loop", "--parameters", "SPECIAL", "--out", "OUT"],
     "--parameters SPECIAL:"),
    ("linearize parameters", ["linearize", "--parameters", "SPECIAL"], "--parameters SPECIAL:"),
    ("plot", ["plot", "SPECIAL", "--out", "OUT"], "SPECIAL:"),
    ("playback", ["playback", "SPECIAL", "--out", "OUT/p.html"], "SPECIAL:"),
]


@pytest.mark.parametrize("special_file", ["fifo", "/dev/zero"], indirect=True)
@pytest.mark.parametrize("case,argv,label", SPECIAL_FILE_COMMANDS,
                         ids=[case for case, _, _ in SPECIAL_FILE_COMMANDS])
def test_a_fifo_or_a_device_is_refused_before_it_is_opened(tmp_path, capsys, special_file, case,
                                                           argv, label):
    path, kind = special_file
    out = str(tmp_path / "out")
    argv = [arg.replace("SPECIAL", path).replace("OUT", out) for arg in argv]
    assert main(argv) == EXIT_BAD_INPUT
    error = capsys.readouterr().err
    assert f"{label.replace('SPECIAL', path)} is {kind}, not a regular file" in error, error
    assert "Traceback" not in error
    assert not os.path.exists(out) or os.listdir(out) == []   # sweep checks --out first


@pytest.mark.parametrize("special_file", ["fifo", "/dev/zero"], indirect=True)
def test_the_loaders_refuse_a_fifo_or_a_device(special_file):
    from auv_drake.model.vehicle import VehicleConfig
    path, kind = special_file
    with pytest.raises(ValueError, match=re.escape(f"is {kind}, not a regular file")):
        VehicleConfig.from_yaml(path)
    with pytest.raises(ValueError, match=re.escape(f"is {kind}, not a regular file")):
        load_log(path)


def test_plot_of_a_log_file_writes_the_figures_beside_it(tmp_path, capsys):
    path = _write_log(str(tmp_path / "run"))
    assert main(["plot", path]) == 0
    assert (tmp_path / "run" / "fig2_path.png").exists()


def test_an_empty_vehicle_file_is_the_default_vehicle_with_a_note(tmp_path, capsys):
    path = tmp_path / "vehicle.yaml"
    path.write_text("# nothing\n")
    assert main(["linearize", "--parameters", str(path), "--point", "at_rest"]) == 0
    error = capsys.readouterr().err
    assert f"--parameters {path} sets nothing" in error and "default vehicle" in error


@pytest.mark.parametrize("error", [MemoryError("Unable to allocate 74.5 GiB for an array"),
                                   OverflowError(34, "Numerical result out of range")])
def test_a_diagram_too_large_to_build_exits_2_without_a_traceback(tmp_path, capsys, monkeypatch,
                                                                   error):
    """An estimator history of 1e9 rows (MemoryError) or a noise of 1e308 squared (OverflowError)
    raised while the diagram was built: one line, exit 2, nothing written."""
    import auv_drake.simulation.run as run_module

    def fail(*args, **kwargs):
        raise error
    monkeypatch.setattr(run_module, "build_run", fail)
    out = tmp_path / "out"
    assert main(["run", "paper", "--duration", "0.1", "--out", str(out), "--quiet"]) == \
        EXIT_BAD_INPUT
    message = capsys.readouterr().err
    assert "Traceback" not in message
    assert f"could not be built: {type(error).__name__}: " in message, message
    assert "nothing was simulated or written" in message
    assert not out.exists() or os.listdir(out) == []
