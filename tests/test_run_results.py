"""What ``auv-drake run`` leaves behind (auv_drake.simulation.run, auv_drake.cli): the health
verdict, an earlier run's files replaced or a foreign folder refused, a bad --out found before
building, a Ctrl-C that keeps what was computed, and the system diagram."""

import functools
import json
import re
import os
import shutil
import signal
import subprocess
import sys

import numpy as np
import pytest

from auv_drake.cli import EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED, main
from auv_drake.simulation import run as run_module
from auv_drake.reporting import run_folder
from auv_drake.reporting.run_folder import write_diagram
from auv_drake.simulation.run import RunInterrupted, run_scenario
from auv_drake.simulation.scenario import load_scenario_text

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: Starts 5 m out: past the 1 m divergence bound of ``divergence_bound_1m``, so the run diverges
#: at its first step.
DIVERGES_AT_ONCE = "name: far\nduration: 2.0\ninitial_pose: [5.0, 0.0, 0.0]\n"
#: The issue's case: pose sampled at 1 Hz with 5 cm (and 0.05 rad) of noise.
POSE_1HZ_5CM = ("pose_sensors:\n"
                "  position: {enabled: true, sample_period: 1.0, noise_std: [0.05, 0.05]}\n"
                "  heading: {enabled: true, sample_period: 1.0, noise_std: [0.05]}\n")


@pytest.fixture
def divergence_bound_1m(monkeypatch):
    """Runs declare divergence 1 m from the origin (scenarios may not start beyond the real
    bound)."""
    monkeypatch.setattr(run_module, "DivergenceLimits",
                        functools.partial(run_module.DivergenceLimits, max_position=1.0))


