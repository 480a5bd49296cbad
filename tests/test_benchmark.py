"""The benchmark (auv_drake.studies.benchmark) runs and reports what it says (figures only; no
timing is asserted), and its command line (diagrams/benchmark.py) runs end to end."""

import io
import json
import os
import subprocess
import sys

import pytest

from auv_drake.studies import benchmark

SCRIPT = os.path.join(os.path.dirname(__file__), "..", "diagrams", "benchmark.py")


@pytest.mark.slow
def test_run_and_floor_sections(tmp_path):
    out, printed = tmp_path / "bench.json", io.StringIO()
    benchmark.run_benchmark(duration=2, sections={"run", "floor"}, repeat=1, json_path=str(out),
                            out=printed)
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
    printed = printed.getvalue()
    assert "the floor: a controller that computes nothing" in printed
    assert "1a. one run, symbolic blocks" in printed and "1b. one run, python blocks" in printed


@pytest.mark.slow
def test_batch_section(tmp_path):
    out, printed = tmp_path / "bench.json", io.StringIO()
    benchmark.run_benchmark(duration=1, sections={"batch"}, batch_sizes=[1, 3], seeds=2,
                            workers=2, campaign_seeds=4, json_path=str(out), out=printed)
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
    printed = printed.getvalue()
    assert "7. batches" in printed and "7b. the 4-seed paper campaign" in printed


@pytest.mark.slow
def test_presets_section_beside_the_batch_section(tmp_path):
    out, printed = tmp_path / "bench.json", io.StringIO()
    benchmark.run_benchmark(duration=1.5, sections={"presets"}, repeat=1, workers=2,
                            campaign_seeds=2, json_path=str(out), out=printed)
    presets = json.loads(out.read_text())["presets"]
    assert set(presets["presets"]) == set(benchmark.REALISTIC_PRESETS)
    assert presets["paper_real_time_factor"] > 0 and presets["duration_s"] == 1.5
    for name, entry in presets["presets"].items():
        assert entry["status"] == "ok", name
        assert entry["ratio_to_paper_real_time_factor"] == pytest.approx(
            entry["real_time_factor"] / presets["paper_real_time_factor"])
        assert entry["campaign_scenario"] == name and entry["campaign_seeds"] == 2
        assert entry["single_runs_per_minute"] > 0 and entry["best_runs_per_minute"] > 0
        runs = entry["campaign_runs"]
        assert runs[0]["batch_size"] == 1 and runs[1]["automatic"]
        assert all(run["status"] == {"ok": 2} for run in runs), (name, runs)
        assert entry["cold_start_s"] > 0 and entry["warm_start_s"] > 0
        assert entry["cold_start_extra_s"] == pytest.approx(
            entry["cold_start_s"] - entry["warm_start_s"])
    assert presets["cold_start_s"] > 0 and presets["warm_start_s"] > 0  # the paper's
    printed = printed.getvalue()
    assert "8. the realistic presets beside 'paper'" in printed
    assert "campaign throughput: " in printed and "acoustic_10hz.yaml over 2 seeds" in printed
    assert "first run after install" in printed and "tank_mocap.yaml" in printed


def test_the_null_controller_reads_its_inputs_and_holds_zero_force():
    from auv_drake.blocks.controller import AdaptiveRnnController
    from auv_drake.simulation.replacements import check_controller_feedthrough

    default = AdaptiveRnnController()
    null = benchmark.NullController(default)
    check_controller_feedthrough(null)  # held outputs: no algebraic loop in the slot
    context = null.CreateDefaultContext()
    for port, size in (("measured_pose", 3), ("world_velocity_estimate", 3), ("reference", 9)):
        null.GetInputPort(port).FixValue(context, [1.0] * size)
    state = null.AllocateDiscreteVariables()
    null.CalcForcedDiscreteVariableUpdate(context, state)
    assert list(null.GetOutputPort("generalized_force").Eval(context)) == [0.0] * 3
    assert null.period == default.params.period


def test_bad_sections_and_batch_sizes_are_refused_before_any_run():
    with pytest.raises(ValueError, match=r"unknown sections \['rn'\]"):
        benchmark.select_sections("run,rn")
    assert benchmark.select_sections(quick=True) == set(benchmark.SECTIONS) - {
        "batch", "presets", "campaign"}
    assert "presets" not in benchmark.select_sections()
    for text in ("1,x", "0", ""):
        with pytest.raises(ValueError, match="--batch-sizes must be integers"):
            benchmark.parse_batch_sizes(text)


@pytest.mark.slow
def test_the_script_runs_one_section_and_writes_its_json(tmp_path):
    out = tmp_path / "bench.json"
    done = subprocess.run([sys.executable, SCRIPT, "--only", "run", "--blocks", "python",
                           "--duration", "1", "--repeat", "1", "--json", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "1. one run, python blocks (best of 1" in done.stdout
    assert json.loads(out.read_text())["run"]["python"]["simulated_time_s"] == pytest.approx(1.0)
    done = subprocess.run([sys.executable, SCRIPT, "--batch-sizes", "0"], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 2 and "--batch-sizes must be integers >= 1" in done.stderr
    assert done.stdout == ""


def test_the_profile_charges_the_time_to_the_blocks():
    printed = io.StringIO()
    report = benchmark.run_benchmark(duration=0.5, sections={"profile"}, out=printed)
    blocks = report["profile"]["blocks_s"]
    # Each Python block's callbacks are its own, though Drake calls them from AdvanceTo.
    for block in ("plant", "observer", "controller", "hedge", "faults", "allocation",
                  "monitor", "diagram build"):
        assert blocks.get(block, 0.0) > 0.0, (block, blocks)
    assert report["profile"]["profiled_total_s"] == pytest.approx(sum(blocks.values()))
    assert "2. time per block, python blocks" in printed.getvalue()
