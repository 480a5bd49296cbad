"""The benchmark script runs and reports what it says (figures only; no timing is asserted)."""

import importlib.util
import json
import os
import sys

import pytest

BENCHMARK = os.path.join(os.path.dirname(__file__), "..", "diagrams", "benchmark.py")


@pytest.fixture(scope="module")
def benchmark():
    spec = importlib.util.spec_from_file_location("benchmark", BENCHMARK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_run_and_floor_sections(benchmark, tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert benchmark.main(["--only", "run,floor", "--duration", "2", "--repeat", "1",
                           "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert set(report["run"]) == {"symbolic", "python"}
    symbolic, python = report["run"]["symbolic"], report["run"]["python"]
    assert symbolic["block_implementation"] == "symbolic"
    assert python["block_implementation"] == "python"
    # The same run either way: same steps, errors equal to rounding.
    assert symbolic["steps"] == python["steps"]
    assert symbolic["mean_abs_error"] == pytest.approx(python["mean_abs_error"], rel=1e-9)
    floor = report["floor"]
    assert [row["variant"] for row in floor] == [
        "as built (real controller)", "controller computes nothing",
        "controller computes nothing, fixed-step explicit Euler"]
    # The do-nothing controller holds zero force: the vehicle does not track.
    assert floor[1]["steps"] == floor[0]["steps"]
    assert floor[1]["mean_abs_error"][0] > 10 * floor[0]["mean_abs_error"][0]
    assert floor[2]["derivative_evaluations"] == floor[2]["steps"]
    printed = capsys.readouterr().out
    assert "the floor: a controller that computes nothing" in printed
    assert "1a. one run, symbolic blocks" in printed and "1b. one run, python blocks" in printed


@pytest.mark.slow
def test_batch_section(benchmark, tmp_path, capsys, monkeypatch):
    # The section's worker processes (spawned) import this script as the module "benchmark".
    diagrams = os.path.dirname(os.path.abspath(BENCHMARK))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [diagrams] + [path for path in os.environ.get("PYTHONPATH", "").split(os.pathsep) if path]))
    monkeypatch.syspath_prepend(diagrams)
    monkeypatch.setitem(sys.modules, "benchmark", benchmark)  # so that pickle finds batch_job
    out = tmp_path / "bench.json"
    assert benchmark.main(["--only", "batch", "--duration", "1", "--batch-sizes", "1,3",
                           "--seeds", "2", "--workers", "2", "--campaign-seeds", "4",
                           "--json", str(out)]) == 0
    batch = json.loads(out.read_text())["batch"]
    assert [row["batch_size"] for row in batch["one_core"]] == [1, 3]
    for row in batch["one_core"]:
        assert row["diverged"] == 0 and row["steps"] > 100
        assert row["vehicle_seconds_per_wall_second"] == pytest.approx(
            row["batch_size"] * 1.0 / row["wall_time_s"])
        # The integrator floor: the batch's 19 continuous states per vehicle, fewer ms per step
        # than the real batch, a ceiling above what the real batch reached.
        assert row["continuous_states_per_vehicle"] == 19
        assert 0 < row["integrator_floor_ms_per_step"] < row["ms_per_step"]
        assert (row["vehicle_seconds_per_wall_second_ceiling"]
                > row["vehicle_seconds_per_wall_second"])
    assert batch["direct_best_batch_size"] in (1, 3)
    for key in ("direct_best_runs_per_minute", "direct_single_runs_per_minute"):
        assert batch[key] > 0
    # The campaign through auv-drake sweep: 4 seeds on 2 workers, batch size 1 and automatic (2).
    assert batch["campaign_seeds"] == 4 and batch["best_batch_size"] in (1, 2)
    for key in ("best_runs_per_minute", "single_runs_per_minute"):
        assert batch[key] > 0
    printed = capsys.readouterr().out
    assert "7. batches" in printed and "7b. the 4-seed paper campaign" in printed