def _scenario_file(tmp_path, text, name="scenario.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _stderr_lines(capsys):
    return capsys.readouterr().err.strip().splitlines()


def test_a_run_into_an_earlier_runs_folder_replaces_its_files(tmp_path, capsys,
                                                              divergence_bound_1m):
    out = tmp_path / "run"
    out.mkdir()
    for name in ("fig2_path.png", "fig4_errors.png", "playback.html", "diagram.svg", "log.npz"):
        (out / name).write_bytes(b"an earlier run")
    (out / "metrics.json").write_text('{"status": "ok"}\n')
    # The new run diverges at t = 0: it draws no figure and no playback, so none may remain.
    assert main(["run", _scenario_file(tmp_path, DIVERGES_AT_ONCE), "--out", str(out),
                 "--quiet"]) == EXIT_DIVERGED
    lines = _stderr_lines(capsys)
    assert any("holds an earlier run" in line for line in lines)
    assert any(line.startswith(f"auv-drake: removed the earlier run's files from {out}")
               and "playback.html" in line for line in lines)
    assert lines[-1].startswith("health: diverged (simulation diverged at t = ")
    left = sorted(os.listdir(out))
    diagram = "diagram.svg" if shutil.which("dot") else "diagram.dot"
    assert left == sorted(["log.npz", "metrics.json", "scenario.yaml", diagram])
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "diverged" and metrics["health"] == "diverged"
    assert metrics["health_reasons"] == [metrics["message"]]
    assert (out / "log.npz").read_bytes() != b"an earlier run"


def test_a_folder_holding_other_files_is_refused_before_simulating(tmp_path, capsys):
    out = tmp_path / "mine"
    (out / "sub").mkdir(parents=True)
    (out / "notes.txt").write_text("keep me")
    (out / "fig2_path.png").write_bytes(b"old")
    assert main(["run", _scenario_file(tmp_path, DIVERGES_AT_ONCE), "--out", str(out),
                 "--quiet"]) == EXIT_BAD_INPUT
    error = capsys.readouterr().err
    assert f"run folder {str(out)!r} holds files that are not a run's (notes.txt, sub)" in error
    assert "running scenario" not in error
    assert (out / "notes.txt").read_text() == "keep me"
    assert (out / "fig2_path.png").read_bytes() == b"old"


@pytest.mark.parametrize("where, message", [
    ("file", "is a file, not a folder"),
    ("file/sub", "cannot be written"),
    ("/proc/auv-drake-test-run", "cannot be written"),
])
def test_a_bad_out_exits_2_naming_it_before_building(tmp_path, capsys, monkeypatch, where,
                                                     message):
    (tmp_path / "file").write_text("not a folder")
    out = where if where.startswith("/") else str(tmp_path / where)

    def must_not_build(*args, **kwargs):
        raise AssertionError("built the diagram before checking --out")

    monkeypatch.setattr(run_module, "build_closed_loop", must_not_build)
    assert main(["run", _scenario_file(tmp_path, "name: short\nduration: 2.0\n"), "--out", out,
                 "--quiet"]) == EXIT_BAD_INPUT
    assert f"run folder {out!r}: {message}" in capsys.readouterr().err


def _interrupt_at(monkeypatch, interrupt_time):
    """Make the run's monitor raise KeyboardInterrupt (as Ctrl-C does in a Python callback) at
    the first step ending at or after ``interrupt_time``."""
    original = run_module.DivergenceMonitor.__call__

    def interrupting(self, root_context):
        if root_context.get_time() >= interrupt_time:
            raise KeyboardInterrupt
        return original(self, root_context)

    monkeypatch.setattr(run_module.DivergenceMonitor, "__call__", interrupting)


def test_ctrl_c_keeps_and_writes_what_was_computed(tmp_path, capsys, monkeypatch):
    _interrupt_at(monkeypatch, 0.5)
    out = tmp_path / "run"
    assert main(["run", _scenario_file(tmp_path, "name: short\nduration: 2.0\n"), "--out",
                 str(out), "--quiet", "--no-playback"]) == EXIT_INTERRUPTED
    lines = _stderr_lines(capsys)
    assert any("interrupted at t = 0.5" in line and "results up to then" in line
               for line in lines)
    assert lines[-1].startswith("health of the 0.5 s simulated: ")  # judged on what it has
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted"
    assert 0.5 <= metrics["simulated_time_s"] < 0.52
    with np.load(out / "log.npz") as log:
        assert len(log["t"]) == metrics["samples"] > 40
        assert log["t"][-1] <= metrics["simulated_time_s"]
    assert (out / "fig4_errors.png").stat().st_size > 0


def test_a_library_caller_gets_the_partial_run_on_the_interrupt(monkeypatch):
    _interrupt_at(monkeypatch, 0.3)
    with pytest.raises(KeyboardInterrupt) as caught:  # A campaign's Ctrl-C still stops it.
        run_scenario(load_scenario_text("name: short\nduration: 2.0\n"))
    assert isinstance(caught.value, RunInterrupted)
    result = caught.value.result
    assert result.status == "interrupted" and result.metrics["status"] == "interrupted"
    assert 0.3 <= result.log["t"][-1] <= result.metrics["simulated_time_s"] < 0.32


@pytest.mark.slow
def test_sigint_to_the_command_writes_the_partial_run(tmp_path):
    out = tmp_path / "run"
    process = subprocess.Popen(
        [sys.executable, "-m", "auv_drake.cli", "run",
         _scenario_file(tmp_path, "name: long\nduration: 60.0\n"), "--out", str(out),
         "--no-playback"],
        cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True,
        # A terminal's Ctrl-C: SIGINT at its default even when this test runs in a background
        # job without job control (there the shell ignores SIGINT, Python keeps SIG_IGN, and
        # the signal would never reach the run).
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    # Wait for the first progress line (t = 5 s simulated), then press Ctrl-C.
    for line in process.stderr:
        if line.strip().startswith("t ="):
            break
    process.send_signal(signal.SIGINT)
    _, error = process.communicate(timeout=120)
    assert process.returncode == EXIT_INTERRUPTED, error
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["message"] in error
    assert 5.0 <= metrics["simulated_time_s"] < 60.0
    assert error.strip().splitlines()[-1].startswith("health of the ")


@pytest.mark.slow
def test_health_ok_for_a_clean_run_and_degraded_for_a_1hz_5cm_pose():
    # 3.5 s runs: the start-up transient saturates the thrusters (the paper's case: ~4 s of 60),
    # so both are judged with saturation allowed; every other bound is the default.
    allow_saturation = "health: {max_thrust_at_limit_fraction: 1.0}\n"
    clean = run_scenario(load_scenario_text("duration: 3.5\n" + allow_saturation))
    assert (clean.metrics["health"], clean.metrics["health_reasons"]) == ("ok", [])
    noisy = run_scenario(load_scenario_text("duration: 3.5\n" + allow_saturation
                                            + POSE_1HZ_5CM))
    assert noisy.metrics["status"] == "ok" and noisy.metrics["health"] == "degraded"
    reasons = " ".join(noisy.metrics["health_reasons"])
    assert "tracking error above bound: mean |e_y|" in reasons
    assert "velocity estimate error above bound" in reasons
    assert "thrust chattering" in reasons
    # With the default bounds the start-up alone is sustained saturation for so short a run.
    assert noisy.metrics["health_reasons"][0].startswith("tracking error")


def test_the_diagram_is_drawn_or_kept_as_dot_text(tmp_path, monkeypatch, capsys):
    graphviz = "digraph g { a -> b; }\n"
    if shutil.which("dot"):
        path = write_diagram(graphviz, str(tmp_path))
        assert path == str(tmp_path / "diagram.svg")
        assert "<svg" in (tmp_path / "diagram.svg").read_text()
    monkeypatch.setattr(run_folder.shutil, "which", lambda name: None)
    path = write_diagram(graphviz, str(tmp_path / "."))
    assert os.path.basename(path) == "diagram.dot"
    assert (tmp_path / "diagram.dot").read_text() == graphviz
    assert "wrote diagram.dot instead of diagram.svg" in capsys.readouterr().err
    assert write_diagram("", str(tmp_path)) is None


def test_a_run_with_a_replaced_block_records_it_and_is_not_rerun_as_the_default(tmp_path,
                                                                                 capsys):
    from auv_drake.simulation.batch import batch_refusal
    from auv_drake.reporting.run_folder import write_run
    from auv_drake.simulation.scenario import load_scenario, paper_scenario
    from tests.test_symbolic_blocks import _HeldPD

    scenario = paper_scenario()
    scenario.duration = 0.3
    held = "tests.test_symbolic_blocks._HeldPD"
    result = run_scenario(scenario, block_replacements={"controller": lambda _: _HeldPD()})
    assert scenario.replaced_blocks == {}  # the caller's scenario is left as it was
    out = tmp_path / "pd"
    write_run(result, str(out), figures=False, playback=False)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["replaced_blocks"] == {"controller": held}
    saved = str(out / "scenario.yaml")
    assert f"replaced_blocks:\n  controller: {held}\n" in (out / "scenario.yaml").read_text()
    loaded = load_scenario(saved)
    assert loaded.replaced_blocks == {"controller": held}

    # auv-drake run refuses it (exit 2) before building anything, naming the block and the way.
    assert main(["run", saved, "--out", str(tmp_path / "again"), "--quiet"]) == EXIT_BAD_INPUT
    error = capsys.readouterr().err
    assert f"the run it records replaced the 'controller' by {held}" in error
    assert "Re-run it from Python with the same replacement" in error
    assert "block_replacements={'controller': ...}" in error
    assert "running scenario" not in error and not (tmp_path / "again").exists()
    assert main(["sweep", saved, "--out", str(tmp_path / "sweep"), "--workers", "0"]) == \
        EXIT_BAD_INPUT
    assert f"replaced the 'controller' by {held}" in capsys.readouterr().err
    # Nor can a campaign's --set replace a block: refused before any run.
    assert main(["sweep", "paper", "--set", f"replaced_blocks={{controller: {held}}}",
                 "--out", str(tmp_path / "set"), "--workers", "0"]) == EXIT_BAD_INPUT
    assert "--set replaced_blocks: a campaign cannot replace blocks" in capsys.readouterr().err
    assert not (tmp_path / "set").exists()
    # From Python: refused without the replacement, run with it; never batched.
    with pytest.raises(ValueError, match=r"replaced the 'controller' by tests\.test_symbolic"):
        run_scenario(loaded)
    assert run_scenario(loaded, block_replacements={"controller": lambda _: _HeldPD()}
                        ).metrics["replaced_blocks"] == {"controller": held}
    assert "replaced_blocks controller" in batch_refusal(loaded)


def test_a_replaced_drake_template_block_is_recorded_by_its_importable_name():
    import importlib

    from pydrake.autodiffutils import AutoDiffXd

    from auv_drake.blocks.observer import SlidingModeObserver, SlidingModeObserver_
    from auv_drake.simulation.replacements import class_name, recording
    replaced = {}
    recording("observer", lambda default: SlidingModeObserver(), replaced)(None)
    assert replaced == {"observer": "auv_drake.blocks.observer.SlidingModeObserver"}
    module, _, name = replaced["observer"].rpartition(".")
    assert getattr(importlib.import_module(module), name) is SlidingModeObserver
    # An instantiation the module has no name for: the template's name, without its argument.
    assert class_name(SlidingModeObserver_[AutoDiffXd]()) == \
        "auv_drake.blocks.observer.SlidingModeObserver"


def test_a_run_without_replacements_records_none():
    from auv_drake.simulation.scenario import load_scenario, paper_scenario

    text = paper_scenario().to_yaml()
    assert "replaced_blocks" not in text
    assert load_scenario_text(text).to_yaml() == text
    scenario = load_scenario_text("name: short\nduration: 0.2\n")
    assert "replaced_blocks" not in run_scenario(scenario).metrics
    assert load_scenario("paper").replaced_blocks == {}


@pytest.mark.parametrize("text, message", [
    ("replaced_blocks: [controller]", "key 'replaced_blocks': expected a mapping, got"),
    ("replaced_blocks: {controller: 3}", "key 'replaced_blocks.controller': expected a string"),
    ("replaced_blocks: {controller: {a: b}}",
     "key 'replaced_blocks.controller': expected a string"),
    ("replaced_blocks: {ctrl: my.Pd}",
     "scenario.replaced_blocks: 'ctrl' is not a block of the closed loop (one of plant, "),
    ("replaced_blocks: {controller: Pd}",
     "scenario.replaced_blocks.controller must be a 'module.ClassName', got 'Pd'"),
    ("replaced_blocks: {controller: 'my pd.Pd'}",
     "scenario.replaced_blocks.controller must be a 'module.ClassName'"),
])
def test_bad_replaced_blocks_name_the_key(text, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        load_scenario_text(text, source="s.yaml")
